"""Safe output: write to a temporary file in the target folder, then rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import BinaryIO

from ..errors import Skin2GltfError

#: The longest file name (in UTF-8 bytes) an input may refer to.
MAX_NAME_BYTES = 1024


def _temp_for(path: Path) -> tuple[int, str]:
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent or ".")
    except OSError as e:
        raise Skin2GltfError(f"{path}: cannot write: {e.strerror or e}") from None
    # mkstemp makes the file private; give the result the mode a plain open() would.
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    return fd, tmp


def write_atomic(path: str | os.PathLike, fill: Callable[[BinaryIO], None]) -> None:
    """Create ``path`` by calling ``fill(file)`` on a temporary file, then renaming it.

    On any error the temporary file is removed and ``path`` is left as it was, so a failed
    command never leaves half an output file.
    """
    write_many_atomic([(Path(path), fill)])


def write_many_atomic(items: Sequence[tuple[Path, Callable[[BinaryIO], None]]]) -> None:
    """Write several files (e.g. a ``.gltf`` and its ``.bin``) so that none is half written.

    All are filled as temporaries first and renamed only when every one succeeded. Files
    they replace are kept aside until then, so that if a later rename fails the earlier
    ones are undone: the folder holds either all the new files or all the old ones.
    """
    temps: list[tuple[str, Path]] = []
    moved: list[tuple[Path, str | None]] = []  # (target, where its old file was put aside)
    current = Path(items[0][0]) if items else Path(".")
    try:
        for path, fill in items:
            current = Path(path)
            fd, tmp = _temp_for(current)
            temps.append((tmp, current))
            with os.fdopen(fd, "wb") as f:
                fill(f)
        for tmp, path in temps:
            current = path
            backup = None
            if len(temps) > 1 and path.exists():
                backup = f"{tmp}.old"
                os.replace(path, backup)
            moved.append((path, backup))
            os.replace(tmp, path)
        for _, backup in moved:
            if backup is not None:
                os.unlink(backup)
        temps, moved = [], []
    except OSError as e:
        for path, backup in reversed(moved):  # undo the renames that went through
            try:
                if backup is not None:
                    os.replace(backup, path)
                elif path.exists():
                    os.unlink(path)
            except OSError:
                pass
        raise Skin2GltfError(f"{current}: cannot write: {e.strerror or e}") from None
    finally:
        for tmp, _ in temps:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass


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
