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
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .. import words
from ..errors import Skin2GltfError
from ..limits import MAX_MAGNITUDE
from ..rig import Mesh
from .files import write_text_atomic
from .text import (
    UNIT_TOLERANCE,
    check_finite,
    data_lines,
    end_line,
    format_float,
    parse_float,
    parse_floats,
    parse_int,
    read_text,
    split_lines,
    unit,
)

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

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


# ---- the regular case, vectorised -------------------------------------------------------
# A file that is ASCII and well formed throughout (every number and index valid, the faces of
# one corner form, the sk lines of one length) is tokenised and read with numpy, giving what
# the line-by-line reader gives, to the bit. Anything else (above all any fault) is left to
# that reader, which finds the first fault in file order and names its line.

#: Bytes that str.split() splits ASCII text at.
_SPACE = np.zeros(256, dtype=bool)
_SPACE[[9, 10, 11, 12, 13, 28, 29, 30, 31, 32]] = True
#: Other control bytes: never in a number, and numpy would read a NUL as the string's end.
_CONTROL = np.zeros(256, dtype=bool)
_CONTROL[[*range(32), 127]] = True
_CONTROL[_SPACE] = False
#: Longest number token read here; longer ones go line by line.
_LONGEST = 40
#: Tokens converted at a time (bounds the index arrays of the conversion).
_BATCH = 1 << 16


class _Irregular(Exception):
    """The file is not one the vectorised reader reads exactly as the line-by-line one."""


class _Tokens:
    """The words of ASCII OBJ text (what ``line.partition("#")[0].split()`` gives on each
    line): byte ranges ``start``/``end`` into ``data`` and the 0-based ``line`` of each."""

    def __init__(self, text: str) -> None:
        data = np.frombuffer(text.encode("ascii"), dtype=np.uint8)
        newlines = np.flatnonzero(data == 10)
        word = ~_SPACE[data]
        hashes = np.flatnonzero(data == 35)
        if hashes.size:  # a comment runs from a line's first # to its end
            on = np.searchsorted(newlines, hashes)
            first = np.r_[True, on[1:] != on[:-1]]
            starts, on = hashes[first], on[first]
            ends = np.where(on < newlines.size, newlines[np.minimum(on, newlines.size - 1)],
                            data.size)
            edge = np.zeros(data.size + 1, dtype=np.int8)
            edge[starts], edge[ends] = 1, -1
            word &= np.cumsum(edge[:-1], dtype=np.int8) == 0
        if np.any(word & _CONTROL[data]):
            raise _Irregular
        padded = np.zeros(data.size + 2, dtype=np.int8)
        padded[1:-1] = word
        edge = np.diff(padded)
        self.data = data
        self.start = np.flatnonzero(edge == 1)
        self.end = np.flatnonzero(edge == -1)
        self.line = np.searchsorted(newlines, self.start)

    def text(self, k: int) -> str:
        return self.data[self.start[k]:self.end[k]].tobytes().decode("ascii")

    def floats(self, k: I64) -> F64:
        """The tokens ``k`` (any shape) read as :func:`~skin2gltf.io.text.parse_floats` reads
        them (numpy's string cast is Python's float()): finite, within the bound, no ``_``."""
        flat = k.reshape(-1)
        s = self.start[flat]
        out = np.empty(flat.size, dtype=np.float64)
        # One-digit tokens (the "0 0" padding of sk lines) need no parser.
        digit = self.data[s].astype(np.float64) - 48.0
        short = (self.end[flat] - s == 1) & (digit >= 0.0) & (digit <= 9.0)
        out[short] = digit[short]
        rest = np.flatnonzero(~short)
        for i in range(0, rest.size, _BATCH):
            at = rest[i:i + _BATCH]
            chunk = self._fixed(s[at], self.end[flat[at]])
            if np.any(chunk == ord("_")):
                raise _Irregular
            try:
                out[at] = chunk.view(f"S{chunk.shape[1]}").reshape(-1).astype(np.float64)
            except ValueError:
                raise _Irregular from None
        if not np.all(np.abs(out) <= MAX_MAGNITUDE):  # NaN fails too
            raise _Irregular
        return out.reshape(k.shape)

    def ints(self, start: I64, end: I64) -> I64:
        """The decimal integers (optional sign, at most 18 digits) in the byte ranges, as
        :func:`~skin2gltf.io.text.parse_int` reads them."""
        sign = self.data[start] if start.size else start
        neg = sign == ord("-")
        start = start + (neg | (sign == ord("+")))
        size = end - start
        if size.size == 0:
            return np.zeros(0, dtype=np.int64)
        if size.min() < 1 or size.max() > 18:
            raise _Irregular
        width = int(size.max())
        powers = 10 ** np.arange(width - 1, -1, -1, dtype=np.int64)
        out = np.empty(start.size, dtype=np.int64)
        for i in range(0, start.size, _BATCH):
            s, e = start[i:i + _BATCH], end[i:i + _BATCH]
            # Right-aligned: the window of ``width`` bytes ending at each token's end.
            window = self._windows(width)[e]  # row e starts at byte e - width
            digit = window.astype(np.int64) - 48
            digit[np.arange(width) < (width - (e - s))[:, None]] = 0
            if np.any((digit < 0) | (digit > 9)):
                raise _Irregular
            out[i:i + _BATCH] = digit @ powers
        return np.where(neg, -out, out)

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
        if width > _LONGEST:
            raise _Irregular
        out = self._windows(width)[s + width]
        out[np.arange(width) >= (e - s)[:, None]] = 0
        return out


