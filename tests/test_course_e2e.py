"""Course files -> skinned glTF -> three.js equals our own evaluation of the rig.

Small rigs are built here as text files: deep chains, branching trees, six-pair `sk` lines with
unnormalised sums; the monster is the bundled fixture.
"""

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT
from oracles import assert_valid, replay
from scipy.spatial.transform import Rotation

from skin2gltf.cli import cli
from skin2gltf.io.course import read_course_rig
from skin2gltf.skinning import limit_influences, linear_blend, skinning_matrices, world_matrices


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def write_rig(d, name, parents, keys=5, vertices=400, pairs=6, nonzero=4, seed=0):
    """Write NAME.obj/.skeleton/.animations with random but valid content."""
    rng = np.random.default_rng(seed)
    j = len(parents)
    t = rng.normal(scale=0.5, size=(j, 3))
    q = Rotation.random(j, random_state=seed).as_quat()
    lines = ["# a test skeleton"]
    for i, p in enumerate(parents):
        lines.append(f"{p} " + " ".join(repr(float(x)) for x in (*t[i], *q[i])) + f" # bone{i}")
    (d / f"{name}.skeleton").write_text("\n".join(lines) + "\n")
    anim = []
    for _k in range(keys):
        kq = Rotation.random(j, random_state=int(rng.integers(1 << 30))).as_quat()
        kt = t + rng.normal(scale=0.1, size=(j, 3))
        for i in range(j):
            anim.append(" ".join(repr(float(x)) for x in (*kt[i], *kq[i])))
    (d / f"{name}.animations").write_text("\n".join(anim) + "\n")
    pos = rng.normal(size=(vertices, 3))
    obj = [f"v {x!r} {y!r} {z!r}" for x, y, z in pos.tolist()]
    for _v in range(vertices):
        js = rng.choice(j, size=min(pairs, j), replace=False)
        ws = np.zeros(len(js))
        ws[:nonzero] = rng.uniform(0.2, 3.0, size=min(nonzero, len(js)))  # unnormalised
        pairs_text = (f"{a} {b!r}" for a, b in zip(js.tolist(), ws.tolist(), strict=True))
        obj.append("sk " + " ".join(pairs_text))
    tris = rng.integers(1, vertices + 1, size=(vertices, 3))
    distinct = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    tris = tris[distinct]
    obj += [f"f {a} {b} {c}" for a, b, c in tris.tolist()]
    (d / f"{name}.obj").write_text("\n".join(obj) + "\n")
    return d / f"{name}.obj"


def evaluate_as_exported(rig, times, influences=4):
    """Our evaluation of the rig as the glTF carries it (the heaviest four influences)."""
    s = skinning_matrices(rig, world_matrices(rig.skeleton, rig.animations[0], times))
    m = rig.meshes[0]
    j, w = limit_influences(m.joints, m.weights, influences)
    return linear_blend(m.positions, j, w, s)


def compare(obj, out_glb, times, engine="three", influences=4, **course):
    rig = read_course_rig(obj, **course)
    ours = evaluate_as_exported(rig, times, influences)
    theirs = replay(out_glb, times, engine=engine)["meshes"][0]["positions"]
    diag = np.linalg.norm(ours.max(axis=(0, 1)) - ours.min(axis=(0, 1)))
    err = np.abs(ours - theirs).max()
    assert err <= 1e-5 * diag, f"three.js differs by {err:.3g} (diag {diag:.3g})"
    return ours, theirs


CHAIN = [-1] + list(range(15))  # 16 joints deep
TREE = [-1, 0, 0, 1, 1, 2, 2, 3, 4, 5, 6, 0, 11, 12]


@pytest.mark.parametrize("parents,playback,up", [(CHAIN, "loop", "y"), (TREE, "pingpong", "z"),
                                                 (TREE, "once", "y")])
