"""--simplify TOL: fewer keys, every vertex within TOL of the diagonal.

Judged by three.js and Babylon.js replaying the simplified and the unsimplified files at 241
times spread over each clip (not only at the removed keys' times), and by scipy for the
single-channel reduction.
"""

import re

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.gltf_raw import Raw
from helpers.oracles import assert_valid, replay, replay_info
from helpers.paths import ROOT, SAMPLES
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf.cli import cli
from skin2gltf.simplify import dense_times, fit_keys, reduce_keys, reduce_shared_keys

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


def test_shared_keys_reproduce_every_channel_within_its_own_tolerance():
    t = np.arange(90) / 30
    q = Rotation.from_rotvec(np.c_[0.8 * np.sin(2 * t), 0.5 * np.cos(3 * t), 0.3 * t]).as_quat()
    p = np.c_[np.sin(t), 0.2 * np.cos(5 * t), t * t / 10]
    eq, ep = np.full(90, 2e-3), np.full(90, 5e-3)
    keep = reduce_shared_keys(["rotation", "translation"], "LINEAR", t, [q, p], [eq, ep])
    kq, kp = reduce_keys("rotation", "LINEAR", t, q, eq), reduce_keys("translation", "LINEAR",
                                                                      t, p, ep)
    assert keep[0] and keep[-1] and keep.sum() >= max(kq.sum(), kp.sum())
    assert np.array_equal(reduce_shared_keys(["rotation"], "LINEAR", t, [q], [eq]), kq)
    # Checked by scipy's Slerp and numpy's interp, not by our interpolation.
    back = Slerp(t[keep], Rotation.from_quat(q[keep]))(t)
    assert (back * Rotation.from_quat(q).inv()).magnitude().max() <= 2e-3 + 1e-12
    lerp = np.stack([np.interp(t, t[keep], p[keep, i]) for i in range(3)], axis=1)
    assert np.linalg.norm(lerp - p, axis=1).max() <= 5e-3 + 1e-12
    # Reconsidering only some keys changes nothing outside the kept keys around them.
    free = np.zeros(90, dtype=bool)
    free[40:50] = True
    tight = eq.copy()
    tight[40:50] = 1e-4
    again = reduce_shared_keys(["rotation"], "LINEAR", t, [q], [tight], kq, free)
    kept = np.flatnonzero(kq)
    lo, hi = kept[kept < 40].max(), kept[kept >= 50].min()
    assert np.array_equal(again[:lo + 1], kq[:lo + 1]) and np.array_equal(again[hi:], kq[hi:])
    assert again[40:50].sum() > kq[40:50].sum()


def test_fitted_key_values_are_the_least_squares_fit():
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 4, 50))
    v = np.cumsum(rng.normal(size=(50, 3)), axis=0)
    knots = np.array([0, 7, 15, 16, 30, 42, 49])
    w = rng.uniform(0.5, 3.0, 50)
    got = fit_keys(t, v, knots, weights=w)
    # The same problem as a dense design matrix, solved by numpy's lstsq.
    a = np.zeros((50, knots.size))
    for j in range(50):
        s = min(max(np.searchsorted(knots, j, side="right") - 1, 0), knots.size - 2)
        u = (t[j] - t[knots[s]]) / (t[knots[s + 1]] - t[knots[s]])
        a[j, s], a[j, s + 1] = 1 - u, u
    b = v - np.outer(a[:, 0], v[0]) - np.outer(a[:, -1], v[-1])
    sw = np.sqrt(w)[:, None]
    inner = np.linalg.lstsq(a[:, 1:-1] * sw, b * sw, rcond=None)[0]
    np.testing.assert_allclose(got[1:-1], inner, atol=1e-10)
    np.testing.assert_array_equal(got[[0, -1]], v[[0, -1]])


