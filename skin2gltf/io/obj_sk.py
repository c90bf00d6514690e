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
    lines = split_lines(text)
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
    # Output vertices follow the v lines (the split copies of one v together, in first-use
    # order), so that a mesh written by write_obj reads back in the same order.
    order = np.argsort(keys[:, 0], kind="stable")
    keys = keys[order]
    new_id = np.empty_like(order)
    new_id[order] = np.arange(order.size)
    used_v = np.unique(keys[:, 0])
    positions = np.array(vs, dtype=np.float64)[keys[:, 0]]
    uvs = normals = joints = weights = None
    if form is not None and form[0]:
        uvs = np.array(vts, dtype=np.float64)[keys[:, 1]]
        uvs[:, 1] = 1.0 - uvs[:, 1]
    if form is not None and form[1]:
        normals = np.array(vns, dtype=np.float64)[keys[:, 2]]
    if sks:
        k = max(len(p) for p in sks)
        j_all = np.zeros((len(vs), k), dtype=np.int64)
        w_all = np.zeros((len(vs), k), dtype=np.float64)
        for i, pairs in enumerate(sks):
            for slot, (j, w) in enumerate(pairs):
                j_all[i, slot], w_all[i, slot] = j, w
        joints, weights = j_all[keys[:, 0]], w_all[keys[:, 0]]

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
        faces=new_id[np.array(tris, dtype=np.int64).reshape(-1, 3)],
        normals=normals,
        uvs=uvs,
        joints=joints,
        weights=weights,
        notes=notes,
        face_materials=np.array(face_mats, dtype=np.int64),
        material_names=list(material_ids),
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
