"""Line-reading helpers shared by the course formats (obj_sk, skeleton, animations).

Files are UTF-8 (a byte-order mark is tolerated) with LF, CRLF or CR line ends; every error is a
:class:`~skin2gltf.errors.Skin2GltfError` reading ``<path>:<line>: <what is wrong>``.
"""

from __future__ import annotations

import codecs
import math
import os
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..errors import Skin2GltfError
from ..limits import MAX_MAGNITUDE

# A value read as unit length (a quaternion, a normal, a weight sum) is left untouched when it
# is within rounding noise of 1, so that writing and reading back gives the identical bits.
UNIT_TOLERANCE = 8.0 * float(np.finfo(np.float64).eps)


def read_text(path: str | os.PathLike) -> str:
    """The UTF-8 text of ``path``.

    Raises
    ------
    Skin2GltfError
        ``"<path>: cannot read: <strerror>"`` when the file cannot be opened or read, and
        ``"<path>:<line>: not UTF-8 text ..."`` naming the line of the first bad byte.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise Skin2GltfError(f"{path}: cannot read: {e.strerror or e}") from None
    return decode_text(data, path)


def decode_text(data: bytes, path: str | os.PathLike) -> str:
    """``data``, the bytes of ``path``, as UTF-8 text (see :func:`read_text`)."""
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8) :]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise Skin2GltfError(
            f"{path}:{line}: not UTF-8 text (byte 0x{data[e.start]:02x})"
        ) from None


def lf_text(text: str) -> str:
    """``text`` with lone CR line ends (classic Mac OS files) made LF; CRLF is kept.

    trimesh and Blender read such files line by line; without this the whole file would be
    one line, refused with a message about its first statement.
    """
    if "\r" not in text:
        return text
    return re.sub("\r(?!\n)", "\n", text)


def split_lines(text: str) -> list[str]:
    """The lines of ``text`` without their LF, CRLF or lone CR ends (:func:`lf_text`).

    Only these end a line (unlike :meth:`str.splitlines`, which would also split on form
    feeds and Unicode separators and so shift the line numbers in messages).
    """
    lines = lf_text(text).split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [s[:-1] if s.endswith("\r") else s for s in lines]


def end_line(lines: list[str]) -> int:
    """The line number used for errors found at the end of the file (at least 1)."""
    return max(len(lines), 1)


def data_lines(lines: list[str]) -> Iterator[tuple[int, list[str], str | None]]:
    """``(line_number, fields, comment)`` of every line that is not blank or a comment.

    ``comment`` is the text after the first ``#`` of the line (None without one); ``fields`` are
    the whitespace-separated words before it. Line numbers start at 1.
    """
    for number, line in enumerate(lines, start=1):
        data, hash_, comment = line.partition("#")
        fields = data.split()
        if fields:
            yield number, fields, (comment if hash_ else None)


def field_lines(lines: list[str], source_name: str,
                names: Sequence[str]) -> Iterator[tuple[str, list[str], str | None]]:
    """``("<source_name>:<line>", fields, comment)`` of every data line (:func:`data_lines`),
    each of which must have one field per name of ``names``."""
    for number, fields, comment in data_lines(lines):
        where = f"{source_name}:{number}"
        if len(fields) != len(names):
            raise Skin2GltfError(f"{where}: expected {len(names)} fields '{' '.join(names)}', "
                                 f"found {len(fields)}")
        yield where, fields, comment


def parse_float(token: str, where: str, what: str) -> float:
    """The finite float written as ``token``; ``where`` is ``"<path>:<line>"``.

    Raises ``Skin2GltfError`` for a non-number, for NaN or infinity, and for a value beyond
    ±:data:`~skin2gltf.limits.MAX_MAGNITUDE` (1e12), so that sums and products of what the
    course files hold stay finite.
    """
    try:
        if "_" in token:  # float() accepts "1_000"; no file format does.
            raise ValueError(token)
        value = float(token)
    except ValueError:
        raise Skin2GltfError(f"{where}: {what}: {_shown(token)} is not a number") from None
    if not math.isfinite(value):
        raise Skin2GltfError(f"{where}: {what}: {_shown(token)} is not a finite number")
    if abs(value) > MAX_MAGNITUDE:
        raise Skin2GltfError(f"{where}: {what}: {_shown(token)} is beyond ±{MAX_MAGNITUDE:g}, "
                             "the bound on coordinates, scales and weights")
    return value


def _shown(token: str) -> str:
    return repr(token) if len(token) <= 40 else f"{token[:20]!r}...({len(token)} characters)"


def parse_floats(tokens: Sequence[str], where: str, names: Sequence[str]) -> list[float]:
    """:func:`parse_float` of each token, ``names[i]`` naming token ``i`` in messages."""
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        values = None
    # The fast path above is checked as a whole; only a bad line pays for the diagnosis.
    if (values is None or not all(abs(v) <= MAX_MAGNITUDE for v in values)
            or "_" in "".join(tokens)):
        return [parse_float(t, where, n) for t, n in zip(tokens, names, strict=True)]
    return values


def parse_int(token: str, where: str, what: str) -> int:
    """The integer written as ``token`` (ASCII decimal digits, optional sign)."""
    try:
        value = int(token)
    except ValueError:
        value = None
    # int() also takes "1_000" and non-ASCII digits; no file format does.
    if value is None or "_" in token or not token.isascii():
        raise Skin2GltfError(f"{where}: {what}: {_shown(token)} is not an integer")
    return value


def unit(values: list[float], zero_message: str) -> list[float]:
    """``values`` scaled to unit length (left as they are when already unit to rounding).

    Scaled by the largest component first so that neither tiny nor huge values under- or
    overflow; a zero vector raises ``Skin2GltfError(zero_message)``.
    """
    m = max(abs(c) for c in values)
    if m == 0.0:
        raise Skin2GltfError(zero_message)
    r = math.sqrt(math.fsum((c / m) ** 2 for c in values))
    if abs(m * r - 1.0) > UNIT_TOLERANCE:
        return [c / m / r for c in values]
    return values


def parse_quaternion(tokens: list[str], where: str) -> list[float]:
    """A unit xyzw quaternion from four number tokens; rejects a zero quaternion."""
    q = parse_floats(tokens, where, ("qx", "qy", "qz", "qw"))
    return unit(q, f"{where}: zero-length quaternion {' '.join(tokens)}")


def format_float(x: float) -> str:
    """The shortest text that reads back as exactly ``x``."""
    return repr(float(x))


def check_finite(values: ArrayLike, what: str) -> None:
    """Raise ``Skin2GltfError`` when any of ``values`` is NaN or infinite."""
    if not np.all(np.isfinite(np.asarray(values, dtype=np.float64))):
        raise Skin2GltfError(f"{what}: NaN or infinity cannot be written")
