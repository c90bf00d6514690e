"""Clips and joints are found by name, by a name in another case, or by index, and told by
name or ``clip 0`` / ``joint 7`` in every message: never ``None`` or ``''``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.rig import Animation, Channel, Skeleton, check_rig, find_clip, find_joint


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def error(r) -> str:
    assert r.exit_code == 2, r.output
    return r.stderr.strip()


@pytest.fixture
def clips(tmp_path):
    """A cylinder with three clips: 'Walking' (6 s), an unnamed one (6 s) and 'Run' (3 s)."""
    rig = cylinder()
    a = rig.animations[0]
    short = replace(a, channels=[replace(c, times=c.times / 2) for c in a.channels])
    rig = replace(rig, animations=[replace(a, name="Walking"), replace(a, name=None),
                                   replace(short, name="Run")])
    path = tmp_path / "clips.glb"
    write_gltf(rig, path)
    return path


def bake_range(path, tmp_path, *clip):
    """The baked time range of a clip: (first, last) time of the .npz."""
    out = tmp_path / "b.npz"
    r = run("bake", path, "-o", out, "--fps", "2", *clip)
    assert r.exit_code == 0, r.output
    times = np.load(out)["times"]
    return float(times[0]), float(times[-1])


def test_a_time_outside_an_unnamed_clip_names_it_by_index(clips, tmp_path):
    r = run("bake", clips, "-o", tmp_path / "b.npz", "--clip", "1", "--end", "99")
    assert error(r) == "Error: --end: 99 s is outside clip 1 (0 to 6 s)"


def test_verbose_lists_unnamed_clips_by_index(clips):
    r = run("inspect", clips, "-v")
    assert r.exit_code == 0, r.output
    assert "clip 'Walking' 6 s, clip 1 6 s, clip 'Run' 3 s" in r.stderr
    assert "None" not in r.stderr


@pytest.mark.parametrize("given", ["2", "Run", "run", "RUN", " run "])
def test_clip_by_index_or_by_a_name_in_any_case(clips, tmp_path, given):
    assert bake_range(clips, tmp_path, "--clip", given) == (0.0, 3.0)


@pytest.mark.parametrize("given", ["1", "(unnamed)", "(unnamed clip 1)"])
def test_an_unnamed_clip_by_index_or_as_inspect_shows_it(clips, tmp_path, given):
    assert bake_range(clips, tmp_path, "--clip", given) == (0.0, 6.0)


def test_an_unknown_clip_lists_the_clips_and_suggests_the_closest(clips, tmp_path):
    r = run("bake", clips, "-o", tmp_path / "b.npz", "--clip", "walkin")
    assert error(r) == ("Error: --clip: no clip named 'walkin' (did you mean 'Walking'?) "
                        "(clips: 0 'Walking', 1 (unnamed), 2 'Run'; or an index 0 to 2)")
    r = run("bake", clips, "-o", tmp_path / "b.npz", "--clip", "3")
    assert error(r) == ("Error: --clip: no clip 3 (clips: 0 'Walking', 1 (unnamed), 2 'Run'; "
                        "or an index 0 to 2)")


def test_names_equal_ignoring_case_are_not_guessed_between():
    clips = [Animation("walk"), Animation("Walk")]
    assert find_clip(clips, "Walk") is clips[1]
    with pytest.raises(Skin2GltfError) as e:
        find_clip(clips, "WALK")
    assert str(e.value) == ("--clip: 'WALK' names 2 entries ignoring case: 0 'walk', 1 'Walk'; "
                            "give the exact name or the index")
    named_zero = [Animation("x"), Animation("0")]
    assert find_clip(named_zero, "0") is named_zero[1]  # a name wins over an index


def test_bvh_output_takes_a_clip_index(clips, tmp_path):
    out = tmp_path / "c.bvh"
    r = run("convert", clips, "-o", out, "--clip", "2")
    assert r.exit_code == 0, r.output
    assert "Frame Time: 0.5\n" in out.read_text()  # "Run": a key every 0.5 s


def test_an_unknown_joint_lists_the_joints_by_index(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    r = run("preview", glb, "-o", tmp_path / "x.png", "--mode", "weights", "--joint", "7")
    assert error(r) == ("Error: --joint: no joint 7 (joints: 0 'joint_0', 1 'joint_1', "
                        "2 'joint_2'; or an index 0 to 2)")
    r = run("preview", glb, "-o", tmp_path / "x.png", "--mode", "weights", "--joint", "joint1")
    assert "(did you mean 'joint_1'?)" in error(r)


def test_unnamed_joints_are_told_and_found_as_joint_k():
    names = ["Hips", "", "LeftArm"]
    assert find_joint(names, "joint 1") == find_joint(names, "node_1") == find_joint(names, "1")
    assert find_joint(names, "hips") == 0 and find_joint(names, "LEFTARM") == 2
    with pytest.raises(Skin2GltfError) as e:
        find_joint(names, "Spine")
    assert str(e.value) == ("--joint: no joint named 'Spine' (joints: 0 'Hips', 1 joint 1, "
                            "2 'LeftArm'; or an index 0 to 2)")


def test_inspect_problems_name_unnamed_joints_and_clips_by_index():
    sk = Skeleton(["root", ""], [-1, 0], np.zeros((2, 3)), [[0, 0, 0, 1], [0, 0, 0, 1.5]])
    bad = Channel(1, "rotation", [0, 1], [[0, 0, 0, 1], [0, 0, 0, 2]])
    rig = replace(cylinder(), skeleton=sk, skins=[], meshes=[],
                  animations=[Animation("a"), Animation(None, [bad])])
    problems = check_rig(rig)
    assert "joint 1: rotation is not unit length (|q| = 1.5)" in problems
    assert ("animation '(unnamed clip 1)', rotation of joint 1: rotation keys are not unit "
            "length (|q| from 1 to 2)") in problems


def test_the_writer_names_an_unnamed_node_and_clip_by_index(tmp_path):
    rig = cylinder()
    names = list(rig.skeleton.names)
    names[1] = ""
    close = Channel(1, "rotation", [1.0, 1.0 + 1e-9], [[0, 0, 0, 1]] * 2)  # one time in float32
    rig = replace(rig, skeleton=replace(rig.skeleton, names=names),
                  animations=[Animation(None, [close])])
    with pytest.raises(Skin2GltfError) as e:
        write_gltf(rig, tmp_path / "x.glb")
    assert str(e.value).endswith("animation '(unnamed clip 0)': key times of node 1 are not "
                                 "strictly increasing in float32")


def test_a_joint_map_finds_names_as_joint_does_and_suggests_the_closest(tmp_path):
    from skin2gltf.io.joint_map import read_joint_map

    path = tmp_path / "map.json"
    path.write_text('{\n "hips": "Hips",\n "Spine": "LeftUpleg"\n}\n')
    assert read_joint_map(path, ["Hips", "Spine"], ["Hips", "LeftUpLeg"]) == {0: 0, 1: 1}
    path.write_text('{\n "Hips": "Hips",\n "Spine": "LeftUpLg"\n}\n')
    with pytest.raises(Skin2GltfError) as e:
        read_joint_map(path, ["Hips", "Spine"], ["Hips", "LeftUpLeg"])
    assert str(e.value) == (f"{path}:3: BVH joint 'LeftUpLg' is not in the BVH (did you mean "
                            "'LeftUpLeg'?)")


def test_resample_and_simplify_tell_an_unnamed_clip_by_its_index(clips):
    r = run("convert", clips, "-o", clips.with_name("out.glb"), "--resample", "2",
            "--simplify", "0.5")
    assert r.exit_code == 0, r.output
    told = [line for line in r.stderr.splitlines() if line.startswith(("resampled", "simplified"))]
    assert len(told) == 6
    assert "resampled clip 1 at 2 fps" in r.stderr and "simplified clip 1:" in r.stderr
    assert "simplified clip 'Walking':" in r.stderr
    assert "None" not in r.stderr and "(unnamed)" not in r.stderr


def test_a_lossy_resample_warns_of_an_unnamed_clip_by_its_index(clips):
    r = run("convert", clips, "-o", clips.with_name("out.glb"), "--resample", "1.5")
    assert r.exit_code == 0, r.output
    warned = [line for line in r.stderr.splitlines() if line.startswith("warning: ")]
    assert any(line.startswith("warning: clip 1 resampled at 1.5 fps") for line in warned), warned
    assert "None" not in r.stderr and "(unnamed)" not in r.stderr


def test_a_rig_made_from_another_keeps_that_rigs_clip_numbers():
    """A rig built from another's clips in another order (as --motion puts its clip first)
    numbers them for itself; the first rig's unnamed clip is still clip 0 there."""
    rig = cylinder()
    unnamed = replace(rig.animations[0], name=None)
    first = replace(rig, animations=[unnamed])
    second = replace(first, animations=[replace(unnamed, name="moved"), *first.animations])
    assert [a.title for a in first.animations] == ["clip 0"]
    assert [a.title for a in second.animations] == ["clip 'moved'", "clip 1"]
