"""The browser harness itself (tests/js/page.mjs through helpers.browser), on a test-only
stand-in page (tests/js/standin_page.html, three.js beside it) with planted faults: what the page
tests rely on it to see (a network request, a console error, a rejected ``ready``) it reports,
and its steps reach the page."""

from __future__ import annotations

import pytest
from helpers.browser import Page, complaints, needs_browser, rgb, run_pages
from helpers.command import run
from helpers.oracles import JS_DIR

# With `-n 2 --dist loadgroup`, one worker runs the module: one browser, one set of pages.
pytestmark = [needs_browser, pytest.mark.xdist_group("browser")]

STANDIN = JS_DIR / "standin_page.html"
CAMERA = '{"position":[6,3,8],"target":[0,2,0],"up":[0,1,0],"yfov":0.61}'


def test_the_harness_reports_what_a_page_does_wrong(tmp_path):
    glb = tmp_path / "rigid.glb"
    assert run("cylinder", "-o", glb, "--weights", "rigid").exit_code == 0
    query = f"?glb={glb}&cam={CAMERA}"
    beside = [glb, f"{JS_DIR / 'node_modules' / 'three'}/"]
    pages = [
        Page(STANDIN, (200, 150), [{"do": "seek", "time": 1.0},
                                   {"do": "snapshot", "png": str(tmp_path / "a.png")},
                                   {"do": "drag", "to": 0.5}, {"do": "blur"},
                                   {"do": "key", "key": "ArrowRight"}], beside, query),
        # three.js and the rig read unannounced, a fetch and a console error
        Page(STANDIN, (200, 150), [], [], query + "&fault=fetch,console"),
        Page(STANDIN, (200, 150), [], beside, query + "&fault=reject"),
    ]
    good, bad, rejecting = run_pages(pages, flags=["--allow-file-access-from-files"])
    assert complaints(good) == []
    assert rgb(tmp_path / "a.png").shape == (150, 200, 3)
    snapshot, dragged, _, stepped = good["results"][1:]
    assert snapshot["width"] == 200 and snapshot["height"] == 150
    assert 2.0 < dragged["time"] < 4.0 and dragged["timeline"]["value"] == dragged["time"]
    assert stepped["time"] > dragged["time"]
    said = complaints(bad)
    assert "network request: https://example.invalid/planted" in said
    assert f"network request: {glb.as_uri()}" in said
    assert "console error: planted console error" in " ".join(said)
    assert rejecting["ready"] == "ready rejected: planted: the rig did not load"
