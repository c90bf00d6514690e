"""BVH -> glTF -> BVH with no option: a long 120 fps capture keeps its frame rate, exactly
when the glTF is ours (the source's frame time rides in the animation's extras), and by a
robust estimate from float32 key times when it is not."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.bvh_oracle import bvh_world

from skin2gltf import playback
from skin2gltf.cli import cli

FRAMES = 2400
FRAME_TIME = "0.0083333"  # as CMU's 120 fps files write it


def capture(frames: int = FRAMES) -> str:
    """A small skeleton (root, two joints, an end) moving smoothly for ``frames`` frames."""
    t = np.arange(frames) / 120.0
    rows = np.column_stack([
        0.8 * np.sin(0.5 * t), 90 + 2 * np.sin(3 * t), 0.6 * t,  # root position (cm)
        30 * np.sin(t), 20 * np.cos(1.3 * t), 10 * np.sin(2.1 * t),  # root ZXY
        45 * np.sin(2 * t), 15 * np.sin(0.7 * t), 5 * np.cos(t),  # hip ZXY
        60 * np.sin(1.5 * t + 1), 0 * t, 25 * np.sin(0.9 * t),  # knee ZXY
    ])
    head = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -42 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -42 0
      }
    }
  }
}
MOTION
"""
    body = "\n".join(" ".join(f"{x:.5f}" for x in r) for r in rows)
    return head + f"Frames: {frames}\nFrame Time: {FRAME_TIME}\n{body}\n"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def diagonal(world: np.ndarray) -> float:
    p = world[..., :3, 3].reshape(-1, 3)
    return float(np.linalg.norm(np.ptp(p, axis=0)))


def round_trip(tmp_path, strip_extras: bool):
    src = tmp_path / "capture.bvh"
    src.write_text(capture())
    gltf = tmp_path / "capture.gltf"
    r = run("convert", src, "-o", gltf)
    assert r.exit_code == 0, r.output
    if strip_extras:  # as if another tool had written the glTF
        doc = json.loads(gltf.read_text())
        for a in doc["animations"]:
            a.pop("extras", None)
        gltf.write_text(json.dumps(doc))
    back = tmp_path / "back.bvh"
    r = run("convert", gltf, "-o", back)
    assert r.exit_code == 0, r.output
    return src, back


@pytest.mark.parametrize("strip_extras", [False, True], ids=["ours", "foreign"])
def test_a_long_120_fps_capture_goes_to_gltf_and_back_with_no_option(tmp_path, strip_extras):
    src, back = round_trip(tmp_path, strip_extras)
    text = back.read_text()
    assert f"Frames: {FRAMES}\n" in text
    if not strip_extras:
        assert f"Frame Time: {FRAME_TIME}\n" in text  # the source's own, exactly
    times = np.linspace(0.0, (FRAMES - 1) * float(FRAME_TIME), 13)
    want, got = bvh_world(src, times), bvh_world(back, times)
    assert want["names"] == got["names"]
    err = np.abs(got["world"][..., :3, 3] - want["world"][..., :3, 3]).max()
    assert err <= 1e-5 * diagonal(want["world"]), err / diagonal(want["world"])


def f32(x):
    return np.asarray(x, dtype=np.float32).astype(np.float64)


@pytest.mark.parametrize(("frame_time", "want"), [
    (1 / 120, 1 / 120), (0.0083333, 0.0083333), (1 / 30, 1 / 30), (1001 / 30000, 1001 / 30000),
    (1 / 24, 1 / 24), (0.04, 0.04)])
def test_float32_keys_snap_to_the_rate_they_were_written_at(frame_time, want):
    keys = f32(np.arange(2378) * frame_time)
    assert playback.key_spacing(keys) == want


def test_an_odd_rate_is_the_least_squares_fit_of_all_keys():
    dt = 0.0123456789
    keys = f32(np.arange(3000) * dt)
    got = playback.key_spacing(keys)
    assert got is not None and abs(got - dt) < 1e-10


def test_a_missing_frame_keeps_the_grid_and_uneven_keys_have_none():
    keys = np.delete(np.arange(100) / 30.0, [3, 50])
    assert playback.key_spacing(keys) == 1 / 30
    assert playback.key_spacing(np.array([0.0, 0.1, 0.35])) is None
    assert playback.key_spacing(np.arange(1, 10) / 30.0) == 1 / 30  # from frame 1
    assert playback.key_spacing(np.arange(1, 10) / 30.0 + 0.01) is None  # off the grid from 0
    # A frame time given with the clip wins when the keys fit it, and is ignored otherwise.
    assert playback.key_spacing(f32(np.arange(500) * 0.0083333), hint=0.0083333) == 0.0083333
    assert playback.key_spacing(np.arange(50) / 30.0, hint=0.02) == 1 / 30


def test_keys_dropped_from_most_frames_still_find_the_grid():
    frames = np.array([0, 1, 5, 9, 13, 17, 21, 22, 30])  # most steps are 4 frames
    assert playback.key_spacing(f32(frames / 120.0)) == 1 / 120


def test_a_clip_resampled_to_a_lower_rate_is_not_written_at_the_source_rate():
    keys = np.arange(0, 2400, 4) / 120.0  # every fourth frame: 30 fps
    assert playback.key_spacing(f32(keys), hint=0.0083333) == 1 / 30
    assert playback.key_spacing(f32(np.array([0, 1, 5, 9]) * 0.0083333), hint=0.0083333) == \
        0.0083333
