"""Text and files at the edges: OBJ and MTL text without newlines, empty or blank, with CR-only
line ends; a missing .mtl or texture (a warning and the default look, as Blender, three.js and
trimesh do); and files that are not what their name says (an error naming what they are)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from helpers.paths import SAMPLES, needs_samples

from skin2gltf.cli import cli
from skin2gltf.io.obj_sk import parse_obj, read_obj

TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
SKELETON = "-1 0 0 0 0 0 0 1\n0 0 1 0 0 0 0 1\n"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def course(tmp_path: Path, obj: str | bytes, name: str = "rig") -> Path:
    """A one-triangle course rig (two joints, no clip) with ``obj`` as its OBJ text."""
    path = tmp_path / f"{name}.obj"
    path.write_bytes(obj.encode() if isinstance(obj, str) else obj)
    (tmp_path / f"{name}.skeleton").write_text(SKELETON)
    return path


# ---- OBJ text without a newline, empty, blank ------------------------------------------------


@pytest.mark.parametrize("data, line", [
    (b"# box", 1),  # no newline at all: was an IndexError in _Tokens
    (b"#", 1),
    (b"# a\n# b", 2),  # a comment on a last line without its newline
    (b"  \n\t ", 2),
    (b"\r\r\r", 3),
])
def test_obj_without_faces_is_one_error_line_not_a_traceback(tmp_path, data, line):
    obj = course(tmp_path, data)
    r = run("inspect", obj)
    assert r.exit_code == 2, r.output
    assert r.stderr == f"Error: {obj}:{line}: end of file: no faces (f lines)\n"


@pytest.mark.parametrize("ext, kind", [(".obj", "OBJ text"), (".gltf", "glTF"), (".glb", "glTF"),
                                       (".bvh", "BVH text")])
def test_an_empty_file_says_so(tmp_path, ext, kind):
    path = course(tmp_path, b"") if ext == ".obj" else tmp_path / f"e{ext}"
    path.write_bytes(b"")
    r = run("inspect", path)
    assert r.exit_code == 2
    assert r.stderr == f"Error: {path}: is an empty file (0 bytes), not {kind}\n"


def test_comment_without_newline_after_the_faces_is_read(tmp_path):
    text = TRI + "f 1 2 3\n# the end"
    assert parse_obj(text, "a.obj").faces.tolist() == [[0, 1, 2]]


def test_last_sk_line_without_newline_is_read(tmp_path):
    text = TRI + "sk 0 1\nsk 0 0.5 1 0.5\nf 1 2 3\nsk 1 1"
    got = parse_obj(text, "a.obj", joint_count=2)
    assert got.weights[:, :2].tolist() == [[1.0, 0.0], [0.5, 0.5], [1.0, 0.0]]
    assert got.joints[2, 0] == 1


def test_cr_only_line_ends_read_as_lines(tmp_path):
    """Classic Mac OS text (CR alone ends a line) reads as trimesh and Blender read it: the
    same data as the LF file, and line numbers as an editor shows them."""
    lf = TRI + "vt 0 0\nvt 1 0\nvt 0 1\nsk 0 1\nsk 1 1\nsk 0 1\nf 1/1 2/2 3/3\n"
    a = read_obj(course(tmp_path, lf, "lf"), joint_count=2)
    b = read_obj(course(tmp_path, lf.replace("\n", "\r"), "cr"), joint_count=2)
    for key in ("positions", "faces", "uvs", "joints", "weights"):
        assert getattr(a, key).tobytes() == getattr(b, key).tobytes(), key
    bad = course(tmp_path, "v 0 0 0\rv 1 0\r", "badcr")
    r = run("inspect", bad)
    assert r.exit_code == 2
    assert r.stderr.startswith(f"Error: {bad}:2: v: expected 3 coordinates")


# ---- a missing .mtl or texture: a warning, and the default look ------------------------------


OBJ_MTL = "mtllib look.mtl\nusemtl red\n" + TRI + "vt 0 0\nsk 0 1\nsk 0 1\nsk 1 1\nf 1/1 2/1 3/1\n"


def test_missing_mtl_warns_and_uses_the_default_material(tmp_path):
    obj = course(tmp_path, OBJ_MTL)
    out = tmp_path / "o.glb"
    r = run("convert", obj, "-o", out)
    assert r.exit_code == 0, r.output
    assert f"warning: {obj}:1: mtllib: {tmp_path / 'look.mtl'} not found; its materials are " \
           "drawn with the default material" in r.stderr.splitlines()
    from skin2gltf.io.gltf_read import read_gltf

    rig = read_gltf(out)
    assert rig.scene.materials == [{"name": "red"}]  # glTF's default material, named
    assert len(rig.meshes[0].faces) == 1


def test_quiet_hides_the_missing_mtl_warning(tmp_path):
    obj = course(tmp_path, OBJ_MTL)
    r = run("convert", obj, "-o", tmp_path / "o.glb", "-q")
    assert r.exit_code == 0 and r.stderr == ""


def test_missing_texture_warns_and_draws_untextured(tmp_path):
    obj = course(tmp_path, OBJ_MTL)
    (tmp_path / "look.mtl").write_text("newmtl red\nKd 1 0 0\nmap_Kd skin.png\n")
    out = tmp_path / "o.glb"
    r = run("convert", obj, "-o", out)
    assert r.exit_code == 0, r.output
    assert f"warning: {tmp_path / 'look.mtl'}:3: map_Kd: {tmp_path / 'skin.png'} not found; " \
           "drawn untextured" in r.stderr.splitlines()
    from skin2gltf.io.gltf_read import read_gltf

    rig = read_gltf(out)
    (mat,) = rig.scene.materials
    assert mat["pbrMetallicRoughness"]["baseColorFactor"] == [1.0, 0.0, 0.0, 1.0]
    assert "baseColorTexture" not in mat["pbrMetallicRoughness"]
    assert rig.scene.images == [] and rig.scene.textures == []


def test_broken_mtl_stays_an_error(tmp_path):
    obj = course(tmp_path, OBJ_MTL)
    (tmp_path / "look.mtl").write_text("newmtl red\nKd 1 0\n")
    r = run("convert", obj, "-o", tmp_path / "o.glb")
    assert r.exit_code == 2
    assert r.stderr == (f"Error: {tmp_path / 'look.mtl'}:2: Kd: expected 3 numbers 'r g b', "
                        "found 2 fields\n")


def test_mtllib_naming_a_folder_stays_an_error(tmp_path):
    obj = course(tmp_path, OBJ_MTL)
    (tmp_path / "look.mtl").mkdir()
    r = run("convert", obj, "-o", tmp_path / "o.glb")
    assert r.exit_code == 2 and "look.mtl" in r.stderr


def test_mtl_with_cr_only_line_ends(tmp_path):
    obj = course(tmp_path, OBJ_MTL)
    (tmp_path / "look.mtl").write_bytes(b"newmtl red\rKd 0 0 1\rd 0.5\r")
    out = tmp_path / "o.gltf"
    r = run("convert", obj, "-o", out, "--embed")
    assert r.exit_code == 0, r.output
    from skin2gltf.io.gltf_read import read_gltf

    (mat,) = read_gltf(out).scene.materials
    assert mat["pbrMetallicRoughness"]["baseColorFactor"] == [0.0, 0.0, 1.0, 0.5]


# ---- files that are not what their name says --------------------------------------------------


MAGICS = [
    (b"\x89PNG\r\n\x1a\n" + bytes(24), "a PNG image"),
    (b"\xff\xd8\xff\xe0" + bytes(24), "a JPEG image"),
    (b"GIF89a" + bytes(24), "a GIF image"),
    (b"RIFF\x10\0\0\0WEBPVP8 " + bytes(12), "a WebP image"),
    (b"PK\x03\x04" + bytes(24), "a zip archive (unpack it first)"),
    (b"%PDF-1.7\n" + bytes(24), "a PDF document"),
    (b"\x1f\x8b\x08\0" + bytes(24), "a gzip archive (unpack it first)"),
    (b"Kaydara FBX Binary  \0\x1a\0" + bytes(8),
     "an FBX file (export glTF from your tool, or use FBX2glTF)"),
]


@pytest.mark.parametrize("ext, kind", [(".glb", "glTF"), (".gltf", "glTF"), (".obj", "OBJ text"),
                                       (".bvh", "BVH text")])
@pytest.mark.parametrize("data, what", MAGICS, ids=[w.split()[1] for _, w in MAGICS])
def test_a_file_that_is_not_what_its_name_says_is_named_for_what_it_is(tmp_path, data, what,
                                                                         ext, kind):
    path = tmp_path / f"thing{ext}"
    path.write_bytes(data)
    r = run("inspect", path)
    assert r.exit_code == 2
    assert r.stderr == f"Error: {path}: is {what}, not {kind}\n"


@needs_samples
def test_glb_named_gltf_and_gltf_named_glb_are_read_by_content(tmp_path):
    fox = tmp_path / "fox.gltf"
    shutil.copy(SAMPLES / "Fox.glb", fox)
    simple = tmp_path / "simple.glb"
    shutil.copy(SAMPLES / "SimpleSkin.gltf", simple)
    for path, first in ((fox, "rig fox: 26 nodes"), (simple, "rig simple: 3 nodes")):
        r = run("inspect", path)
        assert r.exit_code == 0, r.output
        assert r.stdout.startswith(first)


@needs_samples
def test_gltf_named_obj_or_bvh_says_so(tmp_path):
    glb = tmp_path / "fox.obj"
    shutil.copy(SAMPLES / "Fox.glb", glb)
    js = tmp_path / "simple.bvh"
    shutil.copy(SAMPLES / "SimpleSkin.gltf", js)
    assert run("inspect", glb).stderr == (f"Error: {glb}: is a GLB (binary glTF) file, "
                                          "not OBJ text\n")
    assert run("inspect", js).stderr == f"Error: {js}: is JSON (a .gltf?), not BVH text\n"


def test_sniffing_does_not_read_a_pipe(tmp_path):
    """Standard input's rig is sniffed from its temporary copy; a named pipe is never opened
    twice (its first bytes would be lost to the reader)."""
    import os

    from skin2gltf.io.load import sniffed

    fifo = tmp_path / "p.glb"
    os.mkfifo(fifo)
    assert sniffed(fifo) is None  # returns at once: a FIFO is not opened
