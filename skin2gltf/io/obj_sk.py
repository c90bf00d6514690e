"""Wavefront OBJ with the course's ``sk`` skinning extension.

Read: ``v``, ``vt``, ``vn`` and ``f`` (triangles and polygons, fan-triangulated; corners
``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``; negative indices count back from the last element
defined so far). ``mtllib`` names material libraries and ``usemtl`` the material of the
faces that follow (read by :mod:`skin2gltf.io.mtl`). Every other keyword (``o``, ``g``,
``s`` ...) is ignored. ``sk`` lines, one per ``v`` line and in the same order, list
``joint weight`` pairs (six in the course files, any number accepted): zero-weight pairs
are dropped, a joint that appears twice has its weights added, and the weights are
renormalised to sum 1.

glTF gives a vertex one position, one uv and one normal, so every distinct ``(v, vt, vn)``
triple used by a face becomes one output vertex, ordered by ``v`` line (the copies of one
``v`` in order of first use); ``v`` lines no face uses are dropped. A split vertex takes the
``sk`` weights of its ``v``. Texture coordinates are turned to glTF's convention
(``v_gltf = 1 - v_obj``) and normals are normalised.

The API is the format's four functions, as for every course format: :func:`parse_obj` and
:func:`format_obj` on text, :func:`read_obj` and :func:`write_obj` on files (those two for
scripts and tests; the tool reads and writes a rig's files together,
:mod:`skin2gltf.io.course`).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .. import words
from ..dtypes import F64, I64
from ..errors import Skin2GltfError
from ..limits import MAX_MAGNITUDE
from ..rig import Mesh
from .atomic import write_text_atomic
from .text import (
    UNIT_TOLERANCE,
    check_finite,
    data_lines,
    format_float,
    lf_text,
    parse_float,
    parse_floats,
    parse_int,
    read_text,
    split_lines,
    unit,
)

V_NAMES = {
    3: ("v: x", "v: y", "v: z"),
    4: ("v: x", "v: y", "v: z", "v: w"),
    6: ("v: x", "v: y", "v: z", "v: r", "v: g", "v: b"),
}

#: ``joint weight`` pairs per ``sk`` line in the course files; the writer pads to this many.
SK_PAIRS = 6


@dataclass
class ObjData:
    """The triangles, attributes and skinning weights read from an OBJ file.

    Attributes
    ----------
    positions : (V, 3) float64, one row per output (split) vertex.
    faces : (T, 3) int64 indices into the V vertices, in the file's winding.
    normals : (V, 3) float64 unit normals, or None when the faces give no ``vn``.
    uvs : (V, 2) float64 texture coordinates in glTF's convention (v down), or None.
    joints : (V, K) int64 joint indices of the ``sk`` lines, or None without ``sk`` lines.
        K is the largest number of non-zero weights of any vertex; unused slots are 0.
    weights : (V, K) float64, each row summing to 1, unused slots 0; or None.
    notes : what was repaired or noticed while reading (for ``inspect``).
    face_materials : (T,) int64 index into ``material_names`` of each face's ``usemtl``
        (-1 before any ``usemtl``).
    material_names : the names given to ``usemtl``, in order of first use.
    mtllibs : ``(line, file name)`` of each ``mtllib``, as written.
    """

    positions: F64
    faces: I64
    normals: F64 | None = None
    uvs: F64 | None = None
    joints: I64 | None = None
    weights: F64 | None = None
    notes: list[str] = field(default_factory=list)
    face_materials: I64 | None = None
    material_names: list[str] = field(default_factory=list)
    mtllibs: list[tuple[int, str]] = field(default_factory=list)


def _index(token: str, count: int, where: str, what: str, keyword: str) -> int:
    """0-based index of an OBJ face index ``token`` (1-based, or negative = relative)."""
    try:
        i = int(token)
    except ValueError:
        i = None
    if i is None or "_" in token or not token.isascii():
        parse_int(token, where, f"f: {what} index")  # raises with the message
    if i == 0:
        raise Skin2GltfError(f"{where}: f: {what} index 0 is not valid (indices start at 1)")
    r = i - 1 if i > 0 else count + i
    if not 0 <= r < count:
        raise Skin2GltfError(
            f"{where}: f: {what} index {i} is out of range "
            f"({words.count(count, keyword + ' line')} so far)"
        )
    return r


def _corner_form(has_vt: bool, has_vn: bool) -> str:
    return {(False, False): "v", (True, False): "v/vt", (False, True): "v//vn"}.get(
        (has_vt, has_vn), "v/vt/vn"
    )


def _parse_sk(
    fields: list[str], where: str, joint_count: int | None
) -> tuple[list[tuple[int, float]], bool]:
    """The non-zero ``(joint, weight)`` pairs of an ``sk`` line, merged and summing to 1.

    The flag tells whether the weights had to be renormalised.
    """
    if not fields:
        raise Skin2GltfError(f"{where}: sk: no 'joint weight' pairs")
    if len(fields) % 2:
        raise Skin2GltfError(
            f"{where}: sk: expected 'joint weight' pairs, found {words.count(len(fields), 'field')}"
        )
    try:
        js = [int(t) for t in fields[0::2]]
        ws = [float(t) for t in fields[1::2]]
    except ValueError:
        js = ws = []
    joined = " ".join(fields)
    if (not js or "_" in joined or not joined.isascii()
            or not all(abs(w) <= MAX_MAGNITUDE for w in ws)):
        js = [parse_int(t, where, "sk: joint") for t in fields[0::2]]
        ws = [
            parse_float(fields[k + 1], where, f"sk: weight of joint {fields[k]}")
            for k in range(0, len(fields), 2)
        ]
    merged: dict[int, float] = {}
    for k, (j, w) in enumerate(zip(js, ws, strict=True)):
        if w < 0.0:
            raise Skin2GltfError(
                f"{where}: sk: weight {fields[2 * k + 1]} of joint {j} is negative"
            )
        if w == 0.0:
            continue  # padding: its joint is never used
        if j < 0 or (joint_count is not None and j >= joint_count):
            limit = f"0..{joint_count - 1}" if joint_count is not None else "0 or more"
            raise Skin2GltfError(f"{where}: sk: joint {j} is out of range {limit}")
        merged[j] = merged.get(j, 0.0) + w
    total = math.fsum(merged.values())
    if total == 0.0:
        raise Skin2GltfError(f"{where}: sk: the weights sum to 0")
    if abs(total - 1.0) > UNIT_TOLERANCE:
        return [(j, w / total) for j, w in merged.items()], True
    return list(merged.items()), False


# ---- the line-by-line reader ---------------------------------------------------------------


class _LineReader:
    """What the lines read so far define (vertices, corners, the corner form, materials),
    with :meth:`line` reading one more: every check of the format, in file order."""

    def __init__(self, source_name: str, joint_count: int | None) -> None:
        self.source_name, self.joint_count = source_name, joint_count
        self.vs: list[list[float] | None] = []
        self.vts: list[list[float] | None] = []
        self.vns: list[list[float] | None] = []
        self.sks: list[list[tuple[int, float]]] = []
        self.sk_lines: list[int] = []
        self.renormalised = 0
        self.corner_ids: dict[tuple[int, int, int], int] = {}
        self.tris: list[tuple[int, int, int]] = []
        self.form: tuple[bool, bool] | None = None
        self.form_line = 0
        self.polygons = 0
        self.material = -1
        self.material_ids: dict[str, int] = {}
        self.face_mats: list[int] = []
        self.mtllibs: list[tuple[int, str]] = []

    def line(self, number: int, fields: list[str]) -> None:
        """Read line ``number`` (1-based), whose words are ``fields``."""
        where = f"{self.source_name}:{number}"
        keyword, args = fields[0], fields[1:]
        if keyword == "usemtl":
            if not args:
                raise Skin2GltfError(f"{where}: usemtl: no material name")
            name = " ".join(args)
            self.material = self.material_ids.setdefault(name, len(self.material_ids))
        elif keyword == "mtllib":
            if not args:
                raise Skin2GltfError(f"{where}: mtllib: no file name")
            self.mtllibs.append((number, " ".join(args)))
        elif keyword == "v":
            if len(args) not in (3, 4, 6):
                raise Skin2GltfError(
                    f"{where}: v: expected 3 coordinates 'x y z' (or 'x y z w', 'x y z r g b'), "
                    f"found {words.count(len(args), 'field')}"
                )
            self.vs.append(parse_floats(args, where, V_NAMES[len(args)])[:3])
        elif keyword == "vt":
            if not 1 <= len(args) <= 3:
                raise Skin2GltfError(
                    f"{where}: vt: expected 'u v' (or 'u', 'u v w'), found "
                    f"{words.count(len(args), 'field')}"
                )
            uvw = parse_floats(args, where, ("vt: u", "vt: v", "vt: w")[: len(args)])
            self.vts.append([uvw[0], uvw[1] if len(uvw) > 1 else 0.0])
        elif keyword == "vn":
            if len(args) != 3:
                raise Skin2GltfError(
                    f"{where}: vn: expected 3 components 'x y z', found "
                    f"{words.count(len(args), 'field')}"
                )
            n = parse_floats(args, where, ("vn: x", "vn: y", "vn: z"))
            self.vns.append(unit(n, f"{where}: vn: zero-length normal"))
        elif keyword == "sk":
            pairs, changed = _parse_sk(args, where, self.joint_count)
            self.renormalised += changed
            self.sks.append(pairs)
            self.sk_lines.append(number)
        elif keyword == "f":
            self._face(number, where, args)

    def _face(self, number: int, where: str, args: list[str]) -> None:
        if len(args) < 3:
            raise Skin2GltfError(f"{where}: f: a face needs at least 3 corners, found {len(args)}")
        ids = []
        for token in args:
            parts = token.split("/")
            n_parts = len(parts)
            if n_parts > 3 or parts[0] == "" or parts[-1] == "":
                raise Skin2GltfError(
                    f"{where}: f: corner {token!r} is not v, v/vt, v//vn or v/vt/vn"
                )
            vi = _index(parts[0], len(self.vs), where, "vertex", "v")
            has_vt = n_parts > 1 and parts[1] != ""
            has_vn = n_parts == 3
            ti = _index(parts[1], len(self.vts), where, "texture", "vt") if has_vt else -1
            ni = _index(parts[2], len(self.vns), where, "normal", "vn") if has_vn else -1
            if self.form is None:
                self.form, self.form_line = (has_vt, has_vn), number
            elif self.form[0] != has_vt or self.form[1] != has_vn:
                raise Skin2GltfError(
                    f"{where}: f: corner {token!r} is {_corner_form(has_vt, has_vn)} but "
                    f"the faces before it (from line {self.form_line}) are "
                    f"{_corner_form(*self.form)}; glTF needs the same attributes on every vertex"
                )
            ids.append(self.corner_ids.setdefault((vi, ti, ni), len(self.corner_ids)))
        self.polygons += len(ids) > 3
        self.tris.extend((ids[0], ids[k], ids[k + 1]) for k in range(1, len(ids) - 1))
        self.face_mats.extend([self.material] * (len(ids) - 2))

    def finish(self, line_count: int) -> ObjData:
        """The data of a whole file of ``line_count`` lines, once every line is read."""
        _end_checks(self.source_name, line_count, bool(self.tris), len(self.vs),
                    self.sk_lines)
        keys = np.array(list(self.corner_ids), dtype=np.int64).reshape(-1, 3)
        joints = weights = None
        if self.sks:
            k = max(len(p) for p in self.sks)
            joints = np.zeros((len(self.vs), k), dtype=np.int64)
            weights = np.zeros((len(self.vs), k), dtype=np.float64)
            for i, pairs in enumerate(self.sks):
                for slot, (j, w) in enumerate(pairs):
                    joints[i, slot], weights[i, slot] = j, w
        return _assemble(
            self.source_name, np.array(self.vs, dtype=np.float64).reshape(-1, 3),
            np.array(self.vts, dtype=np.float64).reshape(-1, 2),
            np.array(self.vns, dtype=np.float64).reshape(-1, 3), joints, weights, keys,
            np.array(self.tris, dtype=np.int64).reshape(-1, 3),
            np.array(self.face_mats, dtype=np.int64), self.form, self.polygons,
            self.renormalised, list(self.material_ids), self.mtllibs)


def _end_checks(source_name: str, line_count: int, faces: bool, v_count: int,
                sk_lines: list[int]) -> None:
    """What only the end of the file shows: no faces, or sk lines that do not pair with the
    v lines (``sk_lines`` the 1-based line of each)."""
    eof = f"{source_name}:{max(line_count, 1)}: end of file"
    if not faces:
        raise Skin2GltfError(f"{eof}: no faces (f lines)")
    sks = len(sk_lines)
    if sks > v_count:
        raise Skin2GltfError(
            f"{source_name}:{sk_lines[v_count]}: sk line {v_count + 1} has no v line "
            f"({words.count(sks, 'sk line')} for {words.count(v_count, 'v line')})"
        )
    if sks and sks < v_count:
        raise Skin2GltfError(f"{eof}: {words.count(sks, 'sk line')} for "
                             f"{words.count(v_count, 'v line')}")


def _parse_lines(lines: list[str], source_name: str, joint_count: int | None) -> ObjData:
    """:func:`parse_obj` line by line: every check in file order, so that the first fault
    of the file is the one reported."""
    reader = _LineReader(source_name, joint_count)
    for number, fields, _ in data_lines(lines):
        reader.line(number, fields)
    return reader.finish(len(lines))


# ---- the same, vectorised ------------------------------------------------------------------
# The text (its UTF-8 bytes, when it has no space but ASCII ones) is tokenised and read with
# numpy, a keyword at a time: every check of the line reader is made on all lines at once,
# giving the first line at fault; the line reader itself then reads that one line (with what
# the lines before it defined) to say what is wrong, in its own words. A file without fault
# gives, to the bit, what the line reader gives. What the vectorised reader cannot decide (a
# number of more than 40 characters, an index of more than 18 digits, an sk line of more than
# 16 pairs) is left to the line reader, which then reads no further than the first line the
# vectorised reader found at fault.

#: The characters beyond ASCII that str.split() splits at: text holding none is split at
#: the ASCII ones alone, which its UTF-8 bytes show.
_UNICODE_SPACE = re.compile("[\x85\xa0\u1680\u2000-\u200a\u2028\u2029\u202f\u205f\u3000]")
#: Bytes that str.split() splits ASCII text at.
_SPACE = np.zeros(256, dtype=bool)
_SPACE[[9, 10, 11, 12, 13, 28, 29, 30, 31, 32]] = True
#: Other control bytes: never in a number (and numpy would read a NUL as the string's end).
_CONTROL = np.zeros(256, dtype=bool)
_CONTROL[[*range(32), 127]] = True
_CONTROL[_SPACE] = False
#: Longest number token read here, longest integer, most sk pairs on a line.
_LONGEST, _DIGITS, _PAIRS = 40, 18, 16
#: Tokens converted at a time (bounds the index arrays of the conversion).
_BATCH = 1 << 16
#: Token states.
_OK, _BAD, _UNSURE = 0, 1, 2
_NONE = np.iinfo(np.int64).max


class _Irregular(Exception):
    """Left to the line reader: ``upto`` a 0-based line at or before which it finds the first
    fault (so that it need read no further), None when it must read the whole file."""

    def __init__(self, upto: int | None = None) -> None:
        super().__init__(upto)
        self.upto = upto


class _Verdict:
    """The first line (0-based) at fault, and the first the vectorised reader cannot decide."""

    def __init__(self) -> None:
        self.fault = self.unsure = _NONE

    def add(self, lines: I64, state: NDArray | None = None) -> None:
        """Lines at fault (all of ``lines``, or where ``state`` is _BAD; _UNSURE likewise)."""
        if state is None:
            self.fault = min(self.fault, int(lines.min(initial=_NONE)))
            return
        self.fault = min(self.fault, int(lines[state == _BAD].min(initial=_NONE)))
        self.unsure = min(self.unsure, int(lines[state == _UNSURE].min(initial=_NONE)))


class _Tokens:
    """The words of ASCII OBJ text (what ``line.partition("#")[0].split()`` gives on each
    line): byte ranges ``start``/``end`` into ``data`` and the 0-based ``line`` of each."""

    def __init__(self, text: str) -> None:
        data = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
        self.newlines = newlines = np.flatnonzero(data == 10)
        word = ~_SPACE[data]
        hashes = np.flatnonzero(data == 35)
        if hashes.size:  # a comment runs from a line's first # to its end
            on = np.searchsorted(newlines, hashes)
            first = np.r_[True, on[1:] != on[:-1]]
            starts, on = hashes[first], on[first]
            ends = np.r_[newlines, data.size][on]  # the last line may have no newline
            edge = np.zeros(data.size + 1, dtype=np.int8)
            edge[starts], edge[ends] = 1, -1
            word &= np.cumsum(edge[:-1], dtype=np.int8) == 0
        padded = np.zeros(data.size + 2, dtype=np.int8)
        padded[1:-1] = word
        edge = np.diff(padded)
        self.data = data
        self.start = np.flatnonzero(edge == 1)
        self.end = np.flatnonzero(edge == -1)
        self.line = np.searchsorted(newlines, self.start)
        self.control = self._holding(word & _CONTROL[data])  # tokens holding a control byte
        self.wide = self._holding(word & (data >= 0x80))  # and those not ASCII

    def _holding(self, mask: NDArray) -> NDArray:
        """True for each token holding a byte of ``mask``."""
        out = np.zeros(self.start.size, dtype=bool)
        out[np.searchsorted(self.start, np.flatnonzero(mask), side="right") - 1] = True
        return out

    def text(self, k: int) -> str:
        return self.data[self.start[k]:self.end[k]].tobytes().decode("utf-8")

    def fields(self, line: int) -> list[str]:
        """The words of 0-based ``line``."""
        first = 0 if line == 0 else int(self.newlines[line - 1]) + 1
        last = int(self.newlines[line]) if line < self.newlines.size else self.data.size
        return self.data[first:last].tobytes().decode("utf-8").partition("#")[0].split()

    def floats(self, k: I64) -> tuple[F64, NDArray]:
        """The tokens ``k`` read as :func:`~skin2gltf.io.text.parse_float` reads them (numpy's
        string cast is Python's float()), and the state of each: _BAD where that refuses it
        (not a number, not finite, beyond the bound, a ``_``), _UNSURE where too long here."""
        s, e = self.start[k], self.end[k]
        out = np.zeros(k.size, dtype=np.float64)
        state = np.where(self.control[k], _BAD, np.where(e - s > _LONGEST, _UNSURE, _OK))
        digit = self.data[s].astype(np.float64) - 48.0  # one-digit tokens need no parser
        short = (e - s == 1) & (digit >= 0.0) & (digit <= 9.0)
        out[short] = digit[short]
        wide = self.wide[k] & (state == _OK)  # float() takes other digits too: ask it
        for j in np.flatnonzero(wide).tolist():
            word = self.text(k[j])
            try:
                out[j] = float(word)
            except ValueError:
                state[j] = _BAD
            if "_" in word:
                state[j] = _BAD
        rest = np.flatnonzero(~short & ~wide & (state == _OK))
        for i in range(0, rest.size, _BATCH):
            at = rest[i:i + _BATCH]
            chunk = self._fixed(s[at], e[at])
            state[at[np.any(chunk == ord("_"), axis=1)]] = _BAD
            try:
                out[at] = chunk.view(f"S{chunk.shape[1]}").reshape(-1).astype(np.float64)
            except ValueError:  # which ones: one at a time
                for j in at.tolist():
                    try:
                        out[j] = float(self.text(k[j]))
                    except ValueError:
                        state[j] = _BAD
        with np.errstate(invalid="ignore"):
            state[(state == _OK) & ~(np.abs(out) <= MAX_MAGNITUDE)] = _BAD  # NaN too
        return out, state

    def ints(self, start: I64, end: I64) -> tuple[I64, NDArray]:
        """The decimal integers (optional sign, ASCII digits) in the byte ranges, as
        :func:`~skin2gltf.io.text.parse_int` reads them, and the state of each: _BAD where
        that refuses it, _UNSURE where it is more than 18 digits."""
        data = self.data
        sign = data[np.minimum(start, data.size - 1)] if start.size else start
        neg = sign == ord("-")
        start = start + (neg | (sign == ord("+")))
        size = end - start
        state = np.where(size < 1, _BAD, np.where(size > _DIGITS, _UNSURE, _OK))
        out = np.zeros(start.size, dtype=np.int64)
        for i in range(0, start.size, _BATCH):
            s, e = start[i:i + _BATCH], end[i:i + _BATCH]
            width = int(np.clip(e - s, 1, _DIGITS).max())
            powers = 10 ** np.arange(width - 1, -1, -1, dtype=np.int64)
            window = self._windows(width)[e]  # row e: the width bytes ending at e
            digit = window.astype(np.int64) - 48
            digit[np.arange(width) < (width - (e - s))[:, None]] = 0
            bad = np.any((digit < 0) | (digit > 9), axis=1)
            state[i:i + _BATCH][bad & (state[i:i + _BATCH] == _OK)] = _BAD
            out[i:i + _BATCH] = np.where(bad, 0, digit @ powers)
        state[self.control_in(start, end) & (state == _OK)] = _BAD
        for j in np.flatnonzero(state == _UNSURE).tolist():  # long: unsure only if all digits
            if not self.data[start[j]:end[j]].tobytes().isdigit():
                state[j] = _BAD
        return np.where(neg, -out, out), state

    def control_in(self, start: I64, end: I64) -> NDArray:
        """True where a byte range holds a control byte (in the token that holds it)."""
        k = np.searchsorted(self.start, start, side="right") - 1
        return self.control[k]

    def _windows(self, width: int) -> NDArray[np.uint8]:
        """Every run of ``width`` bytes of the data, with ``width`` zero bytes before and after
        it (row ``p + width`` starts at byte ``p``): a view, not a copy."""
        if getattr(self, "_padded_width", None) != width:
            pad = np.zeros(width, dtype=np.uint8)
            self._padded = np.concatenate([pad, self.data, pad])
            self._padded_width = width
        return np.lib.stride_tricks.sliding_window_view(self._padded, width)

    def _fixed(self, s: I64, e: I64) -> NDArray[np.uint8]:
        """(len(s), L) bytes of the byte ranges, NUL-padded to the longest (L)."""
        width = int((e - s).max(initial=1))
        out = self._windows(width)[s + width]
        out[np.arange(width) >= (e - s)[:, None]] = 0
        return out


def _ragged(first: I64, count: I64) -> tuple[I64, I64, I64]:
    """The argument tokens of lines starting at tokens ``first`` with ``count`` tokens each:
    their indices, the line (row) of each, and how many each line has."""
    n = count - 1
    row = np.repeat(np.arange(first.size), n)
    k = np.repeat(first + 1, n) + np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    return k, row, n


def _columns(values: NDArray, n: I64, width: int, fill: float = 0.0) -> NDArray:
    """(lines, width) of ragged ``values`` (``n`` a line), the first ``width`` of each, padded
    with ``fill``."""
    out = np.full((n.size, width), fill, dtype=values.dtype)
    start = np.cumsum(n) - n
    for c in range(width):
        has = n > c
        out[has, c] = values[start[has] + c]
    return out


def _units(n: F64, lines: I64, source_name: str) -> F64:
    """The rows of ``n`` (N, 3), none zero, as :func:`~skin2gltf.io.text.unit` leaves them:
    rows that are certainly unit to rounding untouched, the others through ``unit`` itself."""
    m = np.abs(n).max(axis=1, initial=0.0)
    r = np.sqrt(np.sum((n / m[:, None]) ** 2, axis=1))
    # This sum and square root may differ from unit's exact sum by a few ulps: rows within
    # 6 ulps of the tolerance (and those beyond it, rescaled) go through unit itself.
    unsure = np.flatnonzero(np.abs(m * r - 1.0) > UNIT_TOLERANCE - 6 * np.finfo(float).eps)
    if unsure.size:
        n = n.copy()
        for i in unsure.tolist():
            n[i] = unit(n[i].tolist(), f"{source_name}:{lines[i] + 1}: vn: zero-length normal")
    return n


def _vectors(tok: _Tokens, lines: tuple[I64, I64], widths: tuple[int, ...], verdict: _Verdict
             ) -> tuple[F64, I64, I64]:
    """The numbers of ``v``, ``vt`` or ``vn`` lines (first token, count), each line's count
    one of ``widths`` (else at fault): (values, counts, 0-based line of each)."""
    first, count = lines
    line = tok.line[first]
    k, row, n = _ragged(first, count)
    verdict.add(line[~np.isin(n, widths)])
    values, state = tok.floats(k)
    verdict.add(line[row], state)
    return values, n, line


def _weights(tok: _Tokens, lines: tuple[I64, I64], source_name: str, joint_count: int | None,
             verdict: _Verdict) -> tuple[I64, F64, int] | None:
    """(V, K) joints and weights of the ``sk`` lines (first token, count), as :func:`_parse_sk`
    gives them (zero pairs dropped, the rest packed in order, renormalised when they do not
    sum to 1), and how many lines were renormalised; None when a line is at fault (in
    ``verdict``)."""
    first, count = lines
    line = tok.line[first]
    k, row, n = _ragged(first, count)
    verdict.add(line[(n == 0) | (n % 2 == 1)])
    verdict.add(line, np.where(n > 2 * _PAIRS, _UNSURE, _OK))
    weight = (k - np.repeat(first + 1, n)) % 2 == 1
    j_val, j_state = tok.ints(tok.start[k[~weight]], tok.end[k[~weight]])
    w_val, w_state = tok.floats(k[weight])
    verdict.add(line[row[~weight]], j_state)
    verdict.add(line[row[weight]], w_state)
    readable = (n > 0) & (n % 2 == 0) & (n <= 2 * _PAIRS)
    readable[row[~weight][j_state != _OK]] = False
    readable[row[weight][w_state != _OK]] = False
    pairs = int(np.minimum(n // 2, _PAIRS).max(initial=0))
    joints = _columns(j_val, (n + 1) // 2, pairs, 0)
    w = np.where(readable[:, None], _columns(w_val, n // 2, pairs, 0.0), 0.0)  # no 1e308
    used = w != 0.0
    bad = np.any(w < 0.0, axis=1) | np.any(used & ((joints < 0) | (
        joint_count is not None and joints >= joint_count)), axis=1)
    totals = np.array(list(map(math.fsum, w.tolist())))  # exactly _parse_sk's sums
    verdict.add(line[readable & (bad | (totals == 0.0))])
    if not np.all(readable) or verdict.fault != _NONE:
        return None
    off = np.abs(totals - 1.0) > UNIT_TOLERANCE
    w = np.where(off[:, None], w / totals[:, None], w)
    # A joint named twice in a line has its weights added: such lines go through _parse_sk.
    twice = np.zeros(w.shape[0], dtype=bool)
    for a in range(pairs):
        for b in range(a + 1, pairs):
            twice |= used[:, a] & used[:, b] & (joints[:, a] == joints[:, b])
    order = np.argsort(~used, axis=1, kind="stable")  # the used pairs first, in order
    count_used = used.sum(axis=1)
    joints, w = np.where(used, joints, 0), np.where(used, w, 0.0)  # unused slots 0, not -0
    joints, w = np.take_along_axis(joints, order, 1), np.take_along_axis(w, order, 1)
    special = {i: _parse_sk(tok.fields(int(line[i]))[1:], f"{source_name}:{line[i] + 1}",
                            joint_count) for i in np.flatnonzero(twice).tolist()}
    width = max([int(count_used[~twice].max(initial=0))] + [len(p) for p, _ in special.values()])
    joints, w = joints[:, :width].copy(), w[:, :width].copy()
    renormalised = int(np.count_nonzero(off & ~twice))
    for i, (merged, changed) in special.items():
        joints[i], w[i] = 0, 0.0
        for slot, (j, x) in enumerate(merged):
            joints[i, slot], w[i, slot] = j, x
        renormalised += changed
    return joints, w, renormalised


def _corners(tok: _Tokens, faces: tuple[I64, I64], counts: dict[str, I64],
             verdict: _Verdict) -> tuple[I64, I64, tuple[bool, bool] | None]:
    """(C, 3) 0-based (v, vt, vn) indices of every corner of the ``f`` lines (first token,
    count; -1 for an absent vt or vn), the corners of each face, and the corner form (that
    of the first corner); ``counts`` gives, for each face, how many v, vt and vn lines came
    before it (negative indices count back from there). Faults go to ``verdict``."""
    first, count = faces
    line = tok.line[first]
    corner, row, n = _ragged(first, count)
    verdict.add(line[n < 3])
    s, e = tok.start[corner], tok.end[corner]
    slashes = np.r_[np.flatnonzero(tok.data == ord("/")), tok.data.size]  # never empty
    at = np.searchsorted(slashes, s)
    per = np.searchsorted(slashes, e) - at
    cut1 = np.where(per >= 1, slashes[np.minimum(at, slashes.size - 1)], e)
    cut2 = np.where(per >= 2, slashes[np.minimum(at + 1, slashes.size - 1)], e)
    parts = [(s, cut1), (cut1 + 1, cut2), (cut2 + 1, e)]
    last_empty = np.where(per == 0, cut1 <= s, np.where(per == 1, cut2 <= cut1 + 1,
                                                         e <= cut2 + 1))
    has_vt, has_vn = (per >= 1) & (cut2 > cut1 + 1), per == 2
    corner_line = line[row]
    verdict.add(corner_line[(per > 2) | (cut1 <= s) | last_empty])
    form = (bool(has_vt[0]), bool(has_vn[0])) if corner.size else None
    if form is not None:
        verdict.add(corner_line[(has_vt != form[0]) | (has_vn != form[1])])
    out = np.full((corner.size, 3), -1, dtype=np.int64)
    for col, (key, present) in enumerate((("v", per >= 0), ("vt", has_vt), ("vn", has_vn))):
        i, state = tok.ints(*parts[col])
        state[state == _UNSURE] = _BAD  # of more than 18 digits: beyond any line count
        so_far = np.repeat(counts[key], n)
        r = np.where(i > 0, i - 1, so_far + i)
        state = np.where(present, np.where((state == _OK) & ((i == 0) | (r < 0) |
                                                             (r >= so_far)), _BAD, state), _OK)
        verdict.add(corner_line, state)
        out[:, col] = np.where(present, r, -1)
    return out, n, form


def _first_use(corners: I64) -> tuple[I64, I64]:
    """The distinct rows of ``corners`` (C, 3) (each at least -1) in order of first use, and
    each corner's index among them (the line-by-line reader's ``corner_ids``)."""
    span = corners.max(axis=0, initial=0) + 2
    if float(np.prod(span.astype(np.float64))) < 2.0**62:  # one int64 key per row
        key = ((corners[:, 0] + 1) * span[1] + corners[:, 1] + 1) * span[2] + corners[:, 2] + 1
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    else:
        _, first, inverse = np.unique(corners, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return corners[first[order]], rank[inverse.reshape(-1)]


def _fans(ids: I64, n: I64) -> I64:
    """(T, 3) triangles fanning each face of ``n`` corners (consecutive in ``ids``):
    corners (0, k, k + 1) for k from 1 to n - 2, face after face."""
    tris = n - 2
    start = np.repeat(np.cumsum(n) - n, tris)
    k = np.arange(int(tris.sum())) - np.repeat(np.cumsum(tris) - tris, tris) + 1
    return np.column_stack([ids[start], ids[start + k], ids[start + k + 1]])


_KEYWORDS = {b"v": "v", b"vt": "vt", b"vn": "vn", b"sk": "sk", b"f": "f", b"usemtl": "usemtl",
             b"mtllib": "mtllib"}


def _keyword_lines(tok: _Tokens) -> dict[str, tuple[I64, I64]]:
    """For each keyword: the first token of each of its lines, and the tokens on it."""
    line = tok.line
    first = np.flatnonzero(np.r_[True, line[1:] != line[:-1]]) if line.size else line
    count = np.diff(np.r_[first, line.size])
    start = tok.start[first]
    size = tok.end[first] - start
    head = tok.data[start] if start.size else start
    second = tok.data[np.minimum(start + 1, tok.data.size - 1)] if start.size else start
    out = {}
    for word, name in _KEYWORDS.items():
        mine = (size == len(word)) & (head == word[0])
        if len(word) > 1:
            mine &= second == word[1]
        at = np.flatnonzero(mine)
        if len(word) > 2:  # usemtl, mtllib: a few lines, compared whole
            at = at[[tok.data[start[i]:start[i] + len(word)].tobytes() == word for i in at]]
        out[name] = (first[at], count[at])
    return out


def _parse_regular(text: str, source_name: str, joint_count: int | None) -> ObjData:
    """:func:`parse_obj` of ``text``, vectorised (see above). Raises the line reader's
    error for the first line at fault, or :class:`_Irregular` for what is left to it."""
    tok = _Tokens(text)
    lines = _keyword_lines(tok)
    verdict = _Verdict()
    for key in ("usemtl", "mtllib"):
        verdict.add(tok.line[lines[key][0][lines[key][1] == 1]])
    vs, v_n, _ = _vectors(tok, lines["v"], (3, 4, 6), verdict)
    uvw, t_n, _ = _vectors(tok, lines["vt"], (1, 2, 3), verdict)
    vns, n_n, n_line = _vectors(tok, lines["vn"], (3,), verdict)
    vns = _columns(vns, n_n, 3)
    verdict.add(n_line[(n_n == 3) & np.all(vns == 0.0, axis=1)])  # a zero-length normal
    f_line = tok.line[lines["f"][0]]
    counts = {k: np.searchsorted(tok.line[lines[k][0]], f_line) for k in ("v", "vt", "vn")}
    corners, n, form = _corners(tok, lines["f"], counts, verdict)
    skin = _weights(tok, lines["sk"], source_name, joint_count, verdict) if lines["sk"][
        0].size else None
    if verdict.fault < verdict.unsure:
        _raise_at(tok, verdict.fault, lines, form, source_name, joint_count)
    if verdict.unsure != _NONE:
        raise _Irregular(verdict.fault if verdict.fault != _NONE else None)
    line_count = tok.newlines.size + int(tok.data.size > 0 and tok.data[-1] != 10)
    _end_checks(source_name, line_count, bool(f_line.size), v_n.size,
                (tok.line[lines["sk"][0]] + 1).tolist())
    keys, ids = _first_use(corners)
    material_ids: dict[str, int] = {}
    uses = []  # (line, material) of each usemtl
    for f, c in zip(*lines["usemtl"], strict=True):
        name = " ".join(tok.text(k) for k in range(f + 1, f + c))
        uses.append((int(tok.line[f]), material_ids.setdefault(name, len(material_ids))))
    material = np.full(n.size, -1, dtype=np.int64)
    if uses:
        use_at, use_mat = np.array(uses, dtype=np.int64).T
        k = np.searchsorted(use_at, f_line) - 1
        material = np.where(k >= 0, use_mat[np.maximum(k, 0)], -1)
    mtllibs = [(int(tok.line[f]) + 1, " ".join(tok.text(k) for k in range(f + 1, f + c)))
               for f, c in zip(*lines["mtllib"], strict=True)]
    joints, weights, renormalised = skin if skin is not None else (None, None, 0)
    vts = np.column_stack([_columns(uvw, t_n, 1)[:, 0], _columns(uvw, t_n, 2)[:, 1]])
    return _assemble(source_name, _columns(vs, v_n, 3),
                     vts, _units(vns, n_line, source_name), joints, weights,
                     keys, _fans(ids, n), np.repeat(material, n - 2), form,
                     int(np.count_nonzero(n > 3)), renormalised, list(material_ids), mtllibs)


def _raise_at(tok: _Tokens, line: int, lines: dict[str, tuple[I64, I64]],
              form: tuple[bool, bool] | None, source_name: str, joint_count: int | None) -> None:
    """Raise the line reader's error for 0-based ``line``, read after what the lines before
    it define (how many v, vt and vn lines, the corner form of the first face)."""
    reader = _LineReader(source_name, joint_count)
    before = {k: int(np.searchsorted(tok.line[lines[k][0]], line)) for k in ("v", "vt", "vn")}
    reader.vs, reader.vts, reader.vns = ([None] * before[k] for k in ("v", "vt", "vn"))
    faces = tok.line[lines["f"][0]]
    if form is not None and faces[0] < line:
        reader.form, reader.form_line = form, int(faces[0]) + 1
    reader.line(line + 1, tok.fields(line))
    raise _Irregular(None)  # it found nothing wrong: a misjudgement, read it all line by line


def parse_obj(text: str, source_name: str, joint_count: int | None = None) -> ObjData:
    """Triangles, attributes and ``sk`` weights from OBJ text.

    Parameters
    ----------
    text : str
        The file's contents.
    source_name : str
        The path as the user gave it, for messages (``"<source_name>:<line>: ..."``).
    joint_count : int, optional
        J, when known: an ``sk`` joint outside ``0..J-1`` is then an error.

    Returns
    -------
    ObjData
        See the module docstring for vertex splitting and the conventions.
    """
    text = lf_text(text)
    upto = None
    if text.isascii() or not _UNICODE_SPACE.search(text):
        try:
            return _parse_regular(text, source_name, joint_count)
        except _Irregular as e:
            upto = e.upto
    lines = split_lines(text)
    if upto is not None:  # the first fault is at or before line upto: read no further
        reader = _LineReader(source_name, joint_count)
        for number, fields, _ in data_lines(lines[:upto + 1]):
            reader.line(number, fields)
    return _parse_lines(lines, source_name, joint_count)


def _assemble(source_name: str, vs: F64, vts: F64, vns: F64, joints: I64 | None,
              weights: F64 | None, keys: I64, tris: I64, face_mats: I64,
              form: tuple[bool, bool] | None, polygons: int, renormalised: int,
              material_names: list[str], mtllibs: list[tuple[int, str]]) -> ObjData:
    """The :class:`ObjData` of what was read: ``keys`` (C, 3) the distinct (v, vt, vn) corners
    in order of first use (-1 for an absent vt or vn), ``tris`` (T, 3) indices into them,
    ``joints``/``weights`` (len(vs), K) per ``v`` line."""
    # Output vertices follow the v lines (the split copies of one v together, in first-use
    # order), so that a mesh written by write_obj reads back in the same order.
    order = np.argsort(keys[:, 0], kind="stable")
    keys = keys[order]
    new_id = np.empty_like(order)
    new_id[order] = np.arange(order.size)
    used_v = np.unique(keys[:, 0])
    positions = vs[keys[:, 0]]
    uvs = normals = None
    if form is not None and form[0]:
        uvs = vts[keys[:, 1]]
        uvs[:, 1] = 1.0 - uvs[:, 1]
    if form is not None and form[1]:
        normals = vns[keys[:, 2]]
    if joints is not None and weights is not None:
        joints, weights = joints[keys[:, 0]], weights[keys[:, 0]]

    notes = []
    if polygons:
        faces = words.count(polygons, "face")
        notes.append(f"{source_name}: fan-triangulated {faces} of more than 3 corners")
    if len(used_v) < len(vs):
        dropped = words.count(len(vs) - len(used_v), "v line")
        notes.append(f"{source_name}: dropped {dropped} no face uses")
    if keys.shape[0] > len(used_v):
        notes.append(
            f"{source_name}: split {words.count(len(used_v), 'position')} into "
            f"{words.count(keys.shape[0], 'vertex')} "
            "(distinct v/vt/vn combinations)"
        )
    if renormalised:
        notes.append(f"{source_name}: renormalised the weights of "
                     f"{words.count(renormalised, 'sk line')}")
    return ObjData(
        positions=positions,
        faces=new_id[tris],
        normals=normals,
        uvs=uvs,
        joints=joints,
        weights=weights,
        notes=notes,
        face_materials=face_mats,
        material_names=material_names,
        mtllibs=mtllibs,
    )


def read_obj(path: str | os.PathLike, joint_count: int | None = None) -> ObjData:
    """Read an OBJ file with optional ``sk`` lines; see :func:`parse_obj`."""
    return parse_obj(read_text(path), str(path), joint_count)


def format_obj(mesh: Mesh) -> str:
    """OBJ text of ``mesh``: ``v``, ``vt`` (v flipped back), ``vn``, ``sk`` and ``f`` lines.

    Each ``sk`` line lists the vertex's non-zero ``joint weight`` pairs in slot order, padded
    with ``0 0`` to six pairs (more when a vertex has more influences). The mesh's vertices
    are already split, so a corner uses the same index for v, vt and vn. Floats are written
    with ``repr``: reading back gives the identical positions, normals and weights when the
    faces use the vertices in order of first use and the widest vertex fills every weight
    slot; uvs come back exactly when ``1 - (1 - v) == v`` (e.g. multiples of 2^-k).
    """
    check_finite(mesh.positions, f"mesh {mesh.name!r} positions")
    check_finite(mesh.weights, f"mesh {mesh.name!r} weights")
    if mesh.normals is not None:
        check_finite(mesh.normals, f"mesh {mesh.name!r} normals")
    if mesh.uvs is not None:
        check_finite(mesh.uvs, f"mesh {mesh.name!r} uvs")
    if np.any(mesh.weights < 0.0):
        raise Skin2GltfError(f"mesh {mesh.name!r}: a weight is negative")
    if np.any(mesh.joints[mesh.weights > 0.0] < 0):
        raise Skin2GltfError(f"mesh {mesh.name!r}: a joint index is negative")
    if mesh.faces.shape[0] == 0:
        raise Skin2GltfError(f"mesh {mesh.name!r} has no faces")
    empty = np.flatnonzero(~np.any(mesh.weights > 0.0, axis=1))
    if empty.size:
        raise Skin2GltfError(f"mesh {mesh.name!r}: vertex {int(empty[0])} has no weight")
    out = []
    if mesh.name and not any(c in mesh.name for c in "\r\n#"):
        out.append(f"o {mesh.name}\n")
    fmt = format_float
    out.extend(f"v {fmt(x)} {fmt(y)} {fmt(z)}\n" for x, y, z in mesh.positions.tolist())
    if mesh.uvs is not None:
        out.extend(f"vt {fmt(u)} {fmt(1.0 - v)}\n" for u, v in mesh.uvs.tolist())
    if mesh.normals is not None:
        out.extend(f"vn {fmt(x)} {fmt(y)} {fmt(z)}\n" for x, y, z in mesh.normals.tolist())
    for joints, weights in zip(mesh.joints.tolist(), mesh.weights.tolist(), strict=True):
        pairs = [f"{j} {fmt(w)}" for j, w in zip(joints, weights, strict=True) if w > 0.0]
        pairs += ["0 0"] * (SK_PAIRS - len(pairs))
        out.append("sk " + " ".join(pairs) + "\n")
    corner = {
        (False, False): "{0}",
        (True, False): "{0}/{0}",
        (False, True): "{0}//{0}",
        (True, True): "{0}/{0}/{0}",
    }[(mesh.uvs is not None, mesh.normals is not None)]
    for face in (mesh.faces + 1).tolist():
        out.append("f " + " ".join(corner.format(i) for i in face) + "\n")
    return "".join(out)


def write_obj(path: str | os.PathLike, mesh: Mesh) -> None:
    """Write ``mesh`` as an OBJ file with ``sk`` lines, atomically; see :func:`format_obj`."""
    write_text_atomic(path, lambda: format_obj(mesh))
