"""The default key rate of course input: a few key poses play one a second (the course's
convention), a sampled clip of many frames plays at 30 fps; a note says which, and
``--seconds-per-key`` overrides it silently."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.gltf_raw import Raw

from skin2gltf.cli import cli
from skin2gltf.io.course import write_course_rig
from skin2gltf.monster import monster_parts


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def course_rig(folder, keys: int):
    """The bundled monster with ``keys`` key poses (its 12 walk poses, cycled)."""
    skeleton, mesh, key_t, key_q = monster_parts()
    pick = np.arange(keys) % key_t.shape[0]
    return write_course_rig(folder, f"m{keys}", skeleton, mesh, key_t[pick], key_q[pick])[0]


def duration(glb) -> float:
    """The clip's length as the file stores it: the largest key time of any sampler."""
    raw = Raw(glb)
    anim = raw.json["animations"][0]
    return max(float(raw.json["accessors"][s["input"]]["max"][0]) for s in anim["samplers"])


def notes(r) -> list[str]:
    return [ln for ln in r.stderr.splitlines() if ln.startswith("note: ")]


def test_a_sampled_clip_of_101_frames_plays_in_seconds_at_30_fps(tmp_path):
    obj = course_rig(tmp_path, 101)
    out = tmp_path / "m.glb"
    r = run("convert", obj, "-o", out)
    assert r.exit_code == 0, r.output
    # loop: the 101 frames and the first again, 101 steps of 1/30 s.
    assert duration(out) == pytest.approx(101 / 30, abs=1e-5)
    assert notes(r) == [
        f"note: {tmp_path / 'm101.animations'}: 101 keys, taken as frames sampled at 30 fps "
        "(a 3.367 s clip; more than 24 keys are taken as frames); --seconds-per-key T sets "
        "the spacing (1: one key a second)"]


def test_a_few_key_poses_keep_one_second_a_key(tmp_path):
    obj = course_rig(tmp_path, 12)
    out = tmp_path / "m.glb"
    r = run("convert", obj, "-o", out, "--playback", "pingpong")
    assert r.exit_code == 0, r.output
    assert duration(out) == pytest.approx(22.0, abs=1e-5)  # 0 1 .. 11 .. 1 0
    assert notes(r) == [
        f"note: {tmp_path / 'm12.animations'}: 12 key poses, played one a second (a 22 s "
        "clip; more than 24 keys would be taken as frames at 30 fps); --seconds-per-key T "
        "sets the spacing"]


def test_the_boundary_is_24_key_poses(tmp_path):
    for keys, seconds in ((24, 24.0), (25, 25 / 30)):
        out = tmp_path / f"{keys}.glb"
        assert run("convert", course_rig(tmp_path, keys), "-o", out, "-q").exit_code == 0
        assert duration(out) == pytest.approx(seconds, abs=1e-5)


def test_seconds_per_key_wins_without_a_note_and_quiet_hides_the_note(tmp_path):
    obj = course_rig(tmp_path, 101)
    out = tmp_path / "m.glb"
    # The Makefile's demo walk passes 0.25 s a key.
    r = run("convert", obj, "-o", out, "--seconds-per-key", "0.25")
    assert r.exit_code == 0, r.output
    assert duration(out) == pytest.approx(101 * 0.25, abs=1e-5)
    assert notes(r) == []
    r = run("convert", obj, "-o", out, "-q")
    assert r.exit_code == 0 and r.stderr == ""


def test_the_help_says_how_the_rate_is_chosen():
    r = run("convert", "--help")
    text = " ".join(r.output.split())
    assert ("Seconds between keyframes [default: by their number: 1 for up to 24 key poses, "
            "the course's; 1/30 for more, taken as the frames of a clip sampled at 30 fps; a "
            "note says which]") in text
