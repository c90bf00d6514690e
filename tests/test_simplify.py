"""--simplify TOL: fewer keys, every vertex within TOL of the diagonal.

Judged by three.js and Babylon.js replaying the simplified and the unsimplified files at 241
times spread over each clip (not only at the removed keys' times), and by scipy for the
single-channel reduction.
"""

import re

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT, SAMPLES
from oracles import assert_valid, replay, replay_info
from scipy.spatial.transform import Rotation

from skin2gltf.cli import cli
from skin2gltf.simplify import dense_times, reduce_keys

MONSTER = ROOT / "fixtures" / "monster.obj"
SAMPLE_FILES = sorted(SAMPLES.glob("*.gl*"))
# three.js replays each clip at 241 times; Babylon.js (whose CPU skinning is slower) at 61.
TIMES_PER_CLIP = {"three": 241, "babylon": 61}
REPORT = re.compile(r"simplified clip .*: ([\d,]+) -> ([\d,]+) keys, ([\d,]+) -> ([\d,]+) "
                    r"animation bytes; worst vertex error \S+ m = (\S+) x diagonal")


def run(*args):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert r.exit_code == 0, r.output
    return r


def all_positions(rep):
    return np.concatenate([m["positions"] for m in rep["meshes"]], axis=1)


def diag(p):
    return float(np.linalg.norm(p.max(axis=(0, 1)) - p.min(axis=(0, 1))))


# --- one channel -----------------------------------------------------------------------------


def test_a_piecewise_linear_channel_keeps_exactly_its_corners():
    t = np.linspace(0, 10, 101)
    corners = np.array([0.0, 3.0, 7.0, 10.0])
    v = np.stack([np.interp(t, corners, [0, 2, -1, 0]), np.interp(t, corners, [1, 1, 5, 0]),
                  np.zeros_like(t)], axis=1)
    keep = reduce_keys("translation", "LINEAR", t, v, np.full(t.size, 1e-9))
    np.testing.assert_allclose(t[keep], corners)


def test_a_uniform_turn_is_two_keys_and_a_constant_one():
    t = np.linspace(0, 2, 61)
    q = Rotation.from_rotvec(np.outer(t, [0.3, -1.2, 0.5])).as_quat()
    assert reduce_keys("rotation", "LINEAR", t, q, np.full(t.size, 1e-9)).sum() == 2
    still = np.repeat(Rotation.random(random_state=3).as_quat()[None], t.size, axis=0)
    wobble = still + np.random.default_rng(0).normal(scale=1e-7, size=still.shape)
    assert reduce_keys("rotation", "LINEAR", t, wobble, np.full(t.size, 1e-5)).tolist() == [
        True] + [False] * (t.size - 1)


def test_a_rotation_keeps_a_key_where_leaving_it_out_turns_more_than_allowed():
    t = np.array([0.0, 1.0, 2.0])
    # the middle key is 0.01 degrees off the arc between the other two
    q = Rotation.from_euler("x", [[0], [10], [20.02]], degrees=True).as_quat()
    off = np.radians(0.01)
    assert reduce_keys("rotation", "LINEAR", t, q, np.full(3, 1.1 * off)).tolist() == [
        True, False, True]
    assert reduce_keys("rotation", "LINEAR", t, q, np.full(3, 0.9 * off)).tolist() == [
        True, True, True]


def test_step_channels_drop_only_switches_smaller_than_allowed():
    t = np.arange(6.0)
    v = np.array([[0, 0, 0], [1e-6, 0, 0], [1, 0, 0], [1, 0, 0], [1, 2e-6, 0], [3, 0, 0]])
    keep = reduce_keys("translation", "STEP", t, v, np.full(6, 1e-5))
    assert t[keep].tolist() == [0.0, 2.0, 5.0]


def test_the_dense_grid_is_every_key_and_three_between():
    from skin2gltf.rig import Animation, Channel

    a = Animation("a", [Channel(0, "translation", [0, 1, 3], np.zeros((3, 3))),
                        Channel(1, "translation", [0.5], np.zeros((1, 3)))])
    np.testing.assert_allclose(dense_times(a), [0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75,
                                                0.875, 1, 1.5, 2, 2.5, 3])


# --- whole files, replayed --------------------------------------------------------------------


