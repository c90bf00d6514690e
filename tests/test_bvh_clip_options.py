"""``skeleton_and_clip`` at its edges: option checks (exact messages), the magnitude bound
after scaling (values at and past ±1e12 written by hand), and its defaults."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.bvh import parse_bvh, skeleton_and_clip


def bvh_text(offset: str = "0 1 0", frames: tuple[str, ...] = ("0 0 0 0 0 0", "1 2 3 4 5 6"),
             frame_time: str = "0.5") -> str:
    return ("HIERARCHY\nROOT Hips\n{\n  OFFSET " + offset + "\n  CHANNELS 6 Xposition Yposition "
            "Zposition Zrotation Xrotation Yrotation\n}\nMOTION\n"
            f"Frames: {len(frames)}\nFrame Time: {frame_time}\n"
            + "".join(f + "\n" for f in frames))


def bvh(**kwargs):
    return parse_bvh(bvh_text(**kwargs), "a.bvh")


def error_of(b, **options) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow must be checked, not warned about
        with pytest.raises(Skin2GltfError) as e:
            skeleton_and_clip(b, **options)
    return str(e.value)


def test_the_clip_is_called_motion_by_default():
    _, clip = skeleton_and_clip(bvh())
    assert clip.name == "motion"
    _, clip = skeleton_and_clip(bvh(), name="walk")
    assert clip.name == "walk"


@pytest.mark.parametrize("scale, shown", [(0.0, "0.0"), (-1.0, "-1.0"), (float("nan"), "nan"),
                                          (float("inf"), "inf")])
def test_scale_must_be_positive_and_finite(scale, shown):
    assert error_of(bvh(), scale=scale) == f"--scale: {shown} is not a positive number"


def test_up_is_y_or_z():
    assert error_of(bvh(), up="x") == "--up: 'x' is not one of y, z"
    assert error_of(bvh(), up="Y") == "--up: 'Y' is not one of y, z"


def test_a_scaled_frame_value_beyond_the_bound():
    # 1e11 is fine as written; times 100 it is 1e13, past the bound, though the offsets are not.
    b = bvh(frames=("0 0 0 0 0 0", "1e11 0 0 0 0 0"))
    assert error_of(b, scale=100.0) == ("--scale: 100 puts an OFFSET or a frame value beyond "
                                        "±1e+12")
    # ... and 0.01 brings it down: the root moves 1e9 along x.
    _, clip = skeleton_and_clip(b, scale=0.01)
    t = [c for c in clip.channels if c.path == "translation"][0]
    np.testing.assert_allclose(t.values[1], [1e9, 0.01, 0.0])


def test_a_scaled_offset_beyond_the_bound_and_an_overflow():
    b = bvh(offset="0 1e12 0")
    assert error_of(b, scale=1.5) == "--scale: 1.5 puts an OFFSET or a frame value beyond ±1e+12"
    # 1e12 * 1e300 overflows to inf: refused the same way, with no overflow warning.
    assert error_of(b, scale=1e300) == ("--scale: 1e+300 puts an OFFSET or a frame value beyond "
                                        "±1e+12")


def test_the_bound_itself_is_allowed():
    sk, clip = skeleton_and_clip(bvh(offset="0 -1e12 0", frames=("0 0 0 0 0 0", "1e12 0 0 0 0 0")))
    np.testing.assert_array_equal(sk.translations, [[0.0, -1e12, 0.0]])
    t = [c for c in clip.channels if c.path == "translation"][0]
    np.testing.assert_array_equal(t.values[1], [1e12, -1e12, 0.0])


def test_values_below_one_allow_a_large_scale():
    # All offsets and values are 0 or below 1 in size: 1.5e12 keeps them within the bound.
    b = bvh(offset="0 0 0", frames=("0 0 0 0 0 0", "0.5 0 0 0 0 0"))
    _, clip = skeleton_and_clip(b, scale=1.5e12)
    t = [c for c in clip.channels if c.path == "translation"][0]
    np.testing.assert_array_equal(t.values[1], [0.75e12, 0.0, 0.0])
    still = bvh(offset="0 0 0", frames=())
    sk, none = skeleton_and_clip(still, scale=1.5e12)
    assert none is None and np.all(sk.translations == 0.0)


def test_the_last_frame_time_is_bounded():
    # Frame i plays at i * T: with T = 1e12 s, frame 1 is at the bound and frame 2 beyond it.
    two = bvh(frame_time="1e12")
    _, clip = skeleton_and_clip(two)
    np.testing.assert_array_equal(clip.channels[0].times, [0.0, 1e12])
    three = bvh(frame_time="1e12", frames=("0 0 0 0 0 0",) * 3)
    assert error_of(three) == "a.bvh: Frame Time: 1e+12 s over 3 frames ends beyond ±1e+12 s"
    many = bvh(frame_time="1e9", frames=("0 0 0 0 0 0",) * 1002)
    assert error_of(many) == "a.bvh: Frame Time: 1e+09 s over 1,002 frames ends beyond ±1e+12 s"


def test_a_joint_with_fewer_than_three_rotation_channels():
    # Leg turns about z alone, Arm about x then y; the file's first column (the root's
    # x position, 7) must not leak into them.
    text = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
            "  JOINT Leg\n  {\n    OFFSET 0 -1 0\n    CHANNELS 1 Zrotation\n  }\n"
            "  JOINT Arm\n  {\n    OFFSET 1 0 0\n    CHANNELS 2 Xrotation Yrotation\n  }\n}\n"
            "MOTION\nFrames: 1\nFrame Time: 0.1\n7 0 0 30 -50 20\n")
    _, clip = skeleton_and_clip(parse_bvh(text, "a.bvh"))
    rot = {c.node: c.values[0] for c in clip.channels if c.path == "rotation"}
    assert sorted(rot) == [1, 2]
    for node, want in ((1, Rotation.from_euler("Z", [30], degrees=True)),
                       (2, Rotation.from_euler("XY", [-50, 20], degrees=True))):
        w = want.as_quat().reshape(4)
        assert min(np.abs(rot[node] - w).max(), np.abs(rot[node] + w).max()) < 1e-12


def test_z_up_turns_the_roots_rest_offset_too():
    # (x, y, z) z-up is (x, z, -y) y-up: the rest OFFSET 0 1 0 becomes 0 0 -1 (what the body
    # and the bind pose are built from; the clip's translation keys are checked elsewhere).
    sk, _ = skeleton_and_clip(bvh(), up="z")
    np.testing.assert_allclose(sk.translations, [[0.0, 0.0, -1.0]], atol=1e-15)
    sk_y, _ = skeleton_and_clip(bvh())
    np.testing.assert_array_equal(sk_y.translations, [[0.0, 1.0, 0.0]])
