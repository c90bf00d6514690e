"""What an input names beside itself: the names it may use, and reading those files confined to
the input's folder by real path, regular files only (writing is :mod:`skin2gltf.io.atomic`)."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

from ..errors import Skin2GltfError

__all__ = ["ALLOW_OUTSIDE", "MAX_NAME_BYTES", "InputFileError", "confined_path", "input_folder",
           "not_regular", "read_confined", "relative_name_problem"]

#: The longest file name (in UTF-8 bytes) an input may refer to.
MAX_NAME_BYTES = 1024


def relative_name_problem(name: str) -> str | None:
    """What is wrong with ``name`` as a file an input refers to beside itself, or None.

    A name must be valid Unicode, free of NUL and other control characters, at most
    :data:`MAX_NAME_BYTES` long, relative (no ``/``, ``\\``, drive or scheme in front) and
    must not climb out with ``..``; ``\\`` counts as a separator. This is checked before the
    file system sees the name, so that no reader can be made to raise anything but
    :class:`Skin2GltfError` or to read outside the input's folder.
    """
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


# Reading what an input names: confined to the input's folder by real path, regular files only.


class InputFileError(Skin2GltfError):
    """A file an input names cannot be read; the message is the reason only (``"is a FIFO,
    not a regular file"``), for the caller to put after the name and where it is named.
    ``strerror`` is the system's reason when opening or reading failed (then the message is
    ``"cannot read: <strerror>"``), else None."""

    def __init__(self, reason: str, strerror: str | None = None) -> None:
        super().__init__(reason)
        self.strerror = strerror


def _os_error(e: OSError) -> InputFileError:
    why = e.strerror or str(e)
    return InputFileError(f"cannot read: {why}", why)


#: What a file is when it is not a regular file, by ``stat`` type test.
_NOT_REGULAR = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)

#: How ``--allow-outside`` is named in messages.
ALLOW_OUTSIDE = "--allow-outside"


def input_folder(path: str | os.PathLike) -> Path:
    """The folder an input's named files must stay in: the folder the input lies in (as the
    user named it, so an input that is itself a symbolic link counts where the link is),
    with every symbolic link in it resolved."""
    return Path(os.path.realpath(os.path.dirname(os.path.abspath(os.fspath(path)))))


def not_regular(mode: int) -> str | None:
    """What a file of ``mode`` is (``"a FIFO (named pipe)"``) when it is not a regular file,
    else None."""
    for test, what in _NOT_REGULAR:
        if test(mode):
            return what
    return None if stat.S_ISREG(mode) else "not a regular file"


def confined_path(path: str | os.PathLike, folder: Path, allow_outside: bool = False) -> Path:
    """The real path (every symbolic link resolved) of ``path``, a file an input names.

    Raises
    ------
    InputFileError
        When the real path is not inside ``folder`` (see :func:`input_folder`), unless
        ``allow_outside``; when it does not exist or is not a regular file (a folder, a FIFO,
        a device or a socket), whatever ``allow_outside``. Nothing is opened.
    """
    real = Path(os.path.realpath(os.fspath(path)))
    if not allow_outside and not real.is_relative_to(folder):
        raise InputFileError("leads outside the input's folder (through a symbolic link); "
                             f"{ALLOW_OUTSIDE} reads it")
    try:
        st = os.stat(real)
    except OSError as e:
        raise _os_error(e) from None
    what = not_regular(st.st_mode)
    if what is not None:
        raise InputFileError(f"is {what}, not a regular file")
    return real


def read_confined(path: str | os.PathLike, folder: Path, allow_outside: bool = False,
                  limit: int | None = None) -> bytes:
    """The bytes (at most ``limit``) of ``path``, a file an input names, checked by
    :func:`confined_path` first.

    The file is opened without blocking and without following a final symbolic link, and
    checked again on the open descriptor, so that a file swapped for a FIFO or a link after
    the check is refused too: reading never blocks on a pipe or a device.
    """
    real = confined_path(path, folder, allow_outside)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
    flags |= getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(real, flags)
    except OSError as e:
        raise _os_error(e) from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(fd)
        what = not_regular(st.st_mode)
        if what is not None:
            raise InputFileError(f"is {what}, not a regular file")
        # Never more than the file holds: read(n) allocates n bytes up front.
        size = st.st_size if limit is None else min(int(limit), st.st_size)
        try:
            return f.read(size)
        except OSError as e:
            raise _os_error(e) from None