def test_small_rigs_replay_like_our_evaluation(tmp_path, parents, playback, up, engine):
    obj = write_rig(tmp_path, "rig", parents, seed=len(parents))
    out = tmp_path / "rig.glb"
    r = run("convert", obj, "-o", out, "--playback", playback, "--up", up,
            "--seconds-per-key", "0.5")
    assert r.exit_code == 0, r.output
    assert_valid(out)
    keys = {"loop": 5, "pingpong": 8, "once": 4}[playback] * 0.5
    times = np.linspace(0, keys, 4 * int(keys / 0.5) + 1)  # every key and three between each
    compare(obj, out, times, engine, up=up, playback=playback, seconds_per_key=0.5)


def test_six_influences_keep_the_heaviest_four_and_eight_keeps_all(tmp_path, engine):
    obj = write_rig(tmp_path, "six", TREE, nonzero=6, seed=3)
    out4, out8 = tmp_path / "six4.glb", tmp_path / "six8.glb"
    assert run("convert", obj, "-o", out4).exit_code == 0
    assert run("convert", obj, "-o", out8, "--max-influences", "8").exit_code == 0
    assert_valid(out4)
    assert_valid(out8)
    times = np.linspace(0, 5, 11)
    compare(obj, out4, times, engine)
    if engine == "babylon":
        # Babylon reads JOINTS_1/WEIGHTS_1 too: it plays all six influences of the 8-file ...
        compare(obj, out8, times, engine, influences=8)
    else:
        # ... where three.js reads only JOINTS_0/WEIGHTS_0 (the heaviest four, not renormalised).
        rig = read_course_rig(obj)
        all_six = evaluate_as_exported(rig, times, 8)
        theirs = replay(out8, times)["meshes"][0]["positions"]
        assert np.abs(theirs - all_six).max() > 1e-3 * np.ptp(all_six, axis=(0, 1)).max()


def test_root_motion_walks_forward_then_back_in_three(tmp_path, engine):
    obj = write_rig(tmp_path, "walker", TREE, keys=4, seed=5)
    out = tmp_path / "walker.glb"
    r = run("convert", obj, "-o", out, "--playback", "pingpong", "--root-motion", "0,0,3")
    assert r.exit_code == 0, r.output
    times = np.array([0.0, 1.5, 3.0, 4.5, 6.0])
    ours, theirs = compare(obj, out, times, engine, playback="pingpong", root_motion=[0, 0, 3])
    plain = tmp_path / "plain.glb"
    assert run("convert", obj, "-o", plain, "--playback", "pingpong").exit_code == 0
    base = replay(plain, times, engine=engine)["meshes"][0]["positions"]
    shift = (theirs - base).mean(axis=1)
    assert np.allclose(shift, [[0, 0, 0], [0, 0, 1.5], [0, 0, 3], [0, 0, 1.5], [0, 0, 0]],
                       atol=1e-5)


MONSTER = ROOT / "fixtures" / "monster.obj"


def test_the_monster_replays_like_our_evaluation(tmp_path, engine):
    out = tmp_path / "monster.glb"
    r = run("convert", MONSTER, "-o", out)
    assert r.exit_code == 0, r.output
    assert_valid(out)
    rig = read_course_rig(MONSTER)
    keys = rig.animations[0].key_count
    times = np.linspace(0, rig.animations[0].duration, 2 * (keys - 1) + 1)  # keys and midpoints
    compare(MONSTER, out, times, engine)


def test_bake_with_max_influences_equals_three_playing_the_converted_file(tmp_path, engine):
    obj = write_rig(tmp_path, "six", TREE, nonzero=6, seed=11)
    glb, npz, full = tmp_path / "six.glb", tmp_path / "six.npz", tmp_path / "full.npz"
    assert run("convert", obj, "-o", glb).exit_code == 0
    r = run("bake", obj, "-o", npz, "--fps", "2", "--max-influences", "4")
    assert r.exit_code == 0, r.output
    assert run("bake", obj, "-o", full, "--fps", "2").exit_code == 0
    baked = np.load(npz)
    theirs = replay(glb, baked["times"], engine=engine)["meshes"][0]["positions"]
    ours = baked["positions"].astype(np.float64)
    diag = np.linalg.norm(ours.max(axis=(0, 1)) - ours.min(axis=(0, 1)))
    assert np.abs(ours - theirs).max() <= 1e-5 * diag
    assert np.abs(np.load(full)["positions"] - ours).max() > 1e-3  # six influences differ