_MADE: dict = {}


def simplified(tmp_path_factory, command, src, tol, *args):
    """SRC written unsimplified and with --simplify TOL (once per worker, for both engines):
    both paths and the reports (keys and bytes before and after, measured error)."""
    key = (command, str(src), tol, args)
    if key not in _MADE:
        d = tmp_path_factory.mktemp("simplify")
        full, simple = d / "full.glb", d / "simple.glb"
        source = [] if src is None else [src]
        run(command, *source, "-o", full, *args)
        r = run(command, *source, "-o", simple, *args, "--simplify", tol)
        reports = [tuple(float(x.replace(",", "")) for x in m.groups())
                   for m in REPORT.finditer(r.stderr)]
        assert reports, r.stderr
        assert_valid(simple)
        _MADE[key] = full, simple, reports
    return _MADE[key]


def assert_within(full, simple, tol, engine):
    """Every clip of SIMPLE replays within TOL x diagonal of FULL at 241 times."""
    clips = replay_info(full)["animations"]
    assert clips
    worst = 0.0
    for clip in clips:
        times = np.linspace(0.0, clip["duration"], TIMES_PER_CLIP[engine])
        a = all_positions(replay(full, times, clip=clip["index"], engine=engine))
        b = all_positions(replay(simple, times, clip=clip["index"], engine=engine))
        err = np.linalg.norm(a - b, axis=-1).max() / diag(a)
        assert err <= tol, f"clip {clip['name']!r}: {err:.3g} of the diagonal"
        worst = max(worst, err)
    return worst


@pytest.mark.parametrize("tol", [1e-4, 1e-3])
def test_the_monster_at_30_fps_simplified_plays_within_tol(tmp_path_factory, tol, engine):
    full, simple, reports = simplified(tmp_path_factory, "convert", MONSTER, tol,
                                       "--resample", 30, "--seconds-per-key", 0.25,
                                       "--playback", "pingpong")
    (keys_before, keys_after, bytes_before, bytes_after, measured), = reports
    assert keys_after < 0.2 * keys_before and bytes_after < 0.2 * bytes_before
    assert measured <= tol
    assert_within(full, simple, tol, engine)


@pytest.mark.skipif(not SAMPLE_FILES, reason=f"no sample glTF files in {SAMPLES}")
@pytest.mark.parametrize("sample", SAMPLE_FILES, ids=lambda p: p.name)
@pytest.mark.parametrize("tol", [1e-4, 1e-3])
def test_samples_simplified_play_within_tol(tmp_path_factory, sample, tol, engine):
    full, simple, reports = simplified(tmp_path_factory, "convert", sample, tol)
    assert all(r[3] <= r[2] and r[4] <= tol for r in reports)
    assert_within(full, simple, tol, engine)


@pytest.mark.parametrize("tol", [1e-4, 1e-3])
def test_a_step_clip_simplified_plays_within_tol(tmp_path_factory, tol, engine):
    # STEP keys, two of them within a hair of the key before: those two go, no other does.
    angles = "0,0.001,30,30.0005,60,90"
    full, simple, reports = simplified(tmp_path_factory, "cylinder", None, tol,
                                       "--interpolation", "step", "--angles", angles)
    info = replay_info(simple)["animations"][0]
    assert {t["interpolation"] for t in info["tracks"]} == {2300}  # THREE.InterpolateDiscrete
    bend = max(info["tracks"], key=lambda t: t["timesLength"])
    # Pingpong 0 1 2 3 4 5 4 3 2 1 0: forward 1 and 3 hold the key before; backward 2 holds 3,
    # and the last key stays; the rest switch by 30 degrees and stay.
    assert bend["timesLength"] == 8
    assert_within(full, simple, tol, engine)


@pytest.mark.parametrize("tol", [1e-4, 1e-3])
def test_generated_morph_weights_and_rigid_meshes_simplified_play_within_tol(
        tmp_path_factory, tol, engine):
    from test_scene import feature_doc

    d = tmp_path_factory.mktemp("morph")
    src = feature_doc(d).save(d / "features.gltf")
    full, simple, reports = simplified(tmp_path_factory, "convert", src, tol, "--resample", 30)
    assert all(r[4] <= tol for r in reports)
    assert_within(full, simple, tol, engine)


