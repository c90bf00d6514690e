"""`skin2gltf batch` (and `make batch`, which calls it): every rig in SRC becomes
DST/<name>.glb, rebuilding only what changed (by content); failures are reported, one line
each. Freshness in detail: test_batch_freshness.py; options and sidecars:
test_batch_options.py; signals: test_batch_signals.py."""

import os
import subprocess
import time

import pytest
from click.testing import CliRunner
from helpers.gltf_raw import Raw
from helpers.oracles import assert_valid
from helpers.paths import ROOT

from skin2gltf.batch import in_shard, parse_shard
from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.course import write_course_rig
from skin2gltf.io.gltf_write import write_gltf

GOOD = ["arm", "simple", "tube"]
BOOKS = [".skin2gltf-batch.json", ".skin2gltf-batch.lock"]  # the manifest, its lock


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def make_src(src, broken=True):
    src.mkdir()
    rig = cylinder(segments=6, rings=3)
    write_course_rig(src, "arm", rig.skeleton, rig.meshes[0])
    write_gltf(rig, src / "arm.gltf")  # same name as the OBJ: the OBJ wins
    write_gltf(rig, src / "simple.gltf")  # with simple.<hash8>.bin beside it
    write_gltf(rig, src / "tube.glb")
    if broken:
        (src / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 0 1\nsk 0 1\nf 1 2 3\n")
        (src / "broken.skeleton").write_text("-1 0 0 0 0 0 0 1\n")
    (src / "notes.txt").write_text("not a rig")
    old = time.time() - 100
    for p in src.iterdir():
        os.utime(p, (old, old))


def mtimes(dst):
    return {p.name: p.stat().st_mtime_ns for p in dst.glob("*.glb")}


def converted(result):
    return sorted(ln.split()[1] for ln in result.stderr.splitlines()
                  if ln.startswith("converted "))


def test_batch_converts_all_but_the_broken_rig_and_rebuilds_only_what_changed(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "out" / "dst"
    make_src(src)
    r = run("batch", src, dst, "-j", "2")
    assert r.exit_code == 1, r.output
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("Error:")]
    assert errors == [f"Error: {src / 'broken.obj'}:6: end of file: 2 sk lines for 3 v lines"]
    assert r.stderr.splitlines()[-1] == "batch: 3 rigs converted, 0 up to date, 1 failed (of 4)"
    assert sorted(p.name for p in dst.glob("*.glb")) == [f"{n}.glb" for n in GOOD]
    for p in dst.glob("*.glb"):
        assert_valid(p)
    assert Raw(dst / "arm.glb").json["meshes"][0]["name"] == "arm"  # from arm.obj

    before = mtimes(dst)
    again = run("batch", src, dst, "-v")
    assert converted(again) == [] and mtimes(dst) == before
    assert again.exit_code == 1  # the broken rig is reported again, not retried
    assert [ln for ln in again.stderr.splitlines() if ln.startswith("Error:")] == errors
    assert again.stderr.splitlines()[-1] == (
        "batch: 0 rigs converted, 3 up to date, 1 failed (of 4)")

    os.utime(src / "arm.skeleton", None)  # touched, same content: nothing to do
    assert converted(run("batch", src, dst, "-v")) == []
    with open(src / "arm.skeleton", "a") as f:  # a sidecar changed: only that rig is redone
        f.write("# edited\n")
    third = run("batch", src, dst, "-v")
    assert converted(third) == [str(src / "arm.obj")]
    (simple_bin,) = src.glob("simple.*.bin")
    with open(simple_bin, "ab") as f:  # the .bin a .gltf names
        f.write(b"\0\0\0\0")
    assert converted(run("batch", src, dst, "-v")) == [str(src / "simple.gltf")]
    (src / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 0 1\nsk 0 1\nsk 0 1\n"
                                    "f 1 2 3\n")  # fixed
    fixed = run("batch", src, dst, "-v")
    assert fixed.exit_code == 0 and converted(fixed) == [str(src / "broken.obj")]
    # The kept failure is forgotten once the rig converts.
    assert sorted(p.name for p in dst.iterdir()) == sorted(
        [f"{n}.glb" for n in [*GOOD, "broken"]] + BOOKS)
    from skin2gltf.batch import load_manifest

    assert all(r["error"] is None for r in load_manifest(dst).values())


def test_shards_split_the_collection_exactly(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    make_src(src)
    names = []
    for k in (1, 2):
        r = run("batch", src, dst, "--shard", f"{k}/2", "-v")
        names += converted(r) + [ln for ln in r.stderr.splitlines() if ln.startswith("failed ")]
    assert len(names) == 4
    assert sorted(p.name for p in dst.glob("*.glb")) == [f"{n}.glb" for n in GOOD]
    for n in ("arm", "broken", "simple", "tube", "a" * 40):
        assert [in_shard(n, (k, 3)) for k in (1, 2, 3)].count(True) == 1
    assert parse_shard("2/5") == (2, 5)
    for bad in ("0/2", "3/2", "1", "a/b"):
        with pytest.raises(Skin2GltfError, match="--shard"):
            parse_shard(bad)


def test_make_batch_calls_the_command(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    make_src(src, broken=False)
    r = subprocess.run(["make", "--no-print-directory", "-C", str(ROOT), "batch", f"SRC={src}",
                        f"DST={dst}", "JOBS=2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"skin2gltf batch {src} {dst} -j 2" in r.stdout
    assert "scale" not in r.stdout  # no BVH scale forced on every rig
    assert sorted(p.name for p in dst.glob("*.glb")) == [f"{n}.glb" for n in GOOD]
