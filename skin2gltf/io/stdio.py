"""``-`` on the command line: a rig read from standard input, one output file to standard output.

The readers and writers work on paths (a ``.gltf`` names its ``.bin`` beside it, a ``.glb`` is
checked against its length), so standard input is saved into a private temporary folder first,
under the suffix its content shows, and an output for standard output is written there and
copied out once it is complete; a failed command writes nothing.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from ..errors import Skin2GltfError
from .atomic import write_atomic

STDIO = "-"


def is_stdio(path: str | os.PathLike) -> bool:
    """True when ``path`` is ``-``: standard input or output."""
    return os.fspath(path) == STDIO


def sniff_rig_suffix(data: bytes) -> str:
    """``.glb`` or ``.gltf`` from the first bytes of a file (its content, not its name).

    A ``.gltf`` must carry its buffers and images as ``data:`` URIs: on standard input there
    is no folder to find a ``.bin`` in.
    """
    if data[:4] == b"glTF":
        return ".glb"
    head = data.lstrip(b"\xef\xbb\xbf \t\r\n")[:1]
    if head != b"{":
        raise Skin2GltfError(
            "-: standard input is neither a .glb nor a .gltf (a course .obj rig needs its "
            ".skeleton beside it: give its path)"
        )
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return ".gltf"  # the glTF reader reports what is wrong with it
    for kind in ("buffers", "images"):
        items = doc.get(kind) if isinstance(doc, dict) else None
        for i, item in enumerate(items if isinstance(items, list) else []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                raise Skin2GltfError(
                    f"-: /{kind}/{i}/uri: {uri!r} is a separate file; a .gltf on standard "
                    "input must embed its buffers (data: URIs), or give the file's path"
                )
    return ".gltf"


@contextmanager
def stdin_rig_file(stream: BinaryIO) -> Iterator[Path]:
    """A temporary copy of the rig on ``stream`` (a ``.glb`` or embedded ``.gltf``).

    Messages that name the temporary file are rewritten to name ``-`` (their option kept).
    """
    data = stream.read()
    if not data:
        raise Skin2GltfError("-: standard input is empty")
    suffix = sniff_rig_suffix(data)
    with tempfile.TemporaryDirectory(prefix="skin2gltf-stdin-") as folder:
        path = Path(folder) / f"stdin{suffix}"
        path.write_bytes(data)
        try:
            yield path
        except Skin2GltfError as e:
            where = None if e.where is None else e.where.replace(str(path), STDIO)
            raise Skin2GltfError(e.message.replace(str(path), STDIO), option=e.option,
                                 where=where) from None


def _one_of(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} or {items[-1]}"


def output_suffix(path: str | os.PathLike, fmt: str | None, allowed: Sequence[str],
                  default: str | None = None) -> str:
    """The output format (``.glb`` ...) of ``path``: its extension, or ``--format`` for ``-``
    and names without one; ``default`` (when given) for ``-`` and the null device without
    ``--format``. Raises when none says, when they disagree, or for another extension (the
    error's option is ``format`` or ``output``)."""
    from .atomic import is_null_device

    name = os.fspath(path)
    ext = "" if is_stdio(name) else Path(name).suffix.lower()
    given = None if fmt is None else "." + fmt.lower().lstrip(".")
    choices = ", ".join(a.lstrip(".") for a in allowed)
    if given is not None and given not in allowed:
        raise Skin2GltfError(f"{fmt!r} is not one of {choices}", option="format")
    if ext and ext not in allowed:
        raise Skin2GltfError(f"{name} must end in {_one_of(list(allowed))}", option="output")
    if ext:
        if given is not None and given != ext:
            raise Skin2GltfError(f"{fmt} does not match the extension of {name}", option="format")
        return ext
    if given is None and default is not None and (is_stdio(name) or is_null_device(name)):
        return default
    if given is None:
        what = "standard output (-o -)" if is_stdio(name) else f"{name} (no extension)"
        raise Skin2GltfError(f"give --format ({choices}) for {what}", option="output")
    return given


@contextmanager
def output_target(path: str | os.PathLike, suffix: str,
                  stdout: BinaryIO | None = None) -> Iterator[Path]:
    """The path a writer should write for output ``path`` of format ``suffix``.

    A path with that extension is used as it is. For ``-`` (standard output) or a name without
    an extension the writer writes a temporary ``out<suffix>`` which is then copied to
    ``stdout`` or moved (atomically) to ``path`` when the block ends without an error. Such an
    output is one file, so a ``.gltf`` must then embed its buffer.
    """
    name = os.fspath(path)
    if not is_stdio(name) and Path(name).suffix.lower() == suffix:
        yield Path(name)
        return
    with tempfile.TemporaryDirectory(prefix="skin2gltf-out-") as folder:
        tmp = Path(folder) / f"out{suffix}"
        yield tmp
        if is_stdio(name):
            if stdout is None:
                raise Skin2GltfError("-: no standard output to write to")
            with open(tmp, "rb") as f:
                shutil.copyfileobj(f, stdout)
            stdout.flush()
        else:
            write_atomic(name, lambda f: f.write(tmp.read_bytes()))


def needs_one_file(path: str | os.PathLike) -> bool:
    """True when the output goes to ``-`` or a name without extension: a single file."""
    name = os.fspath(path)
    return is_stdio(name) or not Path(name).suffix
