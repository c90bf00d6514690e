"""playback: key order, clips from key poses, the time rule and seamless clips, by hand.

Expected values are worked out by hand from the docstrings (play orders, root-motion
fractions, the messages' wording).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.playback import (
    check_clip_time,
    clip_from_keys,
    clip_range,
    is_seamless,
    key_order,
)
from skin2gltf.rig import Animation, Channel, Skeleton

# ---------------------------------------------------------------- key order


@pytest.mark.parametrize(("count", "playback", "order"), [
    (4, "once", [0, 1, 2, 3]),
    (4, "loop", [0, 1, 2, 3, 0]),
    (4, "pingpong", [0, 1, 2, 3, 2, 1, 0]),
    (2, "loop", [0, 1, 0]),
    (2, "pingpong", [0, 1, 0]),
    (1, "loop", [0]),
    (1, "pingpong", [0]),
    (0, "loop", []),
])
def test_key_order(count, playback, order):
    assert key_order(count, playback).tolist() == order


def test_key_order_refuses_an_unknown_playback():
    with pytest.raises(Skin2GltfError) as info:
        key_order(3, "bounce")
    assert str(info.value) == "--playback: 'bounce' is not one of once, loop, pingpong"


# ---------------------------------------------------------------- clips from key poses


def qz(angle):
    """xyzw quaternion of a turn by ``angle`` about z."""
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


ID = [0.0, 0.0, 0.0, 1.0]
# root 0, its child 1, and 2 (child of 1) that the keys leave at rest
SKEL = Skeleton(["root", "arm", "hand"], [-1, 0, 1],
                [[0, 0, 0], [0, 1, 0], [0, 1, 0]], [ID, ID, ID])


def keys(k=3):
    """k key poses: the arm turns by 0.1 rad a key and moves up 0.5 a key; root and hand rest."""
    kt = np.array([[[0, 0, 0], [0, 1 + 0.5 * i, 0], [0, 1, 0]] for i in range(k)], dtype=float)
    kq = np.array([[ID, qz(0.1 * i), ID] for i in range(k)])
    return kt, kq


def test_only_moving_joints_get_channels_one_key_every_seconds_per_key():
    kt, kq = keys()
    clip = clip_from_keys(SKEL, kt, kq, name="wave", seconds_per_key=0.5, playback="once")
    assert clip.name == "wave"
    assert [(c.node, c.path, c.interpolation) for c in clip.channels] == [
        (1, "translation", "LINEAR"), (1, "rotation", "LINEAR")]
    t, r = clip.channels
    assert t.times.tolist() == [0.0, 0.5, 1.0] and r.times.tolist() == [0.0, 0.5, 1.0]
    assert t.values.tolist() == [[0, 1, 0], [0, 1.5, 0], [0, 2, 0]]
    assert np.allclose(r.values, [qz(0), qz(0.1), qz(0.2)], rtol=0, atol=1e-16)
    assert clip.duration == 1.0


def test_the_default_clip_loops_linearly_one_key_a_second():
    kt, kq = keys()
    clip = clip_from_keys(SKEL, kt, kq)
    assert clip.name == "clip"
    t, r = clip.channels
    assert t.times.tolist() == [0.0, 1.0, 2.0, 3.0] and t.interpolation == "LINEAR"
    assert t.values[:, 1].tolist() == [1.0, 1.5, 2.0, 1.0]
    assert np.allclose(r.values, [qz(0), qz(0.1), qz(0.2), qz(0)], rtol=0, atol=1e-16)


def test_a_pingpong_clip_plays_back_and_steps():
    kt, kq = keys()
    clip = clip_from_keys(SKEL, kt, kq, playback="pingpong", interpolation="step",
                          seconds_per_key=2.0)
    t, r = clip.channels
    assert t.interpolation == r.interpolation == "STEP"
    assert t.times.tolist() == [0.0, 2.0, 4.0, 6.0, 8.0]
    assert t.values[:, 1].tolist() == [1.0, 1.5, 2.0, 1.5, 1.0]


def test_key_rotations_are_made_continuous_in_play_order():
    # The arm's second key is stored as -q: the clip holds +q, in the hemisphere of the first.
    kt, kq = keys()
    kq[1, 1] *= -1.0
    kq[2, 1] = qz(2 * math.pi - 0.2)  # the same rotation as qz(-0.2), the far hemisphere
    clip = clip_from_keys(SKEL, kt, kq, playback="pingpong")
    r = clip.channels[1]
    want = [qz(0), qz(0.1), [-x for x in qz(2 * math.pi - 0.2)], qz(0.1), qz(0)]
    assert np.allclose(r.values, want, rtol=0, atol=1e-15)
    assert np.all(np.sum(r.values[1:] * r.values[:-1], axis=1) > 0)


def test_a_rotation_stored_as_minus_rest_is_no_motion():
    kt, kq = keys()
    kq[:, 2] = [0, 0, 0, -1.0]  # the hand: -identity, the same rotation
    clip = clip_from_keys(SKEL, kt, kq)
    assert sorted({c.node for c in clip.channels}) == [1]


@pytest.mark.parametrize(("offset", "moves"), [(1e-13, False), (1e-11, True)])
def test_a_translation_moves_beyond_1e_12(offset, moves):
    kt, kq = keys()
    kt[1, 2, 2] += offset  # the hand, at one key
    clip = clip_from_keys(SKEL, kt, kq)
    assert (2 in {c.node for c in clip.channels}) == moves


@pytest.mark.parametrize(("angle", "moves"), [(1e-7, False), (1e-4, True)])
def test_a_rotation_moves_beyond_1e_12_of_the_quaternion_product(angle, moves):
    # 1 - cos(angle / 2) is about 1.25e-15 for 1e-7 and 1.25e-9 for 1e-4
    kt, kq = keys()
    kq[2, 2] = qz(angle)
    clip = clip_from_keys(SKEL, kt, kq)
    assert (2 in {c.node for c in clip.channels}) == moves


@pytest.mark.parametrize(("playback", "frac"), [
    ("once", [0, 0.5, 1]),
    ("loop", [0, 1 / 3, 2 / 3, 1]),
    ("pingpong", [0, 0.5, 1, 0.5, 0]),
])
def test_root_motion_grows_over_one_forward_pass(playback, frac):
    kt, kq = keys()
    d = [2.0, 0.0, -4.0]
    clip = clip_from_keys(SKEL, kt, kq, playback=playback, root_motion=d)
    assert [(c.node, c.path) for c in clip.channels] == [
        (0, "translation"), (0, "rotation"), (1, "translation"), (1, "rotation")]
    root_t = clip.channels[0].values
    assert np.allclose(root_t, [[2 * f, 0, -4 * f] for f in frac], rtol=0, atol=1e-15)
    assert np.allclose(clip.channels[1].values, [ID] * len(frac), atol=0)
    # the arm, not a root, is untouched
    assert clip.channels[2].values[0].tolist() == [0.0, 1.0, 0.0]


def test_root_motion_of_one_key_and_of_zero():
    kt, kq = keys(1)
    clip = clip_from_keys(SKEL, kt, kq, root_motion=[1.0, 2.0, 3.0])
    assert [(c.node, c.path) for c in clip.channels] == [(0, "translation"), (0, "rotation")]
    assert clip.channels[0].values.tolist() == [[0.0, 0.0, 0.0]]
    kt, kq = keys()
    clip = clip_from_keys(SKEL, kt, kq, root_motion=[0.0, 0.0, 0.0])
    assert sorted({c.node for c in clip.channels}) == [1]


def test_root_motion_moves_every_root():
    skel = Skeleton(["a", "b"], [-1, -1], [[0, 0, 0], [1, 0, 0]], [ID, ID])
    kt = np.array([[[0, 0, 0], [1, 0, 0]]] * 2, dtype=float)
    kq = np.array([[ID, ID]] * 2)
    clip = clip_from_keys(skel, kt, kq, playback="once", root_motion=(0, 0, 1))
    t = {c.node: c.values for c in clip.channels if c.path == "translation"}
    assert t[0].tolist() == [[0, 0, 0], [0, 0, 1]] and t[1].tolist() == [[1, 0, 0], [1, 0, 1]]


@pytest.mark.parametrize(("kt_shape", "kq_shape"), [
    ((3, 3), (3, 4)),          # no joint axis
    ((2, 2, 3), (2, 2, 4)),    # 2 joints, not 3
    ((2, 3, 4), (2, 3, 4)),    # 4 translation components
    ((2, 3, 3), (2, 3, 3)),    # 3 rotation components
    ((2, 3, 3), (1, 3, 4)),    # fewer rotation keys
    ((2, 3, 3), (2, 2, 4)),
])
def test_key_poses_of_the_wrong_shape_are_refused(kt_shape, kq_shape):
    with pytest.raises(Skin2GltfError) as info:
        clip_from_keys(SKEL, np.zeros(kt_shape), np.ones(kq_shape))
    assert str(info.value) == "key poses must be (K, 3, 3) and (K, 3, 4)"


@pytest.mark.parametrize("spk", [0, -1.5, float("nan"), float("inf")])
def test_seconds_per_key_must_be_positive_and_finite(spk):
    kt, kq = keys()
    with pytest.raises(Skin2GltfError) as info:
        clip_from_keys(SKEL, kt, kq, seconds_per_key=spk)
    assert str(info.value) == f"--seconds-per-key: {spk} is not a positive number"


def test_an_unknown_interpolation_is_refused():
    kt, kq = keys()
    with pytest.raises(Skin2GltfError) as info:
        clip_from_keys(SKEL, kt, kq, interpolation="LINEAR")
    assert str(info.value) == "--interpolation: 'LINEAR' is not one of linear, step"


# ---------------------------------------------------------------- the time rule


def clip(duration, name="walk"):
    return Animation(name, [Channel(1, "translation", [0.0, duration], [[0, 0, 0], [0, 1, 0]])])


def test_clip_range_in_words():
    assert clip_range(clip(2.5)) == "clip 'walk' (0 to 2.5 s)"
    assert clip_range(None) == "the bind pose (the rig has no clip: only time 0)"


@pytest.mark.parametrize(("duration", "t", "got"), [
    (3.0, 1.25, 1.25), (3.0, 0.0, 0.0), (3.0, 3.0, 3.0),
    (3.0, -0.9e-9, 0.0), (3.0, 3.0 + 0.9e-9, 3.0),          # within 1e-9 s
    (0.5, -0.9e-9, 0.0), (0.5, 0.5 + 0.9e-9, 0.5),          # short clips: 1e-9 s too
    (100.0, -0.9e-7, 0.0), (100.0, 100.0 + 0.9e-7, 100.0),  # long: 1e-9 of the length
])
def test_a_time_within_rounding_of_an_end_is_that_end(duration, t, got):
    assert check_clip_time(clip(duration), t, "time") == got


@pytest.mark.parametrize(("duration", "t", "words"), [
    (3.0, -3.1e-9, "-3.1e-09 s"), (3.0, 3.0 + 1.1e-8, "3 s"), (3.0, 7.0, "7 s"),
    (0.5, 0.5 + 1.1e-9, "0.5 s"), (100.0, -1.1e-7, "-1.1e-07 s"),
    (100.0, 100.0 + 1.1e-7, "100 s"), (3.0, float("nan"), "nan s"),
    (3.0, float("inf"), "inf s"), (3.0, float("-inf"), "-inf s"),
])
def test_a_time_outside_the_clip_is_refused_naming_its_range(duration, t, words):
    with pytest.raises(Skin2GltfError) as info:
        check_clip_time(clip(duration), t, "start")
    assert str(info.value) == f"--start: {words} is outside clip 'walk' (0 to {duration:g} s)"


def test_the_bind_pose_has_only_time_0():
    assert check_clip_time(None, 0.0, "time") == 0.0
    assert check_clip_time(None, 0.5e-9, "time") == 0.0
    assert isinstance(check_clip_time(None, np.float32(0), "time"), float)
    with pytest.raises(Skin2GltfError) as info:
        check_clip_time(None, 0.01, "end")
    assert str(info.value) == ("--end: 0.01 s is outside the bind pose "
                               "(the rig has no clip: only time 0)")


# ---------------------------------------------------------------- seamless clips


def chan(node, path, first, last, interpolation="LINEAR", times=(0.0, 1.0, 2.0)):
    mid = [(a + b) / 2 + 0.3 for a, b in zip(first, last, strict=True)]
    return Channel(node, path, list(times), [first, mid, last], interpolation)


def test_no_clip_or_an_instant_is_not_seamless():
    assert not is_seamless(SKEL, None)
    assert not is_seamless(SKEL, Animation("x", []))
    assert not is_seamless(SKEL, Animation("x", [chan(1, "scale", [1, 1, 1], [1, 1, 1],
                                                      times=(0.0, 0.0, 0.0))]))


def test_a_loop_is_seamless_and_root_travel_does_not_count():
    a = Animation("x", [chan(0, "translation", [0, 0, 0], [5, 0, 0]),
                        chan(1, "translation", [0, 1, 0], [0, 1, 0]),
                        chan(1, "rotation", qz(0.3), [-x for x in qz(0.3)]),
                        chan(2, "scale", [1, 2, 3], [1, 2, 3 * (1 + 1e-10)])])
    assert is_seamless(SKEL, a)


@pytest.mark.parametrize("broken", [
    chan(1, "translation", [0, 1, 0], [0, 1.001, 0]),
    chan(2, "scale", [1, 2, 3], [1, 2, 3 * (1 + 1e-8)]),
    chan(2, "scale", [0, 0, 0], [0, 0, 1e-11]),
    chan(1, "rotation", qz(0.3), qz(0.3 + 1e-4)),
    chan(0, "rotation", qz(0.0), qz(0.5)),   # a root's rotation is pose, not travel
    chan(0, "scale", [1, 1, 1], [2, 2, 2]),
])
def test_a_clip_that_ends_elsewhere_is_not_seamless(broken):
    a = Animation("x", [chan(1, "translation", [0, 1, 0], [0, 1, 0]), broken])
    assert not is_seamless(SKEL, a)
    assert is_seamless(SKEL, Animation("x", [chan(1, "translation", [0, 1, 0], [0, 1, 0])]))


def test_the_seam_is_the_clip_end_not_the_channel_end():
    # the arm's channel ends at 1 s, the clip at 2 s: its value holds, so the arm is seamless
    # only if its value at 1 s is its value at 0
    short = Channel(1, "translation", [0.0, 1.0], [[0, 1, 0], [0, 1, 0]])
    other = chan(2, "translation", [0, 1, 0], [0, 1, 0])
    assert is_seamless(SKEL, Animation("x", [short, other]))
    moved = Channel(1, "translation", [0.0, 1.0], [[0, 1, 0], [0, 2, 0]])
    assert not is_seamless(SKEL, Animation("x", [moved, other]))
    late = Channel(1, "translation", [0.5, 2.0], [[0, 1, 0], [0, 1, 0]])
    assert is_seamless(SKEL, Animation("x", [late]))


def test_a_rotation_seam_within_1e_12_of_the_product():
    # 1 - cos(1e-7 / 2) is 1.25e-15: the same pose; 1 - cos(1e-4 / 2) is 1.25e-9: another.
    # Keys that are not unit (float32 ones from a glTF file) compare by their angle.
    a = Animation("x", [chan(1, "rotation", qz(0.3), qz(0.3 + 1e-7))])
    assert is_seamless(SKEL, a)
    q = [2 * x for x in qz(0.3)]
    b = Animation("x", [chan(1, "rotation", q, [2 * x for x in qz(0.3 + 1e-4)], "STEP")])
    assert not is_seamless(SKEL, b)
    c = Animation("x", [chan(1, "rotation", q, [2 * x for x in qz(0.3 + 2e-6)], "STEP")])
    assert is_seamless(SKEL, c)


@pytest.mark.parametrize("length", [1 - 1e-7, 1 + 1e-7, 0.5])
def test_a_loop_of_keys_not_quite_unit_is_seamless(length):
    # float32 keys are unit to about 1e-7: an end equal to the start is the same pose
    q = [length * x for x in qz(0.3)]
    for interpolation in ("LINEAR", "STEP"):
        a = Animation("x", [chan(1, "rotation", q, q, interpolation)])
        assert is_seamless(SKEL, a), interpolation
        turned = [length * x for x in qz(0.3 + 1e-4)]
        b = Animation("x", [chan(1, "rotation", q, turned, interpolation)])
        assert not is_seamless(SKEL, b), interpolation


# ---------------------------------------------------------------- boundaries and odd inputs


def test_a_time_exactly_one_tolerance_off_an_end_is_that_end():
    assert check_clip_time(clip(0.5), -1e-9, "time") == 0.0
    assert check_clip_time(clip(0.5), 0.5 + 1e-9, "time") == 0.5
    assert check_clip_time(clip(4.0), 4.0 + 4e-9, "time") == 4.0


def test_integer_key_translations_with_root_motion():
    kt, kq = keys()
    clip = clip_from_keys(SKEL, kt.astype(np.int64), kq, playback="once",
                          root_motion=[0.5, 0, 0])
    root = clip.channels[0].values
    assert root.tolist() == [[0, 0, 0], [0.25, 0, 0], [0.5, 0, 0]]


@pytest.mark.parametrize("shape", [(3,), (1, 3), (3, 1)])
def test_root_motion_is_any_array_of_three(shape):
    kt, kq = keys()
    clip = clip_from_keys(SKEL, kt, kq, playback="once",
                          root_motion=np.array([2.0, 0, 0]).reshape(shape))
    assert clip.channels[0].values.tolist() == [[0, 0, 0], [1, 0, 0], [2, 0, 0]]


def test_a_translation_exactly_1e_12_from_rest_is_no_motion():
    kt, kq = keys()
    kt[:, 2, 0] = 1e-12  # the hand's x, rest 0
    clip = clip_from_keys(SKEL, kt, kq)
    assert sorted({c.node for c in clip.channels}) == [1]


def test_a_rotation_exactly_1e_12_from_rest_moves():
    w = 1.0 - 1e-12
    kt, kq = keys()
    kq[:, 2] = [0.0, 0.0, math.sqrt(1 - w * w), w]  # the hand: its product with rest is w
    clip = clip_from_keys(SKEL, kt, kq)
    assert sorted({c.node for c in clip.channels}) == [1, 2]


def test_the_first_key_keeps_its_sign_whatever_the_other_joints():
    # the arm's keys are stored with w < 0 (the far hemisphere from the root's identity)
    kt, kq = keys()
    kq[:, 1] = [[-x for x in qz(0.1 * i)] for i in range(3)]
    clip = clip_from_keys(SKEL, kt, kq, playback="once")
    assert np.allclose(clip.channels[1].values, kq[:, 1], rtol=0, atol=0)


def test_a_loop_wraps_to_the_first_key_the_short_way():
    # the arm turns 0, 2, 4 rad: from qz(4) back to qz(0) the short way is -qz(0)
    kt, kq = keys()
    kq[:, 1] = [qz(0.0), qz(2.0), qz(4.0)]
    clip = clip_from_keys(SKEL, kt, kq, playback="loop")
    assert np.allclose(clip.channels[1].values, [qz(0.0), qz(2.0), qz(4.0), [0, 0, 0, -1.0]],
                       rtol=0, atol=1e-15)


def test_pingpong_root_motion_of_more_keys_than_joints():
    kt, kq = keys(4)  # 4 keys, 3 joints: order 0 1 2 3 2 1 0
    clip = clip_from_keys(SKEL, kt, kq, playback="pingpong", root_motion=[3.0, 0, 0])
    assert np.allclose(clip.channels[0].values[:, 0], [0, 1, 2, 3, 2, 1, 0], rtol=0, atol=1e-15)


def test_root_travel_first_does_not_end_the_check():
    a = Animation("x", [chan(0, "translation", [0, 0, 0], [5, 0, 0]),
                        chan(1, "translation", [0, 1, 0], [0, 2, 0])])
    assert not is_seamless(SKEL, a)


def test_a_short_loop_is_seamless():
    a = Animation("x", [chan(1, "translation", [0, 1, 0], [0, 1, 0], times=(0.0, 0.25, 0.5))])
    assert is_seamless(SKEL, a)