def _rows(tok: _Tokens, first: I64, count: I64, widths: tuple[int, ...]) -> I64:
    """(N, W) token indices of the arguments of N lines starting at tokens ``first`` with
    ``count`` tokens each (the keyword and W arguments, W one of ``widths``, all alike)."""
    if first.size == 0:
        return np.zeros((0, widths[0]), dtype=np.int64)
    w = int(count[0]) - 1
    if w not in widths or np.any(count != count[0]):
        raise _Irregular
    return first[:, None] + 1 + np.arange(w)


def _units(n: F64, lines: I64, source_name: str) -> F64:
    """The rows of ``n`` (N, 3) as :func:`~skin2gltf.io.text.unit` leaves them: rows that are
    certainly unit to rounding untouched, the others through ``unit`` itself."""
    m = np.abs(n).max(axis=1, initial=0.0)
    if np.any(m == 0.0):
        raise _Irregular
    r = np.sqrt(np.sum((n / m[:, None]) ** 2, axis=1))
    # This sum and square root may differ from unit's exact sum by a few ulps: rows within
    # 6 ulps of the tolerance (and those beyond it, rescaled) go through unit itself.
    unsure = np.flatnonzero(np.abs(m * r - 1.0) > UNIT_TOLERANCE - 6 * np.finfo(float).eps)
    if unsure.size:
        n = n.copy()
        for i in unsure.tolist():
            n[i] = unit(n[i].tolist(), f"{source_name}:{lines[i] + 1}: vn: zero-length normal")
    return n


def _weights(tok: _Tokens, rows: I64, lines: I64, source_name: str,
             joint_count: int | None) -> tuple[I64, F64, int]:
    """(V, K) joints and weights of the ``sk`` lines (token indices ``rows`` (V, 2P)), as
    :func:`_parse_sk` gives them (zero pairs dropped, the rest packed in order, renormalised
    when they do not sum to 1), and how many lines were renormalised."""
    pairs = rows.shape[1] // 2
    if rows.shape[1] == 0 or rows.shape[1] % 2:
        raise _Irregular
    jk = rows[:, 0::2].reshape(-1)
    joints = tok.ints(tok.start[jk], tok.end[jk]).reshape(-1, pairs)
    w = tok.floats(rows[:, 1::2])
    used = w != 0.0
    if np.any(w < 0.0) or np.any(used & ((joints < 0) | (joint_count is not None
                                                          and joints >= joint_count))):
        raise _Irregular
    totals = np.array(list(map(math.fsum, w.tolist())))  # exactly _parse_sk's sums
    if np.any(totals == 0.0):
        raise _Irregular
    off = np.abs(totals - 1.0) > UNIT_TOLERANCE
    w = np.where(off[:, None], w / totals[:, None], w)
    # A joint named twice in a line has its weights added: such lines go through _parse_sk.
    twice = np.zeros(w.shape[0], dtype=bool)
    for a in range(pairs):
        for b in range(a + 1, pairs):
            twice |= used[:, a] & used[:, b] & (joints[:, a] == joints[:, b])
    order = np.argsort(~used, axis=1, kind="stable")  # the used pairs first, in order
    count = used.sum(axis=1)
    joints, w = np.where(used, joints, 0), np.where(used, w, 0.0)  # unused slots 0, not -0
    joints, w = np.take_along_axis(joints, order, 1), np.take_along_axis(w, order, 1)
    special = {}
    for i in np.flatnonzero(twice).tolist():
        fields = [tok.text(k) for k in rows[i]]
        try:
            special[i] = _parse_sk(fields, f"{source_name}:{lines[i] + 1}", joint_count)
        except Skin2GltfError:
            raise _Irregular from None
    k = max([int(count[~twice].max(initial=0))] + [len(p) for p, _ in special.values()])
    joints, w = joints[:, :k].copy(), w[:, :k].copy()
    renormalised = int(np.count_nonzero(off & ~twice))
    for i, (merged, changed) in special.items():
        joints[i], w[i] = 0, 0.0
        for slot, (j, x) in enumerate(merged):
            joints[i, slot], w[i, slot] = j, x
        renormalised += changed
    return joints, w, renormalised


