"""The page of `skin2gltf preview RIG -o rig.html` in headless Chromium, on the cylinder.

What a person does with the page, done through its real controls (the ``#timeline`` slider
dragged with the mouse, keys pressed, options chosen) and through ``window.skin2gltf`` (the page
contract), with every picture judged against our own still of the same pose and camera
(``preview RIG -o still.png --time t --size WxH``) or against colours derived here from the
cylinder's definition (docs/cylinder.md) and equation 17. One browser runs every page of this
module (the fixture ``seen``); the stills of times only the browser knows (where a drag landed)
are rendered after it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers.browser import (
    Page,
    colour_at,
    compare,
    complaints,
    files_read,
    needs_browser,
    project,
    rgb,
    run_pages,
)
from helpers.command import run

# With `-n 2 --dist loadgroup`, one worker runs the module: one browser, one set of pages.
pytestmark = [needs_browser, pytest.mark.xdist_group("browser")]

SIZE = (320, 240)
LENGTH, RADIUS = 4.0, 0.5  # the cylinder's defaults (docs/cylinder.md)
MIN_IOU = 0.9  # the bar for silhouettes
MAX_COLOUR = 0.05  # mean colour within a few percent (of 255, per channel)


def ok(*args) -> None:
    r = run(*args)
    assert r.exit_code == 0, f"skin2gltf {' '.join(map(str, args))}:\n{r.output}"


def still(rig: Path, out: Path, time: float, *options, size=SIZE) -> Path:
    ok("preview", rig, "-o", out, "--time", time, "--size", f"{size[0]}x{size[1]}", "-q",
       *options)
    return out


def snap(out: Path, name: str | None = None) -> dict:
    return {"do": "snapshot", "png": str(out), **({"name": name} if name else {})}


def state(name: str) -> dict:
    return {"do": "state", "name": name}


def _pages(d: Path, lin: Path, rigid: Path) -> dict[str, Page]:
    for name, rig, options in [("lin", lin, ()), ("weights", lin, ("--mode", "weights",
                               "--camera", "front")),
                               ("rigid", rigid, ("--mode", "weights", "--camera", "front")),
                               ("methods", lin, ("--method", "lbs,dqs")),
                               ("beside", lin, ("--no-embed",))]:
        ok("preview", rig, "-o", d / f"{name}.html", "-q", *options)
    return {
        "beside": Page(d / "beside.html", SIZE, [{"do": "seek", "time": 1.5},
                                                 snap(d / "beside.png")], [d / "beside.glb"]),
        "lin": Page(d / "lin.html", SIZE, [
            state("loaded"),
            {"do": "seek", "time": 1.5}, snap(d / "lin_1.5.png"),
            {"do": "seek", "time": 0.0}, snap(d / "lin_0.png"), state("rest"),
            {"do": "setMode", "mode": "skeleton"}, snap(d / "skeleton_0.png"),
            {"do": "select", "selector": "#mode", "value": "shaded", "name": "chosen"},
            {"do": "drag", "to": 0.5, "name": "dragged"}, snap(d / "drag.png"),
            {"do": "blur"},  # keys to the page, not to the slider that has the focus
            {"do": "key", "key": "ArrowRight", "name": "right"}, snap(d / "right.png"),
            {"do": "key", "key": "ArrowLeft", "name": "left"},
            {"do": "key", "key": "Space", "name": "space"}, {"do": "wait", "ms": 500,
                                                             "name": "played"},
            {"do": "key", "key": "Space", "name": "space again"},
            {"do": "wait", "ms": 200, "name": "paused"},
            {"do": "click", "selector": "#play", "name": "play button"},
            {"do": "wait", "ms": 300},
            {"do": "click", "selector": "#play", "name": "play button again"},
        ]),
        "weights": Page(d / "weights.html", SIZE, [
            {"do": "seek", "time": 0.0}, snap(d / "weights_0.png"), state("rest"),
            {"do": "setJoint", "joint": "joint_1"}, snap(d / "heat_1.png"),
        ]),
        "rigid": Page(d / "rigid.html", SIZE, [
            {"do": "seek", "time": 0.0}, snap(d / "rigid_0.png"), state("rest"),
            {"do": "setJoint", "joint": "joint_0"}, snap(d / "rigid_heat_0.png"),
        ]),
        "methods": Page(d / "methods.html", (2 * SIZE[0], SIZE[1]), [
            state("loaded"), {"do": "setMode", "mode": "methods"}, {"do": "seek", "time": 3.0},
            snap(d / "methods_3.png"), {"do": "setMode", "mode": "shaded"},
            snap(d / "shaded_wide_3.png"),
        ]),
    }


@pytest.fixture(scope="module")
def seen(tmp_path_factory):
    """Every page of the module opened in one browser: ``{name: report}``, ``steps`` (each
    page's named step results), the folder (``dir``) and the rigs (``lin``, ``rigid``)."""
    d = tmp_path_factory.mktemp("page")
    lin, rigid = d / "lin.glb", d / "rigid.glb"
    ok("cylinder", "-o", lin)
    ok("cylinder", "-o", rigid, "--weights", "rigid")
    pages = _pages(d, lin, rigid)
    # Chromium reads a file:// URL from a file:// page (--no-embed's rig beside it) only when
    # allowed to; every request is recorded all the same.
    reports = dict(zip(pages, run_pages(list(pages.values()),
                                        flags=["--allow-file-access-from-files"]), strict=True))
    return {"dir": d, "lin": lin, "rigid": rigid, "reports": reports, "pages": pages}


def steps(seen, name: str) -> dict:
    return seen["pages"][name].named(seen["reports"][name])


def test_every_page_loads_from_file_with_no_console_message_and_no_network(seen):
    for name, report in seen["reports"].items():
        if name == "beside":
            continue
        assert complaints(report) == [], name
        assert files_read(report) == [Path(report["file"]).as_uri()], name


def test_no_embed_page_reads_only_the_glb_beside_it(seen):
    """--no-embed: the rig as beside.glb next to the page, read by a relative URL."""
    d = seen["dir"]
    report = seen["reports"]["beside"]
    assert complaints(report) == []
    assert files_read(report) == sorted([(d / "beside.html").as_uri(), (d / "beside.glb").as_uri()])
    assert (d / "beside.html").stat().st_size < (d / "lin.html").stat().st_size
    match = compare(d / "beside.png", d / "lin_1.5.png")
    assert match["iou"] > 0.99 and match["colour"] < 0.005, match  # the same page, the same rig


def test_snapshot_matches_the_still_of_the_same_time(seen):
    steps(seen, "lin")
    d = seen["dir"]
    for t in (0.0, 1.5):
        match = compare(d / f"lin_{t:g}.png", still(seen["lin"], d / f"still_{t:g}.png", t))
        assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, (t, match)
        assert match["background"] <= 2, match  # the stills' background, to a rounding
    # ... and the two times are told apart: the pose moved.
    assert compare(d / "lin_0.png", d / "still_1.5.png")["iou"] < MIN_IOU


def test_snapshot_is_the_view_alone_at_the_window_size(seen):
    first = steps(seen, "lin")["loaded"]
    assert first["canvas"] == {"width": SIZE[0], "height": SIZE[1]}
    assert rgb(seen["dir"] / "lin_0.png").shape == (SIZE[1], SIZE[0], 3)
    assert first["controls"] == {"play": "button", "timeline": "input", "time": first["controls"]
                                 ["time"], "speed": first["controls"]["speed"], "clip": "select",
                                 "mode": "select"}
    assert first["timeline"]["type"] == "range"
    assert first["timeline"]["max"] == pytest.approx(first["duration"])


def test_dragging_the_timeline_moves_the_pose_to_the_time_shown(seen):
    after = steps(seen, "lin")["dragged"]  # to the slider's middle
    d = seen["dir"]
    duration = after["duration"]
    assert after["playing"] is False
    assert abs(after["time"] - duration / 2) < 0.1 * duration, after
    assert after["timeline"]["value"] == pytest.approx(after["time"], abs=1e-6)
    shown = [float(x) for x in re.findall(r"\d+\.\d+", after["timeText"])]
    assert any(abs(x - after["time"]) < 0.01 for x in shown), after["timeText"]
    match = compare(d / "drag.png", still(seen["lin"], d / "still_drag.png", after["time"]))
    assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, match
    assert compare(d / "drag.png", d / "still_0.png")["iou"] < MIN_IOU  # it moved


def test_keys_space_plays_and_pauses_arrows_step_one_frame(seen):
    s = steps(seen, "lin")
    dragged, right, left = s["dragged"]["time"], s["right"]["time"], s["left"]["time"]
    # ArrowRight: one frame on (the cylinder keys once a second: at most a key's spacing).
    assert 0 < right - dragged <= 1.0 + 1e-6
    assert left == pytest.approx(dragged, abs=1e-6)
    match = compare(seen["dir"] / "right.png",
                    still(seen["lin"], seen["dir"] / "still_right.png", right))
    assert match["iou"] >= MIN_IOU, match
    assert s["space"]["playing"] is True and s["played"]["playing"] is True
    assert s["played"]["time"] != pytest.approx(left, abs=1e-3)  # time ran
    assert s["space again"]["playing"] is False
    assert s["paused"]["time"] == pytest.approx(s["space again"]["time"], abs=1e-6)  # stopped
    assert s["play button"]["playing"] is True and s["play button again"]["playing"] is False


def test_clip_chooser_and_modes_of_a_plain_page(seen):
    first = steps(seen, "lin")["loaded"]
    assert first["clips"] == ["bend"] == first["clipOptions"]
    assert first["clip"] == "bend"
    # Made without --method, the page offers every mode but the side-by-side one.
    assert first["modes"] == first["modeOptions"] == ["shaded", "wireframe", "weights",
                                                       "skeleton"]


def warm(colours: np.ndarray) -> np.ndarray:
    """Which RGB colours are the bones' orange or the joints' red (the stills draw the rig
    bluish-grey and the floor grey: nothing else is much redder than blue)."""
    return colours[:, 0] - colours[:, 2] > 60


def test_skeleton_mode_draws_the_bones(seen):
    """Where the bones j0-j1-j2 project (the upright rest pose at t = 0), skeleton mode shows
    them, warm over the cool ghost of the mesh, as the still's skeleton mode does; shaded mode
    shows no bone."""
    d = seen["dir"]
    camera = steps(seen, "lin")["rest"]["camera"]
    bone = np.column_stack([np.zeros(41), np.linspace(0.1, 0.8 * LENGTH, 41), np.zeros(41)])
    xy = project(bone, camera, SIZE)
    ref = still(seen["lin"], d / "still_skeleton.png", 0.0, "--mode", "skeleton")
    assert warm(colour_at(rgb(ref), xy, radius=0)).mean() > 0.6  # the expectation holds
    assert warm(colour_at(rgb(d / "skeleton_0.png"), xy, radius=0)).mean() > 0.6
    assert not warm(colour_at(rgb(d / "lin_0.png"), xy, radius=0)).any()
    match = compare(d / "skeleton_0.png", ref)
    assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, match


def _front_points(heights) -> np.ndarray:
    """Points of the rest-pose cylinder's surface facing the front camera (+z), at ``heights``."""
    h = np.asarray(heights, dtype=np.float64)
    return np.column_stack([np.zeros_like(h), h, np.full_like(h, RADIUS)])


def test_weights_mode_shows_equation_17(seen):
    """Linear weights W0 = 1 - y/L, W1 = y/L: equation 17 paints (W0, W1, 0), unlit; between
    the end rings (one joint: blue) the colour is linear in y, so exact at any height."""
    rest = steps(seen, "weights")["rest"]
    d = seen["dir"]
    assert rest["mode"] == "weights"
    heights = np.array([1.0, 2.0, 3.0])
    expected = 255 * np.column_stack([1 - heights / LENGTH, heights / LENGTH, 0 * heights])
    xy = project(_front_points(heights), rest["camera"], SIZE)
    got = colour_at(rgb(d / "weights_0.png"), xy)
    assert np.abs(got - expected).max() <= 12, (got, expected)
    match = compare(d / "weights_0.png", still(seen["lin"], d / "still_weights.png", 0.0,
                                               "--mode", "weights", "--camera", "front"))
    assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, match
    # One joint's weight (joint_1 = y/L) on Blender's ramp: 0.25 cyan, 0.5 green, 0.75 yellow.
    heat = colour_at(rgb(d / "heat_1.png"), xy)
    assert np.abs(heat - [[0, 255, 255], [0, 255, 0], [255, 255, 0]]).max() <= 12, heat
    match = compare(d / "heat_1.png", still(seen["lin"], d / "still_heat.png", 0.0, "--mode",
                                            "weights", "--camera", "front", "--joint", "joint_1"))
    assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, match


def test_weights_mode_on_rigid_weights(seen):
    """Rigid: every vertex has one joint, so equation 17 paints it all pure blue; joint 0's heat
    map is red below L/2 (weight 1) and blue above (weight 0)."""
    d = seen["dir"]
    camera = steps(seen, "rigid")["rest"]["camera"]
    xy = project(_front_points([0.5, 1.0, 1.5, 2.5, 3.0, 3.5]), camera, SIZE)
    got = colour_at(rgb(d / "rigid_0.png"), xy)
    assert np.abs(got - [0, 0, 255]).max() <= 12, got
    heat = colour_at(rgb(d / "rigid_heat_0.png"), xy)
    expected = [[255, 0, 0]] * 3 + [[0, 0, 255]] * 3
    assert np.abs(heat - expected).max() <= 12, heat


def test_methods_mode_shows_each_method_as_the_still_does(seen):
    loaded = steps(seen, "methods")["loaded"]
    d = seen["dir"]
    assert "methods" in loaded["modes"] and "methods" in loaded["modeOptions"]
    ref = still(seen["lin"], d / "still_methods.png", 3.0, "--method", "lbs,dqs")
    match = compare(d / "methods_3.png", ref, cells=2)
    assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, match
    assert compare(d / "shaded_wide_3.png", ref, cells=2)["iou"] < MIN_IOU  # one is not two
