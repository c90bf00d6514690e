"""``preview -o rig.html``: the page is one offline file, holds the rig as convert writes it,
and the view the page opens with (clips, camera, weights, skeleton, deformer bakes) is right.

The page's bytes are read by tests/helpers/page.py, as a browser reads them, without
skin2gltf; the expected values come from the GLB read by tests/helpers/gltf_raw.py, closed
forms and the course's equation 17. The page in a browser is tested by the browser tests."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.command import run
from helpers.gltf_raw import Raw
from helpers.oracles import replay
from helpers.page import NO_THREE, PageFile, three_installed
from helpers.paths import SAMPLES, needs_samples

from skin2gltf.io.html_page import THREE_ENV

pytestmark = pytest.mark.skipif(not three_installed(), reason=NO_THREE)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A cylinder (linear weights, the bend), its page, and convert's GLB of it."""
    d = tmp_path_factory.mktemp("page")
    assert run("cylinder", "-o", d / "cyl.glb", "-q").exit_code == 0
    assert run("preview", d / "cyl.glb", "-o", d / "cyl.html", "-q").exit_code == 0
    assert run("convert", d / "cyl.glb", "-o", d / "convert.glb", "-q").exit_code == 0
    return d


def test_the_page_is_one_offline_file_within_the_size_bound(made):
    page = PageFile(made / "cyl.html")
    links = [(t, k, v) for t, k, v in page.attributes() if k in ("src", "href") or
             (k == "data-src" and v)]
    assert links == []
    assert b"http://" not in page.raw and b"https://" not in page.raw
    assert max(page.raw) < 0x80 or b'charset="windows-1252"' in page.raw[:1024]
    for name in ("s2g-rig", "s2g-modules", "s2g-arrays"):
        assert not any(c in page.scripts[name] for c in (b"\0", b"\r", b"<"))
    glb = (made / "convert.glb").stat().st_size
    assert len(page.raw) <= glb + 1_000_000


def test_the_embedded_rig_is_what_convert_writes(made):
    assert PageFile(made / "cyl.html").block("s2g-rig") == (made / "convert.glb").read_bytes()


def test_three_js_is_bundled_in_import_order_with_no_import_left_outside(made):
    modules = PageFile(made / "cyl.html").modules()
    names = [n for n, _ in modules]
    assert names[-1] == "page.js" and "build/three.core.js" in names
    for k, (_name, source) in enumerate(modules):
        for dep in {m for m in _imports(source)}:
            assert dep in names[:k]
    core = dict(modules)["build/three.core.js"]
    assert "const REVISION = '187'" in core


def _imports(source: str) -> list[str]:
    import re

    return re.findall(r'from\s*"skin2gltf-module:([^"]+)"', source)


def test_no_embed_writes_the_glb_beside_the_page(made):
    result = run("preview", made / "cyl.glb", "-o", made / "apart.html", "--no-embed")
    assert result.exit_code == 0, result.output
    page = PageFile(made / "apart.html")
    assert (made / "apart.glb").read_bytes() == (made / "convert.glb").read_bytes()
    assert ("script", "data-src", "apart.glb") in page.attributes()
    assert page.scripts["s2g-rig"] == b""


def test_equation_17_colours_of_every_vertex(made):
    """Linear weights of two joints: red the weight of joint 0, green that of joint 1, or blue
    for a vertex bound to one joint alone (the course's equation 17)."""
    page, raw = PageFile(made / "cyl.html"), Raw(made / "convert.glb")
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    joints, weights = raw.accessor(attrs["JOINTS_0"]), raw.accessor(attrs["WEIGHTS_0"])
    weights = weights.astype(np.float64) / (255.0 if weights.dtype == np.uint8 else 1.0)
    w0 = np.where(joints == 0, weights, 0).sum(axis=1)
    w1 = np.where(joints == 1, weights, 0).sum(axis=1)
    both = (w0 > 0) & (w1 > 0)
    expected = np.where(both[:, None], np.column_stack([w0, w1, np.zeros_like(w0)]),
                        [0.0, 0.0, 1.0])
    info = page.data["primitives"]["0/0"]
    colours = page.array(info["colours"]).reshape(-1, 3) / 255.0
    assert np.abs(colours - expected).max() <= 0.5 / 255 + 1e-3
    heat = page.array(info["weights"]).reshape(len(w0), -1) / 65535.0
    slots = page.array(info["joints"]).reshape(len(w0), -1)
    assert np.allclose(np.where(slots == 1, heat, 0).sum(axis=1), w1, atol=1e-4)


