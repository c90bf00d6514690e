"""`batch` knows an output is up to date by the content of everything the rig is read from
(SHA-256 in DST/.skin2gltf-batch.json), not by modification times: a source replaced by an
older file, or replaced while it converts, is converted again; so is a rig whose sidecar,
material, texture, buffer or image changed, whose options changed, or whose output is not the
one written. DST = SRC and DST inside SRC are refused."""

import io
import json
import os
import threading
import time

import pytest
from click.testing import CliRunner
from helpers.gltf_raw import Raw
from PIL import Image as PILImage

import skin2gltf.io.load
from skin2gltf import batch as batch_module
from skin2gltf.cli import cli
from skin2gltf.generate import cylinder
from skin2gltf.io.course import write_course_rig
from skin2gltf.io.gltf_write import write_gltf

OLD = time.time() - 1000


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def converted(result):
    assert result.exit_code == 0, result.output
    return sorted(ln.split()[1] for ln in result.stderr.splitlines()
                  if ln.startswith("converted "))


def png(color):
    out = io.BytesIO()
    PILImage.new("RGB", (2, 2), color).save(out, "PNG")
    return out.getvalue()


def course(folder, name, length=4.0):
    rig = cylinder(segments=6, rings=3, length=length)
    write_course_rig(folder, name, rig.skeleton, rig.meshes[0])


