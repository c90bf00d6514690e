"""One glTF mesh primitive read into a :class:`~skin2gltf.rig.Mesh`: its triangles, vertex
attributes (float, normalised or quantized integers, or Draco-compressed), joints and weights,
and morph targets.

The reader of the rig (:mod:`skin2gltf.io.gltf_read`) places the mesh (its node, skin and
glTF mesh); everything here is said of the primitive's JSON pointer.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import Skin2GltfError
from ..rig import Mesh
from .gltf_document import (
    ANY_NORM,
    ANY_SMALL_INT,
    FLOAT_ONLY,
    INDEX,
    JOINT,
    UNORM,
    GltfDocument,
    is_int,
)
from .gltf_draco import decode_draco

TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 4, 5, 6
_DRACO = "KHR_draco_mesh_compression"
_SET = re.compile(r"(?:JOINTS|WEIGHTS)_(\d+)")
_MAIN = ("POSITION", "NORMAL", "TEXCOORD_0")
#: BYTE and SHORT, not normalized: what KHR_mesh_quantization adds for morph position deltas.
_SIGNED_INT = frozenset({(5120, False), (5122, False)})


def read_primitive(doc: GltfDocument, pp: str, name: str, joint_count: int | None,
                   notes: list[str], repairs: list[str]) -> Mesh | None:
    """The primitive at ``pp`` as a :class:`Mesh` named ``name`` (its placement is set by the
    caller), skinned when ``joint_count`` is given (its skin's joint count); None when it is
    not made of triangles (points, lines), which is noted in ``notes``. What is repaired (unused
    joint slots naming joints beyond the skin) is said in ``repairs``."""
    prim = doc.at(pp)
    attrs = doc.get(pp, "attributes", dict)
    ap = f"{pp}/attributes"
    mode = prim.get("mode", TRIANGLES)
    if not is_int(mode) or not 0 <= mode <= 6:
        raise doc.fail(f"{pp}/mode", f"{mode!r} is not a primitive mode (0 to 6)")
    if mode not in (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN):
        notes.append(f"{pp}: points or lines (mode {mode}) are not carried over; skipped")
        return None
    if "POSITION" not in attrs:
        raise doc.fail(ap, "has no POSITION")
    for key in attrs:
        doc.index(ap, key, "accessors")
    ext = doc.get(pp, "extensions", dict)
    targets_list = prim.get("targets")
    if isinstance(targets_list, list):
        doc.charge("morph_targets", len(targets_list), f"{pp}/targets")
    draco = _draco(doc, pp, prim, attrs) if isinstance(ext, dict) and _DRACO in ext else None
    count = doc.at(f"/accessors/{attrs['POSITION']}").get("count")
    if draco is None and is_int(count) and count == 0:
        raise doc.fail(pp, f"has no vertices (POSITION accessor {attrs['POSITION']} is empty)")

    read = _Attributes(doc, pp, attrs, draco)
    pos = read("POSITION", (3,))
    assert pos is not None
    v = read.vertices = pos.shape[0]
    if draco is None:
        doc.charge("vertices", v, f"{ap}/POSITION")
    if v == 0:
        raise doc.fail(pp, "has no vertices")
    normals = read("NORMAL", (3,))
    uvs = read("TEXCOORD_0", (2,))
    extra = _other_attributes(read, attrs)
    joints, weights = _influences(doc, read, pp, joint_count, notes, repairs)
    targets = _morph_targets(doc, read, pp, draco, notes)
    if draco is not None:
        faces = draco["faces"]
    else:
        faces = _triangles(doc, pp, prim, mode, v)
        doc.charge("triangles", faces.shape[0], f"{pp}/indices" if "indices" in prim
                   else f"{ap}/POSITION")
    material = primitive_material(doc, pp, prim)
    extras = {k: prim[k] for k in ("extras",) if k in prim}
    other_ext = {k: e for k, e in (ext or {}).items() if k != _DRACO}
    if other_ext:
        extras["extensions"] = other_ext
    try:
        return Mesh(name, pos, faces, joints, weights, normals=normals, uvs=uvs,
                    skin=0 if joint_count is not None else None, node=0, material=material,
                    attributes=extra, targets=targets, extras=extras)
    except Skin2GltfError as e:
        raise e.within(doc.place(pp)) from None


def primitive_material(doc: GltfDocument, pp: str, prim: dict) -> int | None:
    """The material index of primitive ``prim`` (at ``pp``), or None; checked to be an
    integer (the caller checks it against the materials)."""
    material = prim.get("material")
    if material is not None and not is_int(material):
        raise doc.fail(f"{pp}/material", f"{material!r} is not a valid materials index")
    return material


def _draco(doc: GltfDocument, pp: str, prim: dict, attrs: dict) -> dict:
    """The Draco data of primitive ``prim`` (see :func:`~skin2gltf.io.gltf_draco.decode_draco`).

    The vertices and triangles its accessors declare are counted against the limits and the
    decoded bytes first, before DracoPy decodes (and allocates) anything."""
    count = doc.at(f"/accessors/{attrs['POSITION']}").get("count")
    if is_int(count):
        doc.charge("vertices", count, f"{pp}/attributes/POSITION")
        doc.charge("decoded_bytes", count * 8 * 4 * len(attrs), f"{pp}/attributes/POSITION")
    if "indices" in prim:
        n = doc.at(f"/accessors/{doc.index(pp, 'indices', 'accessors')}").get("count")
        if is_int(n):
            doc.charge("triangles", n // 3, f"{pp}/indices")
            doc.charge("decoded_bytes", n * 8, f"{pp}/indices")
    return decode_draco(doc, pp, attrs)


class _Attributes:
    """Reads the vertex attributes of the primitive at ``pp`` (and its morph targets' deltas):
    from the Draco data when it holds them, else from their accessors, in the formats glTF
    (and ``KHR_mesh_quantization``) allows each; every one checked to hold one value for each
    of :attr:`vertices` (once that is known) and given as float64 (joints as int64)."""

    def __init__(self, doc: GltfDocument, pp: str, attrs: dict,
                 draco: dict | None) -> None:
        self.doc, self.pp, self.attrs, self.draco = doc, pp, attrs, draco
        self.ap = f"{pp}/attributes"
        self.quantized = quantized = "KHR_mesh_quantization" in doc.extensions
        self.q_any = q_any = ANY_SMALL_INT if quantized else frozenset()
        self.formats = {
            "POSITION": FLOAT_ONLY | q_any,
            "NORMAL": FLOAT_ONLY | (frozenset({(5120, True), (5122, True)}) if quantized
                                    else frozenset()),
            "TANGENT": FLOAT_ONLY | (frozenset({(5120, True), (5122, True)}) if quantized
                                     else frozenset()),
            "TEXCOORD": FLOAT_ONLY | UNORM | q_any,
            "COLOR": FLOAT_ONLY | UNORM,
            "JOINTS": JOINT,
            "WEIGHTS": FLOAT_ONLY | UNORM,
        }
        self.vertices = -1

    def __call__(self, key: str, widths: tuple[int, ...], where: str | None = None,
                 acc: dict | None = None) -> np.ndarray | None:
        """Attribute ``key`` (None when absent) of ``widths`` components; with ``where`` and
        ``acc``, the delta ``key`` of the morph target at ``where`` whose attributes are
        ``acc``."""
        doc, ap = self.doc, self.ap
        where = ap if where is None else where
        acc = self.attrs if acc is None else acc
        if key not in acc:
            return None
        if self.draco is not None and where == ap and key in self.draco:
            a = self.draco[key]
            if a.ndim != 2 or a.shape[1] not in widths:
                raise doc.fail(f"{self.pp}/extensions/{_DRACO}/attributes/{key}",
                               f"the Draco attribute has {a.shape[-1]} components; {key} "
                               f"takes {' or '.join(map(str, widths))}")
        else:
            kind = key.split("_")[0]
            allowed = self.formats.get(kind, FLOAT_ONLY | ANY_NORM | self.q_any)
            if where != ap:  # morph target deltas (position deltas also as signed ints)
                allowed = FLOAT_ONLY | (ANY_NORM | (_SIGNED_INT if key == "POSITION" else
                                                    frozenset()) if self.quantized
                                        else frozenset())
            types = tuple("SCALAR" if w == 1 else f"VEC{w}" for w in widths)
            a = doc.accessor(acc[key], f"{where}/{key}", types, allowed)
        v = self.vertices
        if v >= 0 and a.shape[0] != v:
            raise doc.fail(f"{where}/{key}", f"accessor {acc[key]} holds {a.shape[0]} values "
                           f"for {v} vertices")
        return a if key.startswith("JOINTS_") else a.astype(np.float64, copy=False)


def _other_attributes(read: _Attributes, attrs: dict) -> dict[str, np.ndarray]:
    """Every attribute but positions, normals, the first UVs and the joints and weights
    (tangents, colours, further UVs, custom ``_NAME`` ones), by name."""
    extra: dict[str, np.ndarray] = {}
    for key in attrs:
        if key in _MAIN or _SET.fullmatch(key):
            continue
        widths = {"TANGENT": (4,), "COLOR": (3, 4), "TEXCOORD": (2,)}.get(
            key.split("_")[0], (1, 2, 3, 4))
        a = read(key, widths)
        assert a is not None
        extra[key] = a
    return extra


def _influences(doc: GltfDocument, read: _Attributes, pp: str, joint_count: int | None,
                notes: list[str], repairs: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(V, 4 * sets) int64 joints and float64 weights of a primitive skinned by a skin of
    ``joint_count`` joints, every JOINTS_n/WEIGHTS_n set joined; (V, 0) of each when it is not
    skinned. A joint beyond the skin with a zero weight is set to joint 0 (a repair); with a
    weight, refused."""
    attrs, ap, v = read.attrs, read.ap, read.vertices
    numbers = [int(m.group(1)) for m in map(_SET.fullmatch, attrs) if m]
    if joint_count is None:
        if numbers:
            notes.append(f"{pp}: has JOINTS/WEIGHTS but its node has no skin; drawn rigid")
        return np.zeros((v, 0), dtype=np.int64), np.zeros((v, 0))
    sets = []
    padded = 0
    for k in range(max(numbers) + 1 if numbers else 0):
        for key in (f"JOINTS_{k}", f"WEIGHTS_{k}"):
            if key not in attrs:
                raise doc.fail(ap, f"has no {key} (JOINTS_n and WEIGHTS_n come in pairs "
                               "numbered from 0)")
        j, w = read(f"JOINTS_{k}", (4,)), read(f"WEIGHTS_{k}", (4,))
        assert j is not None and w is not None
        j = j.astype(np.int64, copy=False)  # decoded for this use only: zeroed in place
        bad = (j >= joint_count) & (w != 0.0)
        if np.any(bad):
            vi = int(np.argwhere(bad)[0][0])
            raise doc.fail(f"{ap}/JOINTS_{k}", f"vertex {vi} uses joint {int(j[bad][0])}, "
                           f"but the skin has {joint_count} joints")
        padded += int(np.count_nonzero((j >= joint_count) & (w == 0.0)))
        j[w == 0.0] = 0
        sets.append((j, w))
    if not sets:
        raise doc.fail(ap, "has no JOINTS_0/WEIGHTS_0")
    if padded:
        repairs.append(f"{pp}: {padded} unused joint slots named joints beyond the skin's "
                       f"{joint_count}; set to joint 0")
    joints = sets[0][0] if len(sets) == 1 else np.concatenate([s[0] for s in sets], axis=1)
    weights = sets[0][1] if len(sets) == 1 else np.concatenate([s[1] for s in sets], axis=1)
    return joints, weights


def _morph_targets(doc: GltfDocument, read: _Attributes, pp: str, draco: dict | None,
                   notes: list[str]) -> list[dict[str, np.ndarray]]:
    """The primitive's morph targets: each its POSITION, NORMAL and TANGENT deltas (V, 3);
    other target attributes are noted and left out."""
    targets = []
    for t_i, tg in enumerate(doc.get(pp, "targets", list)):
        tpp = f"{pp}/targets/{t_i}"
        if not isinstance(tg, dict):
            raise doc.fail(tpp, "expected an object")
        delta = {}
        for key in tg:
            doc.index(tpp, key, "accessors")
            if key not in ("POSITION", "NORMAL", "TANGENT"):
                notes.append(f"{tpp}: morph target attribute {key} is not carried over")
                continue
            if draco is not None and ("target", t_i, key) in draco:
                delta[key] = draco["target", t_i, key]
            else:
                a = read(key, (3,), where=tpp, acc=tg)
                assert a is not None
                delta[key] = a
        targets.append(delta)
    return targets


def _triangles(doc: GltfDocument, pointer: str, prim: dict, mode: int,
               vertex_count: int) -> np.ndarray:
    """(T, 3) vertex indices of the triangles (a list, strip or fan) of primitive ``prim``."""
    if "indices" in prim:
        i = doc.index(pointer, "indices", "accessors")
        idx = doc.accessor(i, f"{pointer}/indices", ("SCALAR",), INDEX).reshape(-1)
    else:
        idx = np.arange(vertex_count, dtype=np.int64)
    if idx.size and idx.max() >= vertex_count:
        raise doc.fail(f"{pointer}/indices", f"an index is not below the vertex count "
                       f"{vertex_count}")
    if mode == TRIANGLES:
        if idx.size % 3:
            where = f"{pointer}/indices" if "indices" in prim else f"{pointer}/attributes"
            raise doc.fail(where, f"{idx.size} {'indices' if 'indices' in prim else 'vertices'}"
                           " do not make whole triangles")
        return idx.reshape(-1, 3)
    if mode == TRIANGLE_STRIP:
        k = np.arange(max(idx.size - 2, 0))
        odd = k % 2 == 1
        a, b = idx[k], idx[k + 1]
        return np.column_stack([np.where(odd, b, a), np.where(odd, a, b), idx[k + 2]])
    return np.column_stack([np.full(max(idx.size - 2, 0), idx[0] if idx.size else 0),
                            idx[1:-1], idx[2:]]).astype(np.int64)

