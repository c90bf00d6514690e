"""The blocks of a page that ``preview -o rig.html`` writes, read as a browser reads them and
with nothing of skin2gltf's: the page is windows-1252 text (the WHATWG Encoding Standard's
mapping, a character per byte); a packed block is gzip data in which NUL, CR, '<' and '=' are
written as '=' and the byte plus 64 (docs/preview.md, "The page")."""

from __future__ import annotations

import gzip
import html.parser
import json
import re
from pathlib import Path

import numpy as np

from helpers.paths import ROOT
from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.html_page import THREE_ENV, three_dir

TYPES = {"u8": "<u1", "u16": "<u2", "u32": "<u4", "f32": "<f4"}


def _unescape(text: bytes) -> bytes:
    out = bytearray()
    it = iter(text)
    for b in it:
        out.append((next(it) - 64) & 0xFF if b == ord("=") else b)
    return bytes(out)


class PageFile:
    """A page's scripts by id (their text as bytes), its data (JSON) and its packed blocks."""

    def __init__(self, path: str | Path) -> None:
        self.raw = Path(path).read_bytes()
        self.scripts = {m.group(1).decode(): m.group(2) for m in re.finditer(
            rb'<script[^>]*\bid="([^"]+)"[^>]*>(.*?)</script>', self.raw, re.S)}
        self.data = json.loads(self.scripts["s2g-data"])

    def block(self, name: str) -> bytes:
        """A packed block, inflated (``s2g-rig``, ``s2g-modules``, ``s2g-arrays``)."""
        return gzip.decompress(_unescape(self.scripts[name]))

    def array(self, name: str) -> np.ndarray:
        """A named array of the ``s2g-arrays`` block, as the page's table gives it."""
        offset, length, kind = self.data["arrays"][name]
        return np.frombuffer(self.block("s2g-arrays"), dtype=TYPES[kind], count=length,
                             offset=offset)

    def modules(self) -> list[list[str]]:
        return json.loads(self.block("s2g-modules"))

    def attributes(self) -> list[tuple[str, str, str | None]]:
        """Every ``(tag, attribute, value)`` of the page's markup (packed blocks aside)."""
        found: list[tuple[str, str, str | None]] = []

        class Collect(html.parser.HTMLParser):
            def handle_starttag(self, tag, attrs):
                found.extend((tag, k, v) for k, v in attrs)

        Collect().feed(self.raw.decode("latin-1"))
        return found


def three_installed() -> bool:
    """True when pages can be written: three.js is where skin2gltf looks for it (``make setup``
    puts it in web/node_modules), or else the oracles' copy in tests/js/node_modules is, which
    is then named by $SKIN2GLTF_THREE_DIR for this process and the processes it starts."""
    import os

    for attempt in range(2):
        try:
            three_dir()
            return True
        except Skin2GltfError:
            fallback = ROOT / "tests" / "js" / "node_modules" / "three"
            if attempt or os.environ.get(THREE_ENV) or not fallback.is_dir():
                return False
            os.environ[THREE_ENV] = str(fallback)
    return False


#: Why the page tests skip, when they do.
NO_THREE = (f"three.js is in neither web/node_modules (make setup) nor tests/js/node_modules, "
            f"and {THREE_ENV} does not name it")
