"""skin2gltf's HTML page (`preview RIG -o rig.html`) in headless Chromium, and its pictures.

:func:`run_pages` hands a list of :class:`Page` jobs to ``tests/js/page.mjs`` (puppeteer-core,
one browser for them all) and returns, per page, what it logged, what it asked the network for
and the results of its steps (snapshots are written as PNG files). It runs through the oracles'
machinery (:mod:`helpers.oracles`: the pinned npm packages, the node process), so a broken npm
install fails loudly; what a machine may lack by design (node, npm, Chromium: `make test` installs
them, a bare checkout may not have them) skips the tests, with the reason, via
:data:`needs_browser`.

The pictures are compared as the issue asks: the *silhouette* of an image is every pixel that
differs from the background colour (:data:`skin2gltf.render.BACKGROUND`, which the tests also
read from the still's corners), outside the corner where a still stamps its time.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np
import pytest

from helpers.oracles import OracleError, _run_script

CHROMIUM_NAMES = ("chromium-headless-shell", "chromium", "chromium-browser")
#: A pixel belongs to a silhouette when its RGB differs from the background's by more than this
#: (sum over the channels): above anti-aliasing dust and JPEG-free rounding, below the ground
#: grid's faintest cell.
SILHOUETTE_THRESHOLD = 24


@functools.cache
def chromium() -> str | None:
    """The headless Chromium to drive: ``$SKIN2GLTF_CHROMIUM``, else the first of
    :data:`CHROMIUM_NAMES` on ``PATH`` (Debian's ``chromium-headless-shell`` first)."""
    named = os.environ.get("SKIN2GLTF_CHROMIUM")
    if named:
        return named if Path(named).is_file() else None
    for name in CHROMIUM_NAMES:
        found = shutil.which(name) or shutil.which(name, path="/usr/bin:/usr/lib/chromium")
        if found:
            return found
    return None


def missing() -> str | None:
    """Why the browser tests cannot run here (None when they can)."""
    for tool in ("node", "npm"):
        if shutil.which(tool) is None:
            return f"`{tool}` is not on PATH (the page tests drive Chromium from Node.js)"
    if chromium() is None:
        return ("no headless Chromium (Debian: chromium-headless-shell, which `make test` "
                "installs; or set SKIN2GLTF_CHROMIUM)")
    return None


needs_browser = pytest.mark.skipif(missing() is not None, reason=str(missing()))


@dataclass
class Page:
    """One page to open: ``file`` (an .html), viewport ``size`` (W, H), the ``steps`` to run
    (see tests/js/page.mjs), the files besides itself it may read (``allow``; a folder ends in
    ``/``) and a ``query`` string to open it with."""

    file: Path
    size: tuple[int, int] = (320, 240)
    steps: list[dict[str, Any]] = field(default_factory=list)
    allow: Sequence[Path | str] = ()
    query: str = ""

    def named(self, report: dict[str, Any]) -> dict[str, Any]:
        """The results of the steps that have a ``name``, by name (after checking that the
        page loaded and no step failed)."""
        assert report["ready"] is True and not report.get("error"), complaints(report)
        return {s["name"]: r for s, r in zip(self.steps, report["results"], strict=False)
                if "name" in s}


def run_pages(pages: Sequence[Page], flags: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Open every page in one headless Chromium, run its steps; one report dict per page.

    Each report: ``ready`` (True, or why not), ``console`` (``{type, text, url}``), ``pageErrors``,
    ``requests`` (every URL asked for), ``forbidden`` (those neither the page itself, data:,
    blob: nor allowed), ``results`` (one per step) and ``error`` (the step that failed) when one
    did. ``flags``: more Chromium switches. Raises :class:`~helpers.oracles.OracleError` when the
    driver itself fails or the browser has no WebGL2.
    """
    job = {"chromium": chromium(), "flags": list(flags), "pages": [
        {"file": str(p.file), "size": list(p.size), "steps": p.steps, "query": p.query,
         "allow": [str(a) if str(a).endswith("/") else str(Path(a).resolve()) for a in p.allow]}
        for p in pages]}
    with tempfile.TemporaryDirectory(prefix="skin2gltf-page-") as tmp:
        path = Path(tmp) / "job.json"
        path.write_text(json.dumps(job), encoding="utf-8")
        report = json.loads(_run_script("page.mjs", [str(path)]))
    if not report["webgl2"]:
        raise OracleError(f"{report['version']} offers no WebGL2 (SwiftShader switches?)")
    return report["pages"]


def files_read(report: dict[str, Any]) -> list[str]:
    """The URLs a page asked for other than data: and blob: ones (its own, in memory)."""
    return sorted(u for u in report["requests"] if not u.startswith(("data:", "blob:")))


def complaints(report: dict[str, Any]) -> list[str]:
    """Everything wrong with a page's load: not ready, a failed step, console errors and
    warnings, page errors, forbidden requests (one line each; empty when all is well)."""
    out = []
    if report["ready"] is not True:
        out.append(f"not ready: {report['ready']}")
    if report.get("error"):
        out.append(f"step failed: {report['error']}")
    out += [f"console {m['type']}: {m['text']} ({m['url']})" for m in report["console"]
            if m["type"] in ("error", "warning", "warn", "assert", "requestfailed")]
    out += [f"page error: {e}" for e in report["pageErrors"]]
    out += [f"network request: {u}" for u in report["forbidden"]]
    return out


# --- pictures --------------------------------------------------------------------------------

def rgb(path: Path) -> np.ndarray:
    """The image at ``path`` as (H, W, 3) int64 (alpha dropped)."""
    return np.asarray(iio.imread(path))[..., :3].astype(np.int64)


def background_of(still: np.ndarray) -> np.ndarray:
    """The background colour of a still: its four corners' most common colour (RGB)."""
    corners = [tuple(still[y, x]) for y in (0, -1) for x in (0, -1)]
    return np.array(max(set(corners), key=corners.count))


def stamp_mask(shape: tuple[int, ...], cells: int = 1) -> np.ndarray:
    """True outside the top-left corner of each of ``cells`` side-by-side pictures where a still
    stamps ``t = 1.50 s`` (render.py draws it at 2.5 % / 2.2 % of the size, 5 % of the height
    tall): the part of both images compared."""
    h, w = shape[:2]
    keep = np.ones((h, w), dtype=bool)
    cell = w // cells
    for k in range(cells):
        keep[: math.ceil(0.12 * h), k * cell: k * cell + math.ceil(0.45 * cell)] = False
    return keep


def silhouette(img: np.ndarray, background: np.ndarray, cells: int = 1) -> np.ndarray:
    """(H, W) bool: pixels that differ from ``background``, outside :func:`stamp_mask`."""
    differs = np.abs(img - np.asarray(background)).sum(axis=-1) > SILHOUETTE_THRESHOLD
    return differs & stamp_mask(img.shape, cells)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two masks (1.0 for two empty masks)."""
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def compare(snapshot: Path, still: Path, cells: int = 1) -> dict[str, Any]:
    """How the page's snapshot matches our still: ``iou`` of the silhouettes, each one's
    ``mean`` RGB (0-255) over its silhouette, ``colour`` (the largest channel difference of the
    means, as a fraction of 255), ``background`` (the largest channel difference of the
    snapshot's commonest colour from the still's background) and the image ``shapes``.
    ``cells``: side-by-side pictures in the still (``--method a,b``), each stamped."""
    a, b = rgb(snapshot), rgb(still)
    out: dict[str, Any] = {"shapes": (a.shape, b.shape)}
    if a.shape != b.shape:
        return {**out, "iou": 0.0, "colour": 1.0}
    bg = background_of(b)
    colours, counts = np.unique(a.reshape(-1, 3), axis=0, return_counts=True)
    out["background"] = int(np.abs(colours[counts.argmax()] - bg).max())
    sa, sb = silhouette(a, bg, cells), silhouette(b, bg, cells)
    mean_a = a[sa].mean(axis=0) if sa.any() else np.zeros(3)
    mean_b = b[sb].mean(axis=0) if sb.any() else np.zeros(3)
    return {**out, "iou": iou(sa, sb), "mean": (mean_a.round(1).tolist(), mean_b.round(1).tolist()),
            "colour": float(np.abs(mean_a - mean_b).max() / 255.0),
            "pixels": (int(sa.sum()), int(sb.sum()))}


def project(points: np.ndarray, camera: dict[str, Any], size: tuple[int, int]) -> np.ndarray:
    """Pixel (x, y) of world ``points`` (N, 3) through a page's ``camera()`` (position, target,
    up, vertical field of view) on a ``size`` (W, H) view: a pinhole written out here, not the
    renderer's."""
    pos, target, up = (np.asarray(camera[k], dtype=np.float64)
                       for k in ("position", "target", "up"))
    forward = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    d = np.asarray(points, dtype=np.float64) - pos
    depth = d @ forward
    tan_y = math.tan(camera["yfov"] / 2)
    w, h = size
    ndc_x = (d @ right) / (depth * tan_y * w / h)
    ndc_y = (d @ true_up) / (depth * tan_y)
    return np.column_stack([(ndc_x + 1) / 2 * w, (1 - ndc_y) / 2 * h])


def colour_at(img: np.ndarray, xy: np.ndarray, radius: int = 1) -> np.ndarray:
    """Median RGB (N, 3) of the (2 radius + 1)² pixels around each pixel position ``xy``."""
    out = []
    for x, y in np.rint(xy).astype(int):
        patch = img[max(y - radius, 0): y + radius + 1, max(x - radius, 0): x + radius + 1]
        out.append(np.median(patch.reshape(-1, 3), axis=0))
    return np.array(out)
