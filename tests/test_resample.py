"""--resample: clips on a uniform grid, judged by scipy's Slerp and Hermite splines and by three.js
and Babylon.js replaying the resampled file against the original."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.arrays import read_npz
from helpers.course import TREE, write_rig
from helpers.oracles import assert_valid, replay
from scipy.interpolate import CubicHermiteSpline
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.resample import (
    animation_bytes,
    clip_range,
    key_rate,
    resample_animation,
    resample_channel,
    uniform_times,
)
from skin2gltf.rig import Animation, Channel


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def same_rotation(a, b):
    """Largest distance between quaternions taken as rotations (q and -q alike)."""
    return float(np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1)).max())


def test_uniform_times_run_from_start_to_end_both_included():
    np.testing.assert_allclose(uniform_times(0.5, 2.0, 4), [0.5, 0.75, 1, 1.25, 1.5, 1.75, 2])
    # A duration that is not a whole number of frames ends on a shorter step, at the end itself.
    np.testing.assert_allclose(uniform_times(0.0, 1.1, 2), [0.0, 0.5, 1.0, 1.1])
    assert uniform_times(0.0, 3.0, 30)[-1] == 3.0 and uniform_times(0.0, 3.0, 30).size == 91
    assert uniform_times(1.0, 1.0, 30).tolist() == [1.0]
    # An end a hair past a frame (as float32 key times give) is that frame, not one more key.
    end = np.float64(np.float32(41 / 30 + 1e-7))
    t = uniform_times(0.0, end, 30)
    assert t.size == 42 and t[-1] == end
    assert np.all(np.diff(t.astype(np.float32)) > 0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(Skin2GltfError, match="--resample"):
            uniform_times(0.0, 1.0, bad)


def test_rotations_are_slerped_like_scipy():
    rng = np.random.default_rng(1)
    times = np.cumsum(rng.uniform(0.2, 0.9, size=6))
    q = Rotation.random(6, random_state=2).as_quat()
    grid = uniform_times(times[0], times[-1], 30)
    ours = resample_channel(Channel(0, "rotation", times, q), grid)
    assert ours.interpolation == "LINEAR" and np.array_equal(ours.times, grid)
    ref = Slerp(times, Rotation.from_quat(q))(grid).as_quat()
    assert same_rotation(ours.values, ref) < 1e-12


def test_translations_linear_and_cubic_follow_the_source():
    times = np.array([0.0, 0.4, 1.0, 1.7])
    v = np.array([[0, 0, 0], [1, 2, 0], [1, -1, 3], [0, 0, 1]], dtype=float)
    grid = uniform_times(0.0, 1.7, 24)
    lin = resample_channel(Channel(3, "translation", times, v), grid).values
    ref = np.stack([np.interp(grid, times, v[:, i]) for i in range(3)], axis=1)
    np.testing.assert_allclose(lin, ref, atol=1e-12)
    # CUBICSPLINE with equal in- and out-tangents is scipy's cubic Hermite spline.
    tangents = np.array([[1, 0, 0], [0, 1, 0], [2, 0, -1], [0, 0, 0]], dtype=float)
    cubic = Channel(3, "translation", times, np.stack([tangents, v, tangents], axis=1),
                    "CUBICSPLINE")
    got = resample_channel(cubic, grid)
    assert got.interpolation == "LINEAR"
    np.testing.assert_allclose(got.values, CubicHermiteSpline(times, v, tangents)(grid),
                               atol=1e-12)


def test_step_channels_keep_their_switch_times():
    times = np.array([0.0, 0.3, 0.65, 1.0, 1.45, 2.0])
    v = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0]], float)
    got = resample_channel(Channel(1, "translation", times, v, "STEP"), uniform_times(0, 2, 30))
    assert got.interpolation == "STEP"
    assert got.times.tolist() == [0.0, 0.65, 1.45, 2.0]  # first, the two switches, last
    t = np.linspace(-0.5, 2.5, 301)

    def held(ts, vs):
        return vs[np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)]

    np.testing.assert_array_equal(held(got.times, got.values), held(times, v))


def test_a_clip_keeps_its_range_and_one_time_list():
    a = Animation("a", [
        Channel(0, "rotation", [0.25, 1.0], Rotation.random(2, random_state=0).as_quat()),
        Channel(1, "translation", [0.5, 2.1], [[0, 0, 0], [1, 1, 1]]),
    ])
    r = resample_animation(a, 10)
    assert clip_range(r) == clip_range(a) == (0.25, 2.1)
    assert all(np.array_equal(c.times, r.channels[0].times) for c in r.channels)
    assert r.channels[0].times.size == 20  # 0.25, 0.35, ... 2.05 and 2.1
    # Both channels share one float32 time list: 20 * 4 bytes, plus 20 * (4 + 3) floats.
    assert animation_bytes([r]) == 20 * 4 + 20 * 4 * 4 + 20 * 3 * 4


@pytest.fixture(scope="module")
def walker(tmp_path_factory):
    """A course rig with root motion and a pingpong clip, written plain and resampled."""
    d = tmp_path_factory.mktemp("walker")
    obj = write_rig(d, "walker", TREE, keys=4, seed=5)
    args = ["--playback", "pingpong", "--root-motion", "0,0,3", "--seconds-per-key", "0.4",
            "--up", "y"]
    plain, dense = d / "plain.glb", d / "dense.gltf"
    assert run("convert", obj, "-o", plain, *args).exit_code == 0
    r = run("convert", obj, "-o", dense, *args, "--resample", 30)
    assert r.exit_code == 0, r.output
    return plain, dense


def test_resampled_file_keeps_duration_seam_and_root_motion(walker):
    plain, dense = walker
    assert_valid(dense)
    a, b = read_gltf(plain).animations[0], read_gltf(dense).animations[0]
    assert b.duration == pytest.approx(a.duration, abs=1e-6)
    inputs = {s["input"] for s in json.loads(dense.read_text())["animations"][0]["samplers"]}
    assert len(inputs) == 1  # every channel on the one grid
    assert b.channels[0].times.size == round(a.duration * 30) + 1
    for ca, cb in zip(a.channels, b.channels, strict=True):
        assert (ca.node, ca.path) == (cb.node, cb.path)
        np.testing.assert_allclose(cb.values[[0, -1]], ca.values[[0, -1]], atol=1e-6)


def test_resampled_file_plays_like_the_original(walker, engine):
    plain, dense = walker
    duration = read_gltf(plain).animations[0].duration
    # Keys every 0.4 s fall on the 30 fps grid, so even between grid times the two agree.
    times = np.linspace(0, duration, 217)
    a = replay(plain, times, engine=engine)["meshes"][0]["positions"]
    b = replay(dense, times, engine=engine)["meshes"][0]["positions"]
    diag = np.linalg.norm(a.max(axis=(0, 1)) - a.min(axis=(0, 1)))
    assert np.abs(a - b).max() <= 1e-5 * diag
    assert np.abs(a - a[:1]).max() > 0.1 * diag  # it moves
    # Root motion: at the turn of the pingpong the root has gone 3 along z, as in the source.
    ra, rb = (next(c for c in read_gltf(p).animations[0].channels
                   if c.node == 0 and c.path == "translation") for p in (plain, dense))
    turn = int(np.flatnonzero(np.isclose(rb.times, ra.times[3]))[0])
    np.testing.assert_allclose(rb.values[turn], ra.values[3], atol=1e-6)
    assert (ra.values[3] - ra.values[0])[2] > 2.5


def test_resample_and_simplify_options_refuse_bad_values(tmp_path):
    out = tmp_path / "c.glb"
    for opt, value, message in (("--resample", "0", "--resample"),
                                ("--resample", "-24", "--resample"),
                                ("--simplify", "0", "--simplify"),
                                ("--simplify", "nan", "--simplify")):
        r = run("cylinder", "-o", out, opt, value)
        assert r.exit_code == 2 and r.stderr.startswith(f"Error: {message}"), r.output
        assert not out.exists()


def test_bake_z_up_writes_blenders_axes(tmp_path):
    glb, y, z = tmp_path / "c.glb", tmp_path / "y.npz", tmp_path / "z.npz"
    assert run("cylinder", "-o", glb).exit_code == 0
    assert run("bake", glb, "-o", y, "--fps", 2).exit_code == 0
    assert run("bake", glb, "-o", z, "--fps", 2, "--z-up").exit_code == 0
    p, q = read_npz(y)["positions"], read_npz(z)["positions"]
    # Blender's (x, y, z) is glTF's (x, -z, y): the cylinder's length now runs along +z.
    np.testing.assert_allclose(q, np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1),
                               atol=1e-6)
    assert np.ptp(q[0, :, 2]) == pytest.approx(4.0, abs=1e-6)


def _clip_at(times) -> Animation:
    times = np.asarray(times, dtype=np.float64)
    return Animation("a", [Channel(0, "translation", times, np.zeros((times.size, 3)))])


@pytest.mark.parametrize(("times", "rate"), [
    (np.arange(10) / 24.0, 24.0),
    (np.delete(np.arange(20) / 24.0, [3, 4, 9]), 24.0),  # keys dropped, as --simplify does
    (np.arange(3, 12) / 30.0, 30.0),  # a clip that starts at frame 3
    (np.array([0.0, 0.1, 0.35]), None),
])
def test_the_key_rate_is_the_one_whose_grid_from_0_holds_every_key(times, rate):
    got = key_rate(_clip_at(times))
    assert got == rate
    if rate is not None:  # resampling at that rate from 0 lands on every key
        n = times * rate
        assert np.allclose(n, np.round(n), atol=1e-9)