def _corners(tok: _Tokens, corner: I64, n: I64, counts: dict[str, I64]
             ) -> tuple[I64, tuple[bool, bool]]:
    """(C, 3) 0-based (v, vt, vn) indices of the corner tokens ``corner`` of faces of ``n``
    corners each (-1 for an absent vt or vn), and the corner form; ``counts`` gives, for each
    face, how many v, vt and vn lines came before it (negative indices count back from
    there)."""
    s, e = tok.start[corner], tok.end[corner]
    slashes = np.flatnonzero(tok.data == ord("/"))
    first = np.searchsorted(slashes, s)
    per = np.searchsorted(slashes, e) - first
    if np.any(per != per[0]) or per[0] > 2:
        raise _Irregular
    cuts = [slashes[np.minimum(first + k, slashes.size - 1)] for k in range(int(per[0]))]
    bounds = [s, *cuts, e]
    parts = [(bounds[k] + (k > 0), bounds[k + 1]) for k in range(len(bounds) - 1)]
    if np.any(parts[0][1] <= parts[0][0]) or np.any(parts[-1][1] <= parts[-1][0]):
        raise _Irregular  # an empty v or last part
    has_vt = len(parts) > 1 and bool(parts[1][1][0] > parts[1][0][0])
    if len(parts) > 1 and np.any((parts[1][1] > parts[1][0]) != has_vt):
        raise _Irregular  # v/vt and v//vn mixed
    form = (has_vt, len(parts) == 3)
    out = np.full((corner.size, 3), -1, dtype=np.int64)
    for col, key in enumerate(("v", "vt", "vn")):
        if col == 0 or form[col - 1]:
            i = tok.ints(*parts[col])
            so_far = np.repeat(counts[key], n)
            r = np.where(i > 0, i - 1, so_far + i)
            if np.any(i == 0) or np.any((r < 0) | (r >= so_far)):
                raise _Irregular
            out[:, col] = r
    return out, form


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


def _parse_regular(text: str, source_name: str, joint_count: int | None) -> ObjData | None:
    """:func:`parse_obj` of a regular file (see above), or None for any other."""
    if not text.isascii():
        return None
    try:
        tok = _Tokens(text)
        return _regular_data(tok, source_name, joint_count)
    except _Irregular:
        return None


def _keyword_lines(tok: _Tokens) -> dict[str, tuple[I64, I64]]:
    """For each keyword: the first token of each of its lines, and the tokens on it."""
    line = tok.line
    first = np.flatnonzero(np.r_[True, line[1:] != line[:-1]]) if line.size else line
    count = np.diff(np.r_[first, line.size])
    start = tok.start[first]
    size = tok.end[first] - start
    head = tok.data[start]
    second = tok.data[np.minimum(start + 1, tok.data.size - 1)]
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


