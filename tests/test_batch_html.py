"""``batch SRC DST --html``: a page and a thumbnail per rig, an index linking them all, and the
plan keeps them up to date like the rigs themselves."""

from __future__ import annotations

import html.parser
import re

import pytest
from helpers.command import run
from helpers.page import NO_THREE, PageFile, three_installed

pytestmark = pytest.mark.skipif(not three_installed(), reason=NO_THREE)


def _links(index):
    found = []

    class Collect(html.parser.HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.extend((tag, v) for k, v in attrs if k in ("href", "src"))

    Collect().feed(index.read_text("utf-8"))
    return found


def _summary(result):
    return re.search(r"batch: .*", result.output).group()


def test_batch_html_pages_thumbnails_and_index(tmp_path, monkeypatch):
    src, dst = tmp_path / "src", tmp_path / "dst"
    (src / "sub").mkdir(parents=True)
    assert run("cylinder", "-o", src / "arm.glb", "-q").exit_code == 0
    assert run("cylinder", "-o", src / "sub" / "leg two.glb", "--weights", "rigid",
               "-q").exit_code == 0
    result = run("batch", src, dst, "--html", "-r")
    assert result.exit_code == 0, result.output
    assert _summary(result) == "batch: 2 rigs converted, 0 up to date, 0 failed (of 2)"
    assert f"wrote {dst / 'index.html'} (2 rigs)" in result.output
    links = _links(dst / "index.html")
    assert links == [("a", "arm.html"), ("img", "arm.png"), ("a", "sub/leg%20two.html"),
                     ("img", "sub/leg%20two.png")]
    for name in ("arm", "sub/leg two"):
        assert (dst / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        page = PageFile(dst / f"{name}.html")
        assert page.block("s2g-rig") == (dst / f"{name}.glb").read_bytes()

    again = run("batch", src, dst, "--html", "-r")
    assert _summary(again) == "batch: 0 rigs converted, 2 up to date, 0 failed (of 2)"
    (dst / "arm.html").unlink()
    again = run("batch", src, dst, "--html", "-r")
    assert _summary(again) == "batch: 1 rig converted, 1 up to date, 0 failed (of 2)"
    assert (dst / "arm.html").is_file()
    plain = run("batch", src, dst, "-r")  # the rigs alone are up to date too
    assert _summary(plain) == "batch: 0 rigs converted, 2 up to date, 0 failed (of 2)"
    assert "index.html" not in plain.output
    monkeypatch.setattr("skin2gltf.batch.page_hash", lambda: "another page template")
    again = run("batch", src, dst, "--html", "-r")
    assert _summary(again) == "batch: 2 rigs converted, 0 up to date, 0 failed (of 2)"


def test_a_run_with_html_after_one_without_makes_the_pages(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    assert run("cylinder", "-o", src / "arm.glb", "-q").exit_code == 0
    assert run("batch", src, dst).exit_code == 0
    assert not (dst / "arm.html").exists()
    result = run("batch", src, dst, "--html")
    assert _summary(result) == "batch: 1 rig converted, 0 up to date, 0 failed (of 1)"
    assert (dst / "arm.html").is_file() and (dst / "arm.png").is_file()
    assert _links(dst / "index.html") == [("a", "arm.html"), ("img", "arm.png")]


def test_without_three_js_no_rig_is_converted(tmp_path, monkeypatch):
    from skin2gltf.io.html_page import THREE_ENV

    src = tmp_path / "src"
    src.mkdir()
    assert run("cylinder", "-o", src / "arm.glb", "-q").exit_code == 0
    monkeypatch.setenv(THREE_ENV, str(tmp_path / "nowhere"))
    result = run("batch", src, tmp_path / "dst", "--html")
    assert result.exit_code == 2
    assert result.output.strip() == ("Error: --html: needs three.js 0.187.0: run `make setup` "
                                     f"or set {THREE_ENV}")
    assert not (tmp_path / "dst" / "arm.glb").exists()
