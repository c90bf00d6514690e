"""Safe output (the writing itself is in :mod:`skin2gltf.io.atomic`) and names inputs refer to."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from ..errors import Skin2GltfError
from .atomic import write_atomic, write_many_atomic

__all__ = ["MAX_NAME_BYTES", "formatted", "relative_name_problem", "write_atomic",
           "write_bytes_atomic", "write_many_atomic", "write_text_atomic"]

#: The longest file name (in UTF-8 bytes) an input may refer to.
MAX_NAME_BYTES = 1024


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    write_atomic(path, lambda f: f.write(data))


def formatted(path: str | os.PathLike, make: Callable[[], str]) -> bytes:
    """``make()`` as UTF-8; a Skin2GltfError from it becomes ``"<path>: cannot write: ..."``."""
    try:
        return make().encode("utf-8")
    except Skin2GltfError as e:
        raise Skin2GltfError(f"{path}: cannot write: {e}") from None


def write_text_atomic(path: str | os.PathLike, make: Callable[[], str]) -> None:
    """Write the text ``make()`` returns to ``path`` atomically (see :func:`formatted`)."""
    write_bytes_atomic(path, formatted(path, make))


def relative_name_problem(name: str) -> str | None:
    """What is wrong with ``name`` as a file an input refers to beside itself, or None.

    A name must be valid Unicode, free of NUL and other control characters, at most
    :data:`MAX_NAME_BYTES` long, relative (no ``/``, ``\\``, drive or scheme in front) and
    must not climb out with ``..``; ``\\`` counts as a separator. This is checked before the
    file system sees the name, so that no reader can be made to raise anything but
    :class:`Skin2GltfError` or to read outside the input's folder.
    """
    import re

    try:
        size = len(name.encode("utf-8"))
    except UnicodeEncodeError:
        return "is not valid Unicode (it holds a lone surrogate)"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "holds a NUL or control character"
    if not name.strip() or size > MAX_NAME_BYTES:
        return "is empty" if not name.strip() else "is too long"
    parts = re.split(r"[/\\]", name)
    if ":" in parts[0] or name.startswith(("/", "\\")) or Path(name).is_absolute():
        return "only relative paths are read"
    if ".." in parts:
        return "leaves the file's folder"
    if all(p in ("", ".") for p in parts):
        return "names a folder, not a file"
    return None
