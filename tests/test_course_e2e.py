"""Course files -> skinned glTF -> three.js equals an evaluation of the files written here.

Small rigs are built here as text files: deep chains, branching trees, six-pair `sk` lines with
unnormalised sums; the monster is the bundled fixture. The reference reads the files with a
few lines of numpy and evaluates them with scipy (FK, slerp between keys, bind inverses, the
heaviest four influences), so three.js judges the readers as well as the writer.
"""

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.arrays import read_npz
from helpers.course import TREE, _numbers, reference, write_rig
from helpers.oracles import assert_valid, replay
from helpers.paths import ROOT

from skin2gltf.cli import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def compare(obj, out_glb, times, engine="three", **options):
    ours = reference(obj, times, **options)
    theirs = replay(out_glb, times, engine=engine)["meshes"][0]["positions"]
    assert ours.shape == theirs.shape
    diag = np.linalg.norm(ours.max(axis=(0, 1)) - ours.min(axis=(0, 1)))
    err = np.abs(ours - theirs).max()
    assert err <= 1e-5 * diag, f"three.js differs by {err:.3g} (diag {diag:.3g})"
    return ours, theirs


CHAIN = [-1] + list(range(15))  # 16 joints deep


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
    assert run("convert", obj, "-o", out4, "--up", "y").exit_code == 0
    assert run("convert", obj, "-o", out8, "--max-influences", "8", "--up", "y").exit_code == 0
    assert_valid(out4)
    assert_valid(out8)
    times = np.linspace(0, 5, 11)
    compare(obj, out4, times, engine)
    if engine == "babylon":
        # Babylon reads JOINTS_1/WEIGHTS_1 too: it plays all six influences of the 8-file ...
        compare(obj, out8, times, engine, influences=8)
    else:
        # ... where three.js reads only JOINTS_0/WEIGHTS_0 (the heaviest four, not renormalised).
        all_six = reference(obj, times, influences=8)
        theirs = replay(out8, times)["meshes"][0]["positions"]
        assert np.abs(theirs - all_six).max() > 1e-3 * np.ptp(all_six, axis=(0, 1)).max()


def test_root_motion_walks_forward_then_back_in_three(tmp_path, engine):
    obj = write_rig(tmp_path, "walker", TREE, keys=4, seed=5)
    out = tmp_path / "walker.glb"
    r = run("convert", obj, "-o", out, "--playback", "pingpong", "--root-motion", "0,0,3",
            "--up", "y")
    assert r.exit_code == 0, r.output
    times = np.array([0.0, 1.5, 3.0, 4.5, 6.0])
    ours, theirs = compare(obj, out, times, engine, playback="pingpong", root_motion=[0, 0, 3])
    plain = tmp_path / "plain.glb"
    assert run("convert", obj, "-o", plain, "--playback", "pingpong", "--up", "y").exit_code == 0
    base = replay(plain, times, engine=engine)["meshes"][0]["positions"]
    shift = (theirs - base).mean(axis=1)
    assert np.allclose(shift, [[0, 0, 0], [0, 0, 1.5], [0, 0, 3], [0, 0, 1.5], [0, 0, 0]],
                       atol=1e-5)


MONSTER = ROOT / "fixtures" / "monster.obj"


def test_a_z_up_course_rig_stands_upright_with_no_option(tmp_path):
    """A pole along +z (the course's up) on a two-joint chain; three.js sees it along +y."""
    (tmp_path / "pole.skeleton").write_text("-1 0 0 0 0 0 0 1 # base\n0 0 0 1 0 0 0 1 # top\n")
    verts = [(x, y, z) for z in (0.0, 1.0, 2.0) for x, y in ((0.1, 0), (-0.1, 0.1), (0, -0.1))]
    obj = [f"v {x} {y} {z}\nsk 0 {1 - z / 2} 1 {z / 2}" for x, y, z in verts]
    obj += ["f 1 2 3", "f 4 5 6", "f 7 8 9"]
    (tmp_path / "pole.obj").write_text("\n".join(obj) + "\n")
    out = tmp_path / "pole.glb"
    r = run("convert", tmp_path / "pole.obj", "-o", out)
    assert r.exit_code == 0, r.output
    rest = replay(out, [0.0])["meshes"][0]["positions"][0]
    top = rest[[6, 7, 8]].mean(axis=0)
    assert np.allclose(top, [0, 2, 0], atol=1e-6)  # the tip is 2 m up, on +y
    assert np.allclose(rest[:, 1], np.repeat([0.0, 1.0, 2.0], 3), atol=1e-6)
    # The source's +y (the vertex at y = 0.1) is glTF's -z.
    assert rest[1, 2] == pytest.approx(-0.1, abs=1e-6)


def test_the_monster_replays_like_our_evaluation(tmp_path, engine):
    out = tmp_path / "monster.glb"
    r = run("convert", MONSTER, "-o", out, "--up", "y")
    assert r.exit_code == 0, r.output
    assert_valid(out)
    keys = len(_numbers(MONSTER.with_suffix(".animations"), 7)) // len(
        _numbers(MONSTER.with_suffix(".skeleton"), 8))
    times = np.linspace(0, keys, 2 * keys + 1)  # a loop: every key and the midpoints
    compare(MONSTER, out, times, engine)


def test_bake_with_max_influences_equals_three_playing_the_converted_file(tmp_path, engine):
    obj = write_rig(tmp_path, "six", TREE, nonzero=6, seed=11)
    glb, npz, full = tmp_path / "six.glb", tmp_path / "six.npz", tmp_path / "full.npz"
    assert run("convert", obj, "-o", glb, "--up", "y").exit_code == 0
    r = run("bake", obj, "-o", npz, "--fps", "2", "--max-influences", "4", "--up", "y")
    assert r.exit_code == 0, r.output
    assert run("bake", obj, "-o", full, "--fps", "2", "--up", "y").exit_code == 0
    baked = read_npz(npz)
    theirs = replay(glb, baked["times"], engine=engine)["meshes"][0]["positions"]
    ours = baked["positions"].astype(np.float64)
    diag = np.linalg.norm(ours.max(axis=(0, 1)) - ours.min(axis=(0, 1)))
    assert np.abs(ours - theirs).max() <= 1e-5 * diag
    assert np.abs(read_npz(full)["positions"] - ours).max() > 1e-3  # six influences differ
