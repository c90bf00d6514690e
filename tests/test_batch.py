"""`make batch`: every rig in SRC becomes DST/<name>.glb, rebuilding only what changed."""

import os
import shutil
import subprocess
import time

from conftest import ROOT, SAMPLES, needs_samples
from oracles import assert_valid

from skin2gltf.generate import cylinder
from skin2gltf.io.course import write_course_rig
from skin2gltf.io.gltf_write import write_gltf


def make(*args):
    return subprocess.run(["make", "--no-print-directory", "-C", str(ROOT), *args],
                          capture_output=True, text=True, timeout=300)


@needs_samples
def test_batch_converts_all_and_rebuilds_only_what_changed(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    rig = cylinder(segments=6, rings=3)
    write_course_rig(src, "arm", rig.skeleton, rig.meshes[0])
    shutil.copy(SAMPLES / "SimpleSkin.gltf", src / "simple.gltf")
    write_gltf(rig, src / "tube.glb")
    old = time.time() - 100
    for p in src.iterdir():
        os.utime(p, (old, old))
    r = make("batch", f"SRC={src}", f"DST={dst}", "-j2")
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(p.name for p in dst.iterdir()) == ["arm.glb", "simple.glb", "tube.glb"]
    for p in dst.iterdir():
        assert_valid(p)
    again = make("batch", f"SRC={src}", f"DST={dst}", "-n")
    assert "convert" not in again.stdout, again.stdout
    os.utime(src / "arm.skeleton", None)  # a sidecar changed: only that rig is redone
    third = make("batch", f"SRC={src}", f"DST={dst}", "-n")
    lines = [ln for ln in third.stdout.splitlines() if " convert " in ln]
    assert len(lines) == 1 and "arm.obj" in lines[0], third.stdout