def length(glb):
    """The rig's longest extent (the cylinder's length)."""
    raw = Raw(glb)
    p = raw.accessor(raw.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    return float((p.max(axis=0) - p.min(axis=0)).max())


def age(folder):
    for p in folder.iterdir():
        os.utime(p, (OLD, OLD))


def test_a_source_replaced_by_an_older_file_is_converted_again(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    course(src, "leg")
    age(src)
    assert converted(run("batch", src, dst, "-v")) == [str(src / "arm.obj"), str(src / "leg.obj")]
    assert length(dst / "arm.glb") == pytest.approx(4.0, abs=1e-5)
    other = tmp_path / "other"
    other.mkdir()
    course(other, "arm", length=6.0)
    for suffix in (".obj", ".skeleton"):  # a copy kept from long ago: older than the output
        os.replace(other / f"arm{suffix}", src / f"arm{suffix}")
    age(src)
    assert converted(run("batch", src, dst, "-v")) == [str(src / "arm.obj")]
    assert length(dst / "arm.glb") == pytest.approx(6.0, abs=1e-5)


def test_a_source_replaced_while_it_converts_is_converted_again(tmp_path, monkeypatch):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    spare = tmp_path / "spare"
    spare.mkdir()
    course(spare, "arm", length=6.0)
    real = skin2gltf.io.load.load_rig

    def read_then_replace(path, **kw):
        rig = real(path, **kw)
        for suffix in (".obj", ".skeleton"):  # replaced once read, before the output is written
            if (spare / f"arm{suffix}").exists():
                os.replace(spare / f"arm{suffix}", src / f"arm{suffix}")
        return rig

    monkeypatch.setattr(skin2gltf.io.load, "load_rig", read_then_replace)
    assert converted(run("batch", src, dst, "-v")) == [str(src / "arm.obj")]
    assert length(dst / "arm.glb") == pytest.approx(4.0, abs=1e-5)  # the old one
    monkeypatch.setattr(skin2gltf.io.load, "load_rig", real)
    assert converted(run("batch", src, dst, "-v")) == [str(src / "arm.obj")]
    assert length(dst / "arm.glb") == pytest.approx(6.0, abs=1e-5)
    assert converted(run("batch", src, dst, "-v")) == []


def textured_obj(src):
    """A course rig whose OBJ names a material library, whose material names a texture."""
    course(src, "skin")
    obj = (src / "skin.obj").read_text()
    n = obj.count("\nv ") + obj.startswith("v ")
    uvs = "".join("vt 0.5 0.5\n" for _ in range(n))
    faces = [ln for ln in obj.splitlines() if ln.startswith("f ")]
    rest = [ln for ln in obj.splitlines() if not ln.startswith("f ")]
    faces = ["f " + " ".join(f"{c.split('/')[0]}/{c.split('/')[0]}/{c.split('/')[-1]}"
                             for c in ln.split()[1:]) for ln in faces]
    (src / "skin.obj").write_text("mtllib looks.mtl\n" + "\n".join(rest) + "\n" + uvs
                                  + "usemtl red\n" + "\n".join(faces) + "\n")
    (src / "looks.mtl").write_text("newmtl red\nKd 1 0 0\nmap_Kd tex/red.png\n")
    (src / "tex").mkdir()
    (src / "tex" / "red.png").write_bytes(png("red"))


def gltf_with_image(src):
    rig = cylinder(segments=6, rings=3)
    write_gltf(rig, src / "tube.gltf")
    doc = json.loads((src / "tube.gltf").read_text())
    doc["images"] = [{"uri": "tube%20skin.png"}]  # percent-encoded, as glTF URIs are
    doc["textures"] = [{"source": 0}]
    (src / "tube.gltf").write_text(json.dumps(doc))
    (src / "tube skin.png").write_bytes(png("blue"))


def append(path, data=b"\n# edited\n"):
    with open(path, "ab") as f:
        f.write(data)


@pytest.mark.parametrize(("change", "redone"), [
    (lambda s: append(s / "looks.mtl"), "skin.obj"),  # the mtllib an OBJ names
    (lambda s: (s / "tex" / "red.png").write_bytes(png("green")), "skin.obj"),  # its map_Kd
    (lambda s: append(s / "skin.skeleton"), "skin.obj"),
    (lambda s: (s / "tube skin.png").write_bytes(png("green")), "tube.gltf"),  # a glTF image
    (lambda s: append(next(s.glob("tube*.bin")), b"\0\0\0\0"), "tube.gltf"),  # its buffer
    (lambda s: (s / "skin.animations").write_text(  # a file looked for, and now there
        "\n".join(["0 0 0 0 0 0 1"] * 3) + "\n"), "skin.obj"),
])
def test_a_change_to_any_file_a_rig_is_read_from_converts_that_rig_again(tmp_path, change,
                                                                            redone):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    textured_obj(src)
    gltf_with_image(src)
    first = run("batch", src, dst, "-v")
    assert converted(first) == [str(src / "skin.obj"), str(src / "tube.gltf")]
    assert "skipped" not in first.stderr  # the sidecars, textures and tex/ belong to rigs
    age(src)
    assert converted(run("batch", src, dst, "-v")) == []
    change(src)
    age(src)
    assert converted(run("batch", src, dst, "-v")) == [str(src / redone)]


def test_a_change_of_options_tool_or_output_converts_again(tmp_path, monkeypatch):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    assert converted(run("batch", src, dst, "-v")) == [str(src / "arm.obj")]
    assert converted(run("batch", src, dst, "-v", "--seconds-per-key", "0.5")) == [
        str(src / "arm.obj")]
    assert converted(run("batch", src, dst, "-v", "--seconds-per-key", "0.5")) == []
    monkeypatch.setattr(batch_module, "tool_hash", lambda: "another version")
    assert converted(run("batch", src, dst, "-v", "--seconds-per-key", "0.5")) == [
        str(src / "arm.obj")]
    out = dst / "arm.glb"
    out.write_bytes(out.read_bytes()[:-4] + b"    ")  # edited by hand, newer than the rig
    assert converted(run("batch", src, dst, "-v", "--seconds-per-key", "0.5")) == [
        str(src / "arm.obj")]
    out.unlink()
    assert converted(run("batch", src, dst, "-v", "--seconds-per-key", "0.5")) == [
        str(src / "arm.obj")]


def test_dst_equal_to_or_inside_src_is_refused(tmp_path):
    src = tmp_path / "rigs"
    src.mkdir()
    course(src, "arm")
    before = sorted(p.name for p in src.iterdir())
    r = run("batch", src, src)
    assert r.exit_code == 2
    assert r.stderr.splitlines() == [
        f"Error: {src}: DST is SRC ({src.resolve()}): outputs would mix with the rigs they "
        "are made from; give a DST outside SRC"]
    os.chdir(tmp_path)
    r = run("batch", "rigs/", "./rigs/../rigs/out")  # spelled differently, inside all the same
    assert r.exit_code == 2
    assert r.stderr.splitlines() == [
        f"Error: rigs/../rigs/out: DST is inside SRC ({src.resolve()}): outputs would mix with "
        "the rigs they are made from; give a DST outside SRC"]
    assert sorted(p.name for p in src.iterdir()) == before  # out/ was created, then removed


def test_hashing_never_opens_a_fifo_for_a_blocking_read(tmp_path):
    from skin2gltf.batch import file_hash

    fifo = tmp_path / "arm.animations"
    os.mkfifo(fifo)
    got = []
    t = threading.Thread(target=lambda: got.append(file_hash(fifo)), daemon=True)
    t.start()
    t.join(10)
    assert got == ["not a regular file"]
    assert file_hash(tmp_path / "absent") is None
    (tmp_path / "x").write_bytes(b"abc")  # SHA-256 of "abc" (FIPS 180-2, appendix B.1)
    assert file_hash(tmp_path / "x") == (
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad")


def test_a_link_out_of_src_is_recorded_as_such_and_never_read(tmp_path):
    import hashlib

    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"0 0 0 0 0 0 1\n" * 3)  # would even parse as key poses
    (src / "arm.animations").symlink_to(secret)
    run("batch", src, dst)
    text = (dst / ".skin2gltf-batch.json").read_text()
    assert hashlib.sha256(secret.read_bytes()).hexdigest() not in text
    assert f'"{secret}": "outside SRC"' in text



def test_planning_reads_sources_as_the_readers_do(tmp_path):
    """The list of sources is found by reading the OBJ's mtllib the way the readers read it: a
    .mtl linked out of the rig's folder is not read (so what it names is not listed), and a
    FIFO named as .mtl is not opened (planning does not block)."""
    from skin2gltf.io.sources import rig_sources

    src = tmp_path / "src"
    src.mkdir()
    outside = tmp_path / "secret"
    outside.mkdir()
    (outside / "look.mtl").write_text("newmtl m\nmap_Kd named_by_outside.png\n")
    obj = src / "rig.obj"
    obj.write_text("mtllib look.mtl\nmtllib pipe.mtl\nv 0 0 0\n")
    (src / "look.mtl").symlink_to(outside / "look.mtl")
    os.mkfifo(src / "pipe.mtl")
    found: list = []
    worker = threading.Thread(target=lambda: found.extend(rig_sources(obj)), daemon=True)
    worker.start()
    worker.join(10)
    assert not worker.is_alive(), "planning blocked on a FIFO named by mtllib"
    assert src / "look.mtl" in found and src / "pipe.mtl" in found
    assert src / "named_by_outside.png" not in found
