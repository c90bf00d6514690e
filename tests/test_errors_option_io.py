"""The BVH and course readers' errors about an option carry it as data (Skin2GltfError.option,
.where), so that the command line names the flag the user typed; the text they give by
default is the one the command line has always printed (exact strings)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.bvh import format_bvh, parse_bvh, read_bvh, read_motion, skeleton_and_clip
from skin2gltf.io.course import read_course_rig
from skin2gltf.io.mtl import obj_look
from skin2gltf.io.skeleton import parse_skeleton
from skin2gltf.rig import Skeleton

BVH = ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
       " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n")
OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\nsk 0 1\nsk 0 1\nsk 0 1\n"


def error(call, *args, **kwargs) -> Skin2GltfError:
    with pytest.raises(Skin2GltfError) as e:
        call(*args, **kwargs)
    return e.value


def parts(e: Skin2GltfError) -> tuple:
    return e.where, e.option, e.message, str(e)


def test_the_bvh_options_are_data():
    bvh = parse_bvh(BVH, "a.bvh")
    assert parts(error(skeleton_and_clip, bvh, up="x")) == (
        None, "up", "'x' is not one of y, z", "--up: 'x' is not one of y, z")
    assert parts(error(skeleton_and_clip, bvh, scale=1e13)) == (
        None, "scale", "1e+13 puts an OFFSET or a frame value beyond ±1e+12",
        "--scale: 1e+13 puts an OFFSET or a frame value beyond ±1e+12")
    sk = Skeleton(["a"], [-1], [[0.0, 0, 0]], [[0.0, 0, 0, 1]])
    assert parts(error(format_bvh, sk, None, rotation_order="ABC")) == (
        None, "rotation_order", "'ABC' is not one of XYZ, XZY, YXZ, YZX, ZXY, ZYX",
        "--rotation-order: 'ABC' is not one of XYZ, XZY, YXZ, YZX, ZXY, ZYX")


def test_read_bvh_checks_body_and_up_before_reading(tmp_path):
    absent = tmp_path / "absent.bvh"
    assert parts(error(read_bvh, absent, body="boxes")) == (
        None, "body", "'boxes' is not one of capsules, none",
        "--body: 'boxes' is not one of capsules, none")
    path = tmp_path / "a.bvh"
    path.write_text(BVH)
    assert error(read_bvh, path, up="Y").option == "up"


def test_a_motion_without_frames_is_an_error_of_the_motion_option(tmp_path):
    path = tmp_path / "still.bvh"
    path.write_text(BVH.replace("Frames: 1\nFrame Time: 0.1\n0 0 0\n",
                                "Frames: 0\nFrame Time: 0.1\n"))
    assert parts(error(read_motion, path)) == (
        str(path), "motion", "the file has no frames",
        f"{path}: --motion: the file has no frames")
    rig = tmp_path / "a.bvh"
    rig.write_text(BVH)
    r = CliRunner().invoke(cli, ["convert", str(rig), "-o", str(tmp_path / "o.glb"),
                                 "--motion", str(path)])
    assert (r.exit_code, r.stderr) == (2, f"Error: {path}: --motion: the file has no frames\n")


def test_the_body_complaint_is_said_of_the_file(tmp_path):
    path = tmp_path / "dot.bvh"
    path.write_text(BVH.replace(" End Site\n {\n  OFFSET 0 1 0\n }\n", ""))
    e = error(read_bvh, path)
    assert (e.where, e.option) == (str(path), None)
    assert str(e) == (f"{path}: the skeleton has no bone to build a body around "
                      "(use --body none)")


def course(tmp_path: Path) -> Path:
    (tmp_path / "r.skeleton").write_text("-1 0 0 0 0 0 0 1 # root\n")
    obj = tmp_path / "r.obj"
    obj.write_text(OBJ)
    return obj


def test_the_course_options_are_data(tmp_path):
    obj = course(tmp_path)
    assert parts(error(read_course_rig, obj, up="x")) == (
        None, "up", "'x' is not one of y, z", "--up: 'x' is not one of y, z")
    # Checked as playback checks them, before any file is read, without key poses too.
    assert str(error(read_course_rig, tmp_path / "none.obj", playback="bounce")) == (
        "--playback: 'bounce' is not one of once, loop, pingpong")
    assert str(error(read_course_rig, obj, interpolation="cubic")) == (
        "--interpolation: 'cubic' is not one of linear, step")


def test_a_texture_given_is_refused_under_its_option(tmp_path):
    obj = course(tmp_path)
    missing = tmp_path / "missing.png"
    assert parts(error(read_course_rig, obj, texture=missing)) == (
        None, "texture", f"{missing}: no such file", f"--texture: {missing}: no such file")
    gif = tmp_path / "t.gif"
    gif.write_bytes(b"GIF89a")
    e = error(obj_look, obj, [], [], True, gif)
    assert parts(e) == (None, "texture", "t.gif: a texture must be .png or .jpg",
                        "--texture: t.gif: a texture must be .png or .jpg")
    # Found beside the OBJ, the texture is named by its file instead.
    (tmp_path / "r.png").mkdir()
    e = error(obj_look, obj, [], [], True)
    assert e.option is None and str(e).startswith(f"{tmp_path / 'r.png'}: ")


def test_a_line_with_the_wrong_number_of_fields_names_them():
    e = error(parse_skeleton, "# c\n-1 0 0 0 0 0 1\n", "s.skeleton")
    assert str(e) == ("s.skeleton:2: expected 8 fields 'parent px py pz qx qy qz qw', found 7")
    assert np.array_equal(parse_skeleton("-1 0 0 0 0 0 0 1\n", "s").parents, [-1])
