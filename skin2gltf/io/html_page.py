"""The HTML page format: one self-contained, offline file that plays a rig with three.js.

This module knows the page's bytes and nothing of what it shows (that is
:mod:`skin2gltf.page`): where three.js is found, how its ES modules are bundled into the page,
how binary blocks are packed into HTML text, and the writing of the file (and of the rig's
``.glb`` beside it, without embedding).

The page is ``windows-1252`` text, a character per byte, so a binary block costs about its own
size: a block is gzip data (the browser inflates it with ``DecompressionStream``) in which the
four bytes an HTML ``<script>`` cannot hold as they are (NUL, CR, ``<``) and the escape itself
(``=``) are written as ``=`` and the byte plus 64. three.js's modules travel as one such block
(a JSON list of ``[name, source]``, in dependency order), their import specifiers replaced by
``skin2gltf-module:NAME`` tokens that the page swaps for ``blob:`` URLs of the modules before
it. No network request is made: a page without its rig embedded reads ``NAME.glb`` beside it
by a relative URL.
"""

from __future__ import annotations

import gzip
import html
import json
import os
import re
from pathlib import Path

import numpy as np

from ..errors import Skin2GltfError
from .atomic import write_many_atomic

#: The three.js release the page is written for (``web/package.json`` pins it).
THREE_VERSION = "0.187.0"
#: The environment variable naming a three.js package folder (holding ``package.json``).
THREE_ENV = "SKIN2GLTF_THREE_DIR"
#: The page's own module, and the name its imports of three.js use.
PAGE_MODULE = "page.js"
_ESCAPED = re.compile(rb"[\x00\r<=]")
# Import and export statements at the start of a line (not the examples in doc comments).
_IMPORT = re.compile(r"""((?:^|\n)[ \t]*(?:import|export|\})[^'";]*?\bfrom\s*)(['"])([^'"\n]+)\2""")


def three_dir() -> Path:
    """The three.js package folder: ``$SKIN2GLTF_THREE_DIR``, else the project's
    ``web/node_modules/three``; it must hold three.js :data:`THREE_VERSION`."""
    given = os.environ.get(THREE_ENV)
    folder = Path(given) if given else Path(__file__).resolve().parents[2] / "web" / \
        "node_modules" / "three"
    try:
        version = json.loads((folder / "package.json").read_text("utf-8")).get("version")
    except (OSError, ValueError, AttributeError):
        version = None
    if version != THREE_VERSION:
        found = f" ({folder} holds {version})" if version else ""
        raise Skin2GltfError(f"needs three.js {THREE_VERSION}{found}: run `make setup` or set "
                             f"{THREE_ENV}", option="output")
    return folder


def _resolve(specifier: str, importer: str) -> str:
    """The bundled module an import of ``specifier`` from module ``importer`` names."""
    if specifier == "three":
        return "build/three.module.js"
    if specifier.startswith("three/addons/"):
        return "examples/jsm/" + specifier[len("three/addons/"):]
    if specifier.startswith("."):
        base = importer.rsplit("/", 1)[0] if "/" in importer else ""
        return os.path.normpath(os.path.join(base, specifier)).replace(os.sep, "/")
    raise Skin2GltfError(f"{importer}: cannot bundle an import of {specifier!r}")


def bundle(page_source: str, three: Path) -> list[tuple[str, str]]:
    """The page's module and every three.js module it reaches, ``[name, source]`` with each
    module after those it imports (the page's last), specifiers replaced by tokens."""
    order: list[tuple[str, str]] = []
    seen: set[str] = set()

    def visit(name: str, source: str) -> None:
        seen.add(name)
        deps: list[str] = []

        def token(m: re.Match[str]) -> str:
            dep = _resolve(m.group(3), name)
            deps.append(dep)
            return f'{m.group(1)}"skin2gltf-module:{dep}"'

        rewritten = _IMPORT.sub(token, source)
        for dep in deps:
            if dep not in seen:
                try:
                    text = (three / dep).read_text("utf-8")
                except OSError as e:
                    raise Skin2GltfError(f"{dep}: cannot read three.js's module: "
                                         f"{e.strerror or e}", where=str(three)) from None
                visit(dep, text)
        order.append((name, rewritten))

    visit(PAGE_MODULE, page_source)
    return order