def _regular_data(tok: _Tokens, source_name: str, joint_count: int | None) -> ObjData:
    lines = _keyword_lines(tok)
    material_ids: dict[str, int] = {}
    uses: list[tuple[int, int]] = []  # (line, material) of each usemtl
    mtllibs: list[tuple[int, str]] = []
    events = sorted((int(tok.line[f]), key, f, c) for key in ("usemtl", "mtllib")
                    for f, c in zip(*lines[key], strict=True))
    for number, key, f, c in events:
        if c == 1:
            raise _Irregular
        name = " ".join(tok.text(k) for k in range(f + 1, f + c))
        if key == "mtllib":
            mtllibs.append((number + 1, name))
        else:
            uses.append((number, material_ids.setdefault(name, len(material_ids))))
    f_first, f_count = lines["f"]
    if f_first.size == 0 or np.any(f_count < 4):
        raise _Irregular
    v_first, v_count = lines["v"]
    sk_first, sk_count = lines["sk"]
    if sk_first.size and sk_first.size != v_first.size:
        raise _Irregular
    vs = tok.floats(_rows(tok, v_first, v_count, (3, 4, 6)))[:, :3]
    uvw = tok.floats(_rows(tok, *lines["vt"], (1, 2, 3)))
    vts = np.column_stack([uvw[:, 0], uvw[:, 1] if uvw.shape[1] > 1 else np.zeros(len(uvw))])
    vn_first, vn_count = lines["vn"]
    vns = _units(tok.floats(_rows(tok, vn_first, vn_count, (3,))), tok.line[vn_first],
                 source_name)
    joints = weights = None
    renormalised = 0
    if sk_first.size:
        joints, weights, renormalised = _weights(
            tok, _rows(tok, sk_first, sk_count, (int(sk_count[0]) - 1,)),
            tok.line[sk_first], source_name, joint_count)
    f_line = tok.line[f_first]
    counts = {k: np.searchsorted(tok.line[lines[k][0]], f_line) for k in ("v", "vt", "vn")}
    n = f_count - 1
    corner = np.repeat(f_first + 1, n) + np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    corners, form = _corners(tok, corner, n, counts)
    keys, ids = _first_use(corners)
    material = np.full(n.size, -1, dtype=np.int64)
    if uses:
        use_at, use_mat = np.array(uses, dtype=np.int64).T
        k = np.searchsorted(use_at, f_line) - 1
        material = np.where(k >= 0, use_mat[np.maximum(k, 0)], -1)
    return _assemble(source_name, vs, vts, vns, joints, weights, keys, _fans(ids, n),
                     np.repeat(material, n - 2), form, int(np.count_nonzero(n > 3)),
                     renormalised, list(material_ids), mtllibs)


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
    fast = _parse_regular(text, source_name, joint_count)
    if fast is not None:
        return fast
    return _parse_lines(split_lines(text), source_name, joint_count)