def test_fitted_rotations_come_near_the_best_slerp_keys():
    from scipy.optimize import least_squares

    # A wide turn and few keys (about 40 degrees between them): a fit of straight blends of the
    # keys, then normalised, would be far off; slerp's own blend is what has to be fitted.
    t = np.arange(61) / 30
    q = Rotation.from_rotvec(np.c_[1.2 * np.sin(1.5 * t), 0.9 * t, 0.4 * np.cos(2 * t)]).as_quat()
    q *= np.cumprod(np.r_[1.0, np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0)])[:, None]
    knots = np.array([0, 12, 24, 36, 48, 60])
    fitted = fit_keys(t, q, knots, slerp=True)
    # Fitted as slerps, the keys come out of unit length but for a hair (a blend of straight
    # lines would push them out, by 1.4% here, to reach the arc).
    assert np.abs(np.linalg.norm(fitted, axis=1) - 1.0).max() < 2e-3
    fitted /= np.linalg.norm(fitted, axis=1, keepdims=True)

    def residuals(keys):
        keys = np.vstack([q[0], keys.reshape(-1, 4), q[-1]])
        back = Slerp(t[knots], Rotation.from_quat(keys))(t).as_quat()
        back *= np.where(np.sum(back * q, axis=1) < 0, -1.0, 1.0)[:, None]
        return (back - q).ravel()

    def sse(keys):
        return float(np.sum(residuals(keys[1:-1]) ** 2))

    best = least_squares(residuals, q[knots[1:-1]].ravel()).x.reshape(-1, 4)
    best = np.vstack([q[0], best / np.linalg.norm(best, axis=1, keepdims=True), q[-1]])
    assert sse(fitted) <= 1.001 * sse(best)
    assert sse(fitted) < 0.5 * sse(q[knots])  # the source's own keys are a worse fit


def test_channels_that_move_alike_keep_the_same_keys_and_one_output(tmp_path, engine):
    from helpers.rigs import star_rig

    from skin2gltf.io.gltf_write import write_gltf
    from skin2gltf.simplify import simplify_rig

    rig = star_rig(4, 2, vertices=80, seed=3)
    (clip,) = rig.animations
    t = np.arange(61) / 30
    q = Rotation.from_rotvec(np.c_[0.6 * np.sin(2 * t), 0.4 * t, 0.2 * np.cos(3 * t)]).as_quat()
    chans = [c for c in clip.channels if c.path == "rotation"]
    from dataclasses import replace as _replace

    alike = {chans[1].node, chans[2].node}
    clip = _replace(clip, channels=[_replace(c, times=t, values=q) if c.node in alike
                                    and c.path == "rotation" else c for c in clip.channels])
    rig = _replace(rig, animations=[clip])
    full, simple = tmp_path / "full.glb", tmp_path / "simple.glb"
    write_gltf(rig, full)
    out, _ = simplify_rig(rig, 1e-3)
    a, b = (c for c in out.animations[0].channels if c.node in alike and c.path == "rotation")
    assert a.times.size < t.size
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.values, b.values)
    write_gltf(out, simple)
    assert_valid(simple)
    js = Raw(simple).json
    (anim,) = js["animations"]
    outs = {c["target"]["node"]: anim["samplers"][c["sampler"]]["output"]
            for c in anim["channels"] if c["target"]["path"] == "rotation"}
    assert len({outs[n] for n in alike}) == 1
    assert_within(full, simple, 1e-3, engine)