class ArrayBlock:
    """The page's binary block: numpy arrays laid end to end, little-endian, each 4-byte
    aligned, named in a table (name -> [byte offset, element count, type]) that the page's
    data carries and its module reads the arrays through."""

    TYPES = {np.uint8: "u8", np.uint16: "u16", np.uint32: "u32", np.float32: "f32"}

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.table: dict[str, list] = {}

    def add(self, name: str, a: np.ndarray) -> str:
        a = np.ascontiguousarray(a)
        data = a.astype(a.dtype.newbyteorder("<")).tobytes()
        self.table[name] = [self.size, int(a.size), self.TYPES[a.dtype.type]]
        pad = -len(data) % 4
        self.parts.append(data + b"\0" * pad)
        self.size += len(data) + pad
        return name

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def pack(data: bytes) -> bytes:
    """``data`` as a block of the page: gzip, then NUL, CR, ``<`` and ``=`` escaped."""
    packed = gzip.compress(data, compresslevel=9, mtime=0)
    return _ESCAPED.sub(lambda m: b"=" + bytes([(m.group()[0] + 64) & 0xFF]), packed)


def _template(name: str) -> str:
    """A file of the page's template (``skin2gltf/web``, package data)."""
    return (Path(__file__).resolve().parents[1] / "web" / name).read_text("utf-8")


def page_bytes(title: str, data: dict, arrays: bytes, glb: bytes | None,
               glb_name: str = "") -> bytes:
    """The page: ``data`` (JSON) for the page's module, ``arrays`` (the binary block ``data``
    points into), the rig's ``glb`` embedded, or with ``glb`` None read from ``glb_name``."""
    three = three_dir()
    modules = json.dumps(bundle(_template(PAGE_MODULE), three), ensure_ascii=False)
    text = json.dumps(data, ensure_ascii=True, separators=(",", ":"), allow_nan=False)
    fields = {
        b"@TITLE@": html.escape(title).encode("ascii", "xmlcharrefreplace"),
        b"@DATA@": text.replace("<", "\\u003c").encode("ascii"),
        b"@MODULES@": pack(modules.encode("utf-8")),
        b"@ARRAYS@": pack(arrays),
        b"@RIG_SRC@": html.escape(glb_name).encode("ascii", "xmlcharrefreplace"),
        b"@RIG@": pack(glb) if glb is not None else b"",
    }
    page = _template("page.html").encode("ascii")
    return re.sub(rb"@[A-Z_]+@", lambda m: fields[m.group()], page)


def write_page(path: Path, title: str, data: dict, arrays: bytes, glb: bytes,
               embed: bool = True) -> list[Path]:
    """Write the page to ``path`` (and without ``embed`` the rig to ``<stem>.glb`` beside it,
    the two replaced together). Returns the paths written."""
    path = Path(path)
    if embed:
        page = page_bytes(title, data, arrays, glb)
        write_many_atomic([(path, lambda f: f.write(page))])
        return [path]
    beside = path.with_suffix(".glb")
    page = page_bytes(title, data, arrays, None, beside.name)
    write_many_atomic([(beside, lambda f: f.write(glb)), (path, lambda f: f.write(page))])
    return [beside, path]


def index_bytes(entries: list[tuple[str, str, str]]) -> bytes:
    """An index page (UTF-8): for each ``(name, page, thumbnail)`` (relative URLs) the
    thumbnail, linking to the page, and the name."""
    q = html.escape
    cells = "\n".join(
        f'<a href="{q(_url(page))}"><img src="{q(_url(thumb))}" alt="" width="240" '
        f'height="180"><span>{q(name)}</span></a>' for name, page, thumb in entries)
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="generator" content="skin2gltf">\n<title>rigs</title>\n<style>\n'
        "body { margin: 16px; font: 13px system-ui, sans-serif; background: #eceef2; }\n"
        "main { display: flex; flex-wrap: wrap; gap: 12px; }\n"
        "a { display: flex; flex-direction: column; color: #1e222a; text-decoration: none; }\n"
        "</style>\n</head>\n<body>\n<main>\n" + cells + "\n</main>\n</body>\n</html>\n"
    ).encode("utf-8")


def _url(path: str) -> str:
    """A relative path as a URL (each part percent-encoded)."""
    from urllib.parse import quote

    return "/".join(quote(part) for part in path.split("/"))


def write_index_page(path: Path, entries: list[tuple[str, str, str]]) -> None:
    """Write :func:`index_bytes` of ``entries`` to ``path``."""
    data = index_bytes(entries)
    write_many_atomic([(Path(path), lambda f: f.write(data))])