def _parse_lines(lines: list[str], source_name: str, joint_count: int | None) -> ObjData:
    """:func:`parse_obj` line by line: every check in file order, so that the first fault
    of the file is the one reported."""
    eof = f"{source_name}:{end_line(lines)}: end of file"
    vs: list[list[float]] = []
    vts: list[list[float]] = []
    vns: list[list[float]] = []
    sks: list[list[tuple[int, float]]] = []
    sk_lines: list[int] = []
    renormalised = 0
    corner_ids: dict[tuple[int, int, int], int] = {}
    tris: list[tuple[int, int, int]] = []
    form: tuple[bool, bool] | None = None
    form_line = 0
    polygons = 0
    material = -1
    material_ids: dict[str, int] = {}
    face_mats: list[int] = []
    mtllibs: list[tuple[int, str]] = []
    for number, fields, _ in data_lines(lines):
        where = f"{source_name}:{number}"
        keyword, args = fields[0], fields[1:]
        if keyword == "usemtl":
            if not args:
                raise Skin2GltfError(f"{where}: usemtl: no material name")
            name = " ".join(args)
            material = material_ids.setdefault(name, len(material_ids))
        elif keyword == "mtllib":
            if not args:
                raise Skin2GltfError(f"{where}: mtllib: no file name")
            mtllibs.append((number, " ".join(args)))
        elif keyword == "v":
            if len(args) not in (3, 4, 6):
                raise Skin2GltfError(
                    f"{where}: v: expected 3 coordinates 'x y z' (or 'x y z w', 'x y z r g b'), "
                    f"found {words.count(len(args), 'field')}"
                )
            vs.append(parse_floats(args, where, V_NAMES[len(args)])[:3])
        elif keyword == "vt":
            if not 1 <= len(args) <= 3:
                raise Skin2GltfError(
                    f"{where}: vt: expected 'u v' (or 'u', 'u v w'), found "
                    f"{words.count(len(args), 'field')}"
                )
            uvw = parse_floats(args, where, ("vt: u", "vt: v", "vt: w")[: len(args)])
            vts.append([uvw[0], uvw[1] if len(uvw) > 1 else 0.0])
        elif keyword == "vn":
            if len(args) != 3:
                raise Skin2GltfError(
                    f"{where}: vn: expected 3 components 'x y z', found "
                    f"{words.count(len(args), 'field')}"
                )
            n = parse_floats(args, where, ("vn: x", "vn: y", "vn: z"))
            vns.append(unit(n, f"{where}: vn: zero-length normal"))
        elif keyword == "sk":
            pairs, changed = _parse_sk(args, where, joint_count)
            renormalised += changed
            sks.append(pairs)
            sk_lines.append(number)
        elif keyword == "f":
            if len(args) < 3:
                raise Skin2GltfError(
                    f"{where}: f: a face needs at least 3 corners, found {len(args)}"
                )
            ids = []
            for token in args:
                parts = token.split("/")
                n_parts = len(parts)
                if n_parts > 3 or parts[0] == "" or parts[-1] == "":
                    raise Skin2GltfError(
                        f"{where}: f: corner {token!r} is not v, v/vt, v//vn or v/vt/vn"
                    )
                vi = _index(parts[0], len(vs), where, "vertex", "v")
                has_vt = n_parts > 1 and parts[1] != ""
                has_vn = n_parts == 3
                ti = _index(parts[1], len(vts), where, "texture", "vt") if has_vt else -1
                ni = _index(parts[2], len(vns), where, "normal", "vn") if has_vn else -1
                if form is None:
                    form, form_line = (has_vt, has_vn), number
                elif form[0] != has_vt or form[1] != has_vn:
                    raise Skin2GltfError(
                        f"{where}: f: corner {token!r} is {_corner_form(has_vt, has_vn)} but "
                        f"the faces before it (from line {form_line}) are "
                        f"{_corner_form(*form)}; glTF needs the same attributes on every vertex"
                    )
                ids.append(corner_ids.setdefault((vi, ti, ni), len(corner_ids)))
            polygons += len(ids) > 3
            tris.extend((ids[0], ids[k], ids[k + 1]) for k in range(1, len(ids) - 1))
            face_mats.extend([material] * (len(ids) - 2))
    if not tris:
        raise Skin2GltfError(f"{eof}: no faces (f lines)")
    if len(sks) > len(vs):
        raise Skin2GltfError(
            f"{source_name}:{sk_lines[len(vs)]}: sk line {len(vs) + 1} has no v line "
            f"({words.count(len(sks), 'sk line')} for {words.count(len(vs), 'v line')})"
        )
    if sks and len(sks) < len(vs):
        raise Skin2GltfError(f"{eof}: {words.count(len(sks), 'sk line')} for "
                             f"{words.count(len(vs), 'v line')}")

    keys = np.array(list(corner_ids), dtype=np.int64).reshape(-1, 3)
    joints = weights = None
    if sks:
        k = max(len(p) for p in sks)
        joints = np.zeros((len(vs), k), dtype=np.int64)
        weights = np.zeros((len(vs), k), dtype=np.float64)
        for i, pairs in enumerate(sks):
            for slot, (j, w) in enumerate(pairs):
                joints[i, slot], weights[i, slot] = j, w
    return _assemble(
        source_name, np.array(vs, dtype=np.float64).reshape(-1, 3),
        np.array(vts, dtype=np.float64).reshape(-1, 2),
        np.array(vns, dtype=np.float64).reshape(-1, 3), joints, weights, keys,
        np.array(tris, dtype=np.int64).reshape(-1, 3), np.array(face_mats, dtype=np.int64),
        form, polygons, renormalised, list(material_ids), mtllibs)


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
