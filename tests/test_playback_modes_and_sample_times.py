"""The time rule (skin2gltf.playback) against closed forms: a clip of K key poses, one every
``s`` seconds, played once, looped or ping-ponged, with root motion; the times a bake, a report
and a preview sample from it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf import playback
from skin2gltf.errors import Skin2GltfError
from skin2gltf.rig import Skeleton
from skin2gltf.skinning import sample_local

K, S = 4, 0.5  # keys, seconds per key
ANGLES = np.array([0.0, 30.0, 75.0, 120.0])  # the child's key angles about z, degrees
ROOT = np.array([1.0, 0.0, -2.0])  # root motion over one forward pass


def skeleton() -> Skeleton:
    return Skeleton(["root", "child"], [-1, 0], [[0, 0, 0], [0, 1, 0]],
                    [[0, 0, 0, 1], [0, 0, 0, 1]])


def clip(mode: str):
    sk = skeleton()
    kt = np.repeat(sk.translations[None], K, axis=0)
    kq = np.repeat(sk.rotations[None], K, axis=0)
    kq[:, 1] = Rotation.from_euler("z", ANGLES[:, None], degrees=True).as_quat()
    return sk, playback.clip_from_keys(sk, kt, kq, seconds_per_key=S, playback=mode,
                                       root_motion=ROOT)


def closed_form(mode: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The child's angle (degrees) and the root's translation at times ``t``, by hand.

    once: key k at k s, K - 1 intervals; loop: one more interval back to key 0; pingpong:
    forward then backward, 2 (K - 1) intervals. Between keys the angle moves linearly (the
    keys turn about one axis, less than 180 degrees apart, so slerp is linear in the angle);
    the root travels linearly over a forward pass and back over a backward one."""
    u = t / S  # in key intervals
    if mode == "once":
        keys, forward = ANGLES, K - 1
    elif mode == "loop":
        keys, forward = np.append(ANGLES, ANGLES[0]), K
    else:
        keys, forward = np.concatenate([ANGLES, ANGLES[-2::-1]]), K - 1
    angle = np.interp(u, np.arange(keys.size), keys)
    frac = u / forward
    if mode == "pingpong":
        frac = np.minimum(frac, 2.0 - frac)
    return angle, frac[:, None] * ROOT


@pytest.mark.parametrize(("mode", "duration"), [("once", (K - 1) * S), ("loop", K * S),
                                                 ("pingpong", 2 * (K - 1) * S)])
def test_each_playback_mode_plays_as_its_closed_form(mode, duration):
    sk, a = clip(mode)
    assert math.isclose(a.duration, duration, rel_tol=0, abs_tol=1e-12)
    t = np.linspace(0.0, duration, 37)
    tr, rot, _ = sample_local(sk, a, t)
    angle, root = closed_form(mode, t)
    got = Rotation.from_quat(rot[:, 1]).as_euler("xyz", degrees=True)
    assert np.allclose(got[:, :2], 0.0, atol=1e-9)
    assert np.allclose(got[:, 2], angle, atol=1e-9)
    assert np.allclose(tr[:, 0], root, atol=1e-12)
    assert np.allclose(tr[:, 1], [0, 1, 0], atol=0)


@pytest.mark.parametrize(("mode", "seamless"), [("once", False), ("loop", True),
                                                ("pingpong", True)])
def test_a_loop_and_a_pingpong_end_where_they_start_despite_root_travel(mode, seamless):
    sk, a = clip(mode)
    assert playback.is_seamless(sk, a) is seamless


@pytest.mark.parametrize("fps", [1.0, 3.0, 7.5, 24.0])
def test_clip_times_are_every_frame_from_start_to_end(fps):
    _, a = clip("pingpong")  # 3 s
    n = math.floor(3.0 * fps + 1e-6) + 1
    assert np.array_equal(playback.clip_times(a, fps), np.arange(n) / fps)
    m = math.floor(1.5 * fps + 1e-6) + 1
    assert np.allclose(playback.clip_times(a, fps, 0.5, 2.0), 0.5 + np.arange(m) / fps,
                       rtol=0, atol=1e-15)
    assert playback.clip_times(None, fps).tolist() == [0.0]


def test_a_time_option_outside_the_clip_carries_its_option_as_data():
    _, a = clip("loop")  # 2 s
    with pytest.raises(Skin2GltfError) as e:
        playback.clip_times(a, 30, start=2.5)
    assert (e.value.option, e.value.message) == ("start", "2.5 s is outside clip 'clip' (0 to "
                                                          "2 s)")
    with pytest.raises(Skin2GltfError) as e:
        playback.clip_times(a, 30, start=1.5, end=1.0)
    assert (e.value.option, str(e.value)) == ("end", "--end: 1 s is before --start 1.5 s")
    with pytest.raises(Skin2GltfError) as e:
        playback.clip_times(a, 1e7)
    assert e.value.option == "fps" and "at most 1,000,000" in e.value.message
    assert playback.check_clip_time(a, 2.0 + 1e-10, "end") == 2.0  # within rounding: the end


@pytest.mark.parametrize("mode", ["once", "loop", "pingpong"])
def test_a_movie_leaves_out_the_seam_frame_of_a_seamless_clip(mode):
    sk, a = clip(mode)
    fps = 4.0
    times, shown = playback.preview_times(a, playback.MOVIE, fps=fps,
                                          seamless=playback.is_seamless(sk, a))
    d = a.duration
    frames = math.ceil(d * fps) if mode != "once" else math.floor(d * fps) + 1
    assert np.allclose(times, np.arange(frames) / fps) and shown.tolist() == list(range(frames))
    # Only the whole clip loops: a movie that ends before the clip's end keeps its last frame.
    part, _ = playback.preview_times(a, playback.MOVIE, fps=fps, end=d / 2, seamless=True)
    assert part[-1] == d / 2


def test_a_sheet_spreads_its_cells_and_a_still_is_framed_over_the_clip():
    _, a = clip("loop")
    times, shown = playback.preview_times(a, playback.SHEET, sheet=(3, 2), start=0.5)
    assert np.allclose(times, np.linspace(0.5, 2.0, 6)) and shown.tolist() == list(range(6))
    times, shown = playback.preview_times(a, playback.STILL, time=0.3)
    assert times[shown[0]] == 0.3 and times[0] == 0.0 and times[-1] == a.duration
    assert times.size == playback.FRAMING_SAMPLES + 1


def test_bake_times_must_be_finite_and_strictly_increasing():
    assert playback.check_bake_times([0, 0.5], "x.npz").tolist() == [0.0, 0.5]
    for bad, what in (([], "no times to bake"), ([0, 0], "strictly increasing"),
                      ([0, np.nan], "finite")):
        with pytest.raises(Skin2GltfError, match=f"^x.npz: .*{what}"):
            playback.check_bake_times(bad, "x.npz")