def test_the_measurement_poses_every_vertex_as_three_js_does(tmp_path):
    # The measurement's own skinning (matrix products over joints, morph targets by linearity)
    # against three.js playing the same file: several skins, rigid meshes, morph targets.
    from helpers.gltf_files import feature_doc

    from skin2gltf.io.gltf_read import read_gltf
    from skin2gltf.simplify import _Poser
    from skin2gltf.skinning import flat_view, with_max_influences

    src = feature_doc(tmp_path).save(tmp_path / "features.gltf")
    rig = read_gltf(src)
    flat = flat_view(with_max_influences(rig, 4))
    (clip,) = rig.animations
    times = np.linspace(0.0, float(max(c.times[-1] for c in clip.channels)), 7)
    ours = dict(zip([flat.skeleton.names[m.node] for m in flat.meshes],
                    _Poser(flat).positions(clip, times),
                    strict=True))
    theirs = {m["name"]: m["positions"] for m in replay(src, times)["meshes"]}
    assert set(ours) == set(theirs) and len(ours) == 3
    assert all(m.targets for m in flat.meshes) and len({m.skin for m in rig.meshes}) == 3
    d = diag(np.concatenate(list(theirs.values()), axis=1))
    for name, a in ours.items():
        assert np.abs(a - theirs[name]).max() <= 1e-6 * d, name


# --- whole files, replayed --------------------------------------------------------------------


_MADE: dict = {}


def simplified(tmp_path_factory, command, src, tol, *args):
    """SRC written unsimplified and with --simplify TOL (once per worker, for both engines):
    both paths and the reports (keys and bytes before and after, measured error). Keyed by
    the session's temporary folder too: one process may run several sessions (mutmut does),
    and each removes its own folder."""
    key = (str(tmp_path_factory.getbasetemp()), command, str(src), tol, args)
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
                                       "--resample", 30, "--seconds-per-key", 0.2,
                                       "--playback", "pingpong")
    (keys_before, keys_after, bytes_before, bytes_after, measured), = reports
    assert keys_after < 0.2 * keys_before and bytes_after < 0.2 * bytes_before
    assert measured <= tol
    assert_within(full, simple, tol, engine)
    # As written: int16 rotations, the monster's joints that move alike (its two sides, and
    # joints keyed the same) read one output, and translations that stay at the node's own
    # value are left out.
    raw, src = Raw(simple), Raw(full)
    (anim,) = raw.json["animations"]
    rot = [anim["samplers"][c["sampler"]]["output"] for c in anim["channels"]
           if c["target"]["path"] == "rotation"]
    assert {(raw.json["accessors"][i]["componentType"], raw.json["accessors"][i].get(
        "normalized")) for i in rot} == {(5122, True)}
    assert len(set(rot)) < len(rot)
    paths = [c["target"]["path"] for c in src.json["animations"][0]["channels"]]
    kept = [c["target"]["path"] for c in anim["channels"]]
    assert kept.count("rotation") == paths.count("rotation")
    assert 0 < kept.count("translation") < paths.count("translation")
    assert bytes_after == sum(raw.accessor(i).nbytes for i in {
        s[k] for s in anim["samplers"] for k in ("input", "output")})


def test_a_clip_that_stays_at_rest_keeps_its_duration(tmp_path):
    # The bend is a thousandth of a degree: within 1e-4 of the diagonal every channel is at its
    # node's rest value, so all are left out but one, which keeps a key at the clip's start and
    # one at its end: the clip still lasts 6 s.
    full, simple = tmp_path / "full.glb", tmp_path / "simple.glb"
    run("cylinder", "-o", full, "--angles", "0,0.001,0,0")
    r = run("cylinder", "-o", simple, "--angles", "0,0.001,0,0", "--simplify", 1e-4)
    assert REPORT.search(r.stderr)
    assert_valid(simple)
    before, after = replay_info(full)["animations"][0], replay_info(simple)["animations"][0]
    assert after["duration"] == before["duration"] == pytest.approx(6.0)
    assert len(after["tracks"]) == 1 < len(before["tracks"])
    assert after["tracks"][0]["timesLength"] == 2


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
    from helpers.gltf_files import feature_doc

    d = tmp_path_factory.mktemp("morph")
    src = feature_doc(d).save(d / "features.gltf")
    full, simple, reports = simplified(tmp_path_factory, "convert", src, tol, "--resample", 30)
    assert all(r[4] <= tol for r in reports)
    assert_within(full, simple, tol, engine)


