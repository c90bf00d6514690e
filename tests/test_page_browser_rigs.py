"""The page of `skin2gltf preview RIG -o rig.html` in headless Chromium, on real rigs: the
monster fixture and the third-party samples (../shared/samples/gltf; skipped without them).

Each rig's page must load offline with nothing in the console, list every clip of the file in
its clip chooser (the names read here by pygltflib, not by us), switch clips from the chooser,
and show, for its first and last clip, the pose and camera of our own still at the same time.
A --no-embed page opened from disk says how to open it instead. One browser opens every page
(the fixture ``seen``).
"""

from __future__ import annotations

from pathlib import Path

import pygltflib
import pytest
from helpers.browser import Page, compare, complaints, files_read, needs_browser, run_pages
from helpers.bvh_samples import BVH_SAMPLES
from helpers.command import run
from helpers.paths import HAVE_SAMPLES, ROOT, SAMPLES

# With `-n 2 --dist loadgroup`, one worker runs the module: one browser, one set of pages.
pytestmark = [needs_browser, pytest.mark.xdist_group("browser")]

SIZE = (320, 240)
MIN_IOU = 0.9
MAX_COLOUR = 0.05
SAMPLE_NAMES = ("CesiumMan.glb", "Fox.glb", "RiggedSimple.gltf", "RobotExpressive.glb",
                "SimpleSkin.gltf", "mixamo_freebvh.bvh")
RIGS = ("monster", *SAMPLE_NAMES)
# As `make demo`, but farther: the monster walks 4 units along -y of its own axes, and the
# camera follows it (the page's as the still's).
MONSTER_WALK = ("--seconds-per-key", "0.25", "--playback", "pingpong", "--root-motion",
                "0,-4,0")
TIMES = {"monster": (0.5, 2.5)}  # the times compared with stills (first clip), by rig
VIEW = {"monster": ("--camera-motion", "follow")}  # the page's and the stills' options, by rig


def ok(*args) -> None:
    r = run(*args)
    assert r.exit_code == 0, f"skin2gltf {' '.join(map(str, args))}:\n{r.output}"


def file_clips(path: Path) -> list[str | None]:
    """The animations' names in file order, as pygltflib reads them (None: unnamed)."""
    return [a.name for a in pygltflib.GLTF2().load(str(path)).animations]


def _source(name: str, d: Path) -> Path:
    if name == "monster":  # the fixture in the course's formats, made a GLB here
        glb = d / "monster.glb"
        ok("convert", ROOT / "fixtures" / "monster.obj", "-o", glb, "-q", *MONSTER_WALK)
        return glb
    if name.endswith(".bvh"):  # a capture with its capsule body, made a GLB here
        glb = d / f"{Path(name).stem}.glb"
        ok("convert", BVH_SAMPLES / name, "-o", glb, "-q")
        return glb
    return SAMPLES / name


def _page(name: str, rig: Path, d: Path) -> Page:
    html = d / f"{Path(name).stem}.html"
    ok("preview", rig, "-o", html, "-q", *VIEW.get(name, ()))
    last = len(file_clips(rig)) - 1
    steps: list[dict] = [{"do": "state", "name": "loaded"}]
    for k, t in enumerate(TIMES.get(name, (0.5,))):
        steps += [{"do": "seek", "time": t},
                  {"do": "snapshot", "png": str(d / f"{html.stem}_a{k}.png")}]
    if last > 0:
        steps += [{"do": "select", "selector": "#clip", "value": str(last), "name": "chosen"},
                  {"do": "seek", "time": 0.5},
                  {"do": "snapshot", "png": str(d / f"{html.stem}_b.png")},
                  {"do": "setClip", "clip": 0}, {"do": "state", "name": "back"}]
    return Page(html, SIZE, steps)