def test_the_heat_ramp_is_blenders(made):
    """Blue 0, cyan 0.25, green 0.5, yellow 0.75, red 1, linear between (closed form)."""
    lut = PageFile(made / "cyl.html").array("heat_lut").reshape(256, 3) / 255.0
    w = np.arange(256) / 255.0
    c = w[:, None]
    ramp = np.select([c <= 0.25, c <= 0.5, c <= 0.75, c <= 1.0], [
        np.column_stack([0 * w, 4 * w, 1 + 0 * w]),
        np.column_stack([0 * w, 1 + 0 * w, 1 - 4 * (w - 0.25)]),
        np.column_stack([4 * (w - 0.5), 1 + 0 * w, 0 * w]),
        np.column_stack([1 + 0 * w, 1 - 4 * (w - 0.75), 0 * w])])
    assert np.abs(lut - ramp).max() <= 0.5 / 255 + 1e-9


def test_the_skeleton_is_the_skin_joints_and_their_bone(made):
    data = PageFile(made / "cyl.html").data
    raw = Raw(made / "convert.glb")
    assert data["skeleton"]["nodes"] == raw.json["skins"][0]["joints"]
    joints = raw.json["skins"][0]["joints"]
    parent_node = {c: n for n, node in enumerate(raw.json["nodes"])
                   for c in node.get("children", [])}
    assert data["skeleton"]["parents"] == [joints.index(parent_node[j]) if parent_node.get(j) in
                                           joints else -1 for j in joints]
    assert data["joints"] == [raw.json["nodes"][j].get("name", "") for j in
                              raw.json["skins"][0]["joints"]]


def _ndc(points, eye, right, up, forward, yfov, aspect):
    rel = points - eye
    depth = rel @ forward
    tan_y = math.tan(yfov / 2)
    return (rel @ right) / (depth * tan_y * aspect), (rel @ up) / (depth * tan_y)