@pytest.fixture(scope="module")
def seen(tmp_path_factory):
    """``{rig: (source file, Page, report)}`` for the monster and every sample present."""
    d = tmp_path_factory.mktemp("pages")
    names = ["monster", *(SAMPLE_NAMES if HAVE_SAMPLES else ())]
    sources = {n: _source(n, d) for n in names}
    pages = {n: _page(n, sources[n], d) for n in names}
    # A --no-embed page opened from disk in a browser that reads no file:// URL from a file://
    # page (Chromium's default, as a double-click opens it): it must say so, and how to open it.
    ok("cylinder", "-o", d / "cylinder.glb")
    ok("preview", d / "cylinder.glb", "-o", d / "beside.html", "-q", "--no-embed")
    pages["beside"] = Page(d / "beside.html", SIZE, allow=[d / "beside.glb"])
    reports = run_pages(list(pages.values()))
    return {n: (sources.get(n), pages[n], r) for n, r in zip(pages, reports, strict=True)}


def rig(seen, name: str):
    if name not in seen:
        pytest.skip(f"the third-party glTF samples are not at {SAMPLES}")
    return seen[name]


@pytest.mark.parametrize("name", RIGS)
def test_page_loads_offline_and_quietly(seen, name):
    _, _, report = rig(seen, name)
    assert complaints(report) == []
    assert files_read(report) == [Path(report["file"]).as_uri()]


def test_a_page_beside_its_rig_opened_from_disk_says_how_to_open_it(seen):
    _, _, report = seen["beside"]
    assert str(report["ready"]).startswith("ready rejected: beside.glb: ")
    assert "over HTTP" in report["ready"]
    assert report["forbidden"] == [] and report["pageErrors"] == []


@pytest.mark.parametrize("name", RIGS)
def test_clip_chooser_lists_every_clip_of_the_file(seen, name):
    source, page, report = rig(seen, name)
    loaded = page.named(report)["loaded"]
    names = file_clips(source)
    assert len(loaded["clips"]) == len(names) == len(loaded["clipOptions"])
    assert loaded["clipOptions"] == loaded["clips"]
    for shown, named in zip(loaded["clips"], names, strict=True):
        assert shown == named if named else shown  # an unnamed clip still gets a label
    assert loaded["clip"] == loaded["clips"][0]
    if len(names) > 1:  # choosing the last from #clip plays it; setClip(0) goes back
        chosen, back = page.named(report)["chosen"], page.named(report)["back"]
        assert chosen["clip"] == loaded["clips"][-1]
        assert chosen["timeline"]["max"] == pytest.approx(chosen["duration"])
        assert back["clip"] == loaded["clips"][0]


def _matches_still(seen, name: str, tag: str, t: float, options, tmp_path: Path) -> None:
    source, page, report = rig(seen, name)
    page.named(report)
    png = tmp_path / f"{tag}.png"
    ok("preview", source, "-o", png, "--time", t, "--size", f"{SIZE[0]}x{SIZE[1]}", "-q",
       *VIEW.get(name, ()), *options)
    match = compare(page.file.parent / f"{page.file.stem}_{tag}.png", png)
    assert match["iou"] >= MIN_IOU and match["colour"] <= MAX_COLOUR, (tag, match)
    assert match["background"] <= 2, (tag, match)


@pytest.mark.parametrize("name", RIGS)
def test_snapshot_matches_the_still_of_each_clip(seen, name, tmp_path):
    """The first clip at 0.5 s, and the last clip, chosen from #clip, at 0.5 s; the background
    is the stills'."""
    source = rig(seen, name)[0]
    _matches_still(seen, name, "a0", 0.5, (), tmp_path)
    if len(file_clips(source)) > 1:
        _matches_still(seen, name, "b", 0.5, ("--clip", str(len(file_clips(source)) - 1)),
                       tmp_path)


def test_the_following_camera_matches_the_still_later_in_the_walk(seen, tmp_path):
    """2.5 s, between two framing samples and near the walk's turn: the still's camera there is
    the clip's path between them, as the page draws it (not pulled towards that time's pose)."""
    _matches_still(seen, "monster", "a1", 2.5, (), tmp_path)