def test_a_still_rig_is_framed_in_the_middle_80_percent(tmp_path):
    """A rig at rest all clip long, from the front: the camera looks down -z with y up and
    fits the mesh and its floor to the middle 80 % of the frame, centred (closed form)."""
    assert run("cylinder", "-o", tmp_path / "still.glb", "--angles", "0,0", "-q").exit_code == 0
    assert run("preview", tmp_path / "still.glb", "-o", tmp_path / "p.html", "--camera", "front",
               "--size", "400x300", "-q").exit_code == 0
    page, raw = PageFile(tmp_path / "p.html"), Raw(tmp_path / "still.glb")
    assert page.data["clips"] == []  # the same angle at every key: no clip
    cam = page.data["rest_camera"]
    assert cam["motion"] == "fixed" and len(cam["eyes"]) == 1
    assert np.allclose(cam["right"], [1, 0, 0]) and np.allclose(cam["up"], [0, 1, 0])
    assert np.allclose(cam["forward"], [0, 0, -1])
    assert cam["aspect"] == pytest.approx(4 / 3) and cam["yfov"] == pytest.approx(math.radians(35))
    positions = raw.accessor(raw.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    floor = cam["floor"]
    corners = np.array([[x, floor["y"], z] for x in (floor["xs"][0], floor["xs"][-1])
                        for z in (floor["zs"][0], floor["zs"][-1])])
    pts = np.concatenate([positions.astype(np.float64), corners])
    x, y = _ndc(pts, np.array(cam["eyes"][0]), *(np.array(cam[k]) for k in
                                                 ("right", "up", "forward")),
                cam["yfov"], cam["aspect"])
    assert max(np.abs(x).max(), np.abs(y).max()) == pytest.approx(0.8, abs=2e-3)
    limiting = (x, y)[int(np.abs(y).max() > np.abs(x).max())]
    assert limiting.max() == pytest.approx(-limiting.min(), abs=2e-3)
    assert floor["y"] == pytest.approx(positions[:, 1].min(), abs=1e-2)
    # A checkerboard of square cells on a grid of the cell size: the lighter tone where the
    # cell's column and row add up to an odd number.
    xs, zs = np.array(floor["xs"]), np.array(floor["zs"])
    cell = np.diff(xs[1:-1]).max()
    assert np.allclose(np.diff(xs[1:-1]), cell) and np.allclose(np.diff(zs[1:-1]), cell)
    mx, mz = np.meshgrid((xs[:-1] + xs[1:]) / 2, (zs[:-1] + zs[1:]) / 2, indexing="ij")
    odd = (np.floor(mx / cell) + np.floor(mz / cell)) % 2 == 1
    assert floor["parity"] == "".join("1" if o else "0" for o in odd.ravel())


def test_a_travelling_clip_gets_a_following_camera(tmp_path):
    """The monster walks 8 m (root motion): the camera follows it, one eye per framing time,
    all looking the same way, and the eyes travel with it."""
    from helpers.paths import ROOT

    out = tmp_path / "walk.html"
    result = run("preview", ROOT / "fixtures" / "monster.obj", "-o", out, "--seconds-per-key",
                 "0.25", "--root-motion", "0,-8,0", "--camera-motion", "follow", "-q")
    assert result.exit_code == 0, result.output
    cam = PageFile(out).data["clips"][0]["camera"]
    assert cam["motion"] == "follow" and len(cam["eyes"]) == len(cam["times"]) == 48
    eyes = np.array(cam["eyes"])
    assert np.linalg.norm(eyes[-1] - eyes[0]) == pytest.approx(8.0, rel=0.1)
    assert cam["times"] == pytest.approx(np.linspace(0, PageFile(out).data["clips"][0][
        "duration"], 48).tolist())


@needs_samples
def test_every_clip_of_the_file_in_order():
    import tempfile
    from pathlib import Path

    raw = Raw(SAMPLES / "Fox.glb")
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "fox.html"
        assert run("preview", SAMPLES / "Fox.glb", "-o", out, "--clip", "Run",
                   "--time", "0.25", "-q").exit_code == 0
        data = PageFile(out).data
    names = [a["name"] for a in raw.json["animations"]]
    ends = [max(raw.json["accessors"][s["input"]]["max"][0] for s in a["samplers"])
            for a in raw.json["animations"]]
    assert [c["name"] for c in data["clips"]] == names
    assert [c["duration"] for c in data["clips"]] == pytest.approx(ends, rel=1e-6)
    assert [c["gltf"] for c in data["clips"]] == list(range(len(names)))
    assert data["clip"] == names.index("Run") and data["time"] == 0.25
    assert not data["clay"]


def test_a_page_of_deformers_side_by_side_bakes_each(made):
    out = made / "methods.html"
    result = run("preview", made / "cyl.glb", "-o", out, "--method", "lbs,dqs", "-q")
    assert result.exit_code == 0, result.output
    page, raw = PageFile(out), Raw(made / "convert.glb")
    assert page.data["mode"] == "methods" and "methods" in page.data["modes"]
    methods = page.data["methods"]
    assert methods["names"] == ["lbs", "dqs"]
    (clip,) = page.data["clips"]
    positions = raw.accessor(raw.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    frames = {}
    for name, bake in zip(methods["names"], methods["clips"][0], strict=True):
        assert bake["frames"] == round(clip["duration"] * bake["fps"]) + 1
        q = page.array(bake["buffer"]).reshape(bake["frames"], -1, 3)
        frames[name] = np.array(bake["lo"]) + np.array(bake["step"]) * q
        step = np.max(bake["step"])
        assert np.abs(frames[name][0] - positions).max() <= step  # t = 0: the rest pose
    # Mid-clip (frame k at k / fps): the LBS bake is what three.js plays there; the DQS bake
    # is another shape (the bend's elbow keeps its volume), not a copy of LBS.
    k = frames["lbs"].shape[0] // 2
    t = k / methods["clips"][0][0]["fps"]
    three = replay(made / "convert.glb", [t], clip=0)["meshes"][0]["positions"][0]
    assert np.abs(frames["lbs"][k] - three.reshape(-1, 3)).max() <= 2 * step
    assert np.abs(frames["dqs"][k] - frames["lbs"][k]).max() > 20 * step
    faces = page.array("faces").reshape(-1, 3)
    index = raw.accessor(raw.json["meshes"][0]["primitives"][0]["indices"]).reshape(-1, 3)
    assert np.array_equal(np.sort(faces, axis=1), np.sort(index, axis=1))


@pytest.mark.parametrize("args, words", [
    (["--sheet", "2x2"], "--sheet: a page plays the whole clip itself"),
    (["--fps", "12"], "--fps: a page plays the whole clip itself"),
    (["--start", "1"], "--start: a page plays the whole clip itself"),
    (["--joint", "0"], "--joint: shows one joint's weights: use it with --mode weights"),
    (["--time", "99"], "--time: 99 s is outside clip"),
])
def test_options_a_page_cannot_take(made, args, words):
    out = made / "bad.html"
    result = run("preview", made / "cyl.glb", "-o", out, *args)
    assert result.exit_code == 2 and words in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1 and not out.exists()


def test_no_embed_needs_a_page_file(made):
    result = run("preview", made / "cyl.glb", "-o", made / "x.png", "--no-embed")
    assert result.exit_code == 2 and "--no-embed applies to .html output only" in result.output
    result = run("preview", made / "cyl.glb", "-o", "-", "--format", "html", "--no-embed")
    assert result.exit_code == 2 and "--no-embed writes NAME.glb beside the page" in result.output


def test_without_three_js_the_page_is_one_error(made, monkeypatch):
    monkeypatch.setenv(THREE_ENV, str(made / "nowhere"))
    result = run("preview", made / "cyl.glb", "-o", made / "none.html")
    assert result.exit_code == 2
    assert result.output.strip() == ("Error: -o: needs three.js 0.187.0: run `make setup` "
                                     f"or set {THREE_ENV}")
    assert not (made / "none.html").exists()


def test_standard_output_and_folders_take_the_format(made):
    result = run("preview", made / "cyl.glb", "-o", "-", "--format", "html", "-q")
    assert result.exit_code == 0
    assert result.stdout_bytes.startswith(b"<!DOCTYPE html>")
    folder = made / "pages"
    assert run("preview", made / "cyl.glb", "-o", f"{folder}/", "--format", "html",
               "-q").exit_code == 0
    assert PageFile(folder / "cyl.html").block("s2g-rig") == (made / "convert.glb").read_bytes()
    result = run("preview", made / "cyl.glb", "-o", made / "x.htm")
    assert result.exit_code == 2 and ".html" in result.output


def test_the_page_opens_as_the_still_would(made):
    """--mode, --joint, --clip and --time set where the page opens (the user changes them)."""
    out = made / "joint.html"
    result = run("preview", made / "cyl.glb", "-o", out, "--mode", "weights", "--joint",
                 "joint_1", "--time", "1.5", "--camera", "side", "-q")
    assert result.exit_code == 0, result.output
    data = PageFile(out).data
    assert data["mode"] == "weights" and data["modes"] == ["shaded", "wireframe", "weights",
                                                             "skeleton"]
    assert data["joints"][data["joint"]] == "joint_1"
    assert data["time"] == 1.5 and data["clip"] == 0
    assert np.allclose(data["clips"][0]["camera"]["forward"], [-1, 0, 0])
