"""glTF for delivery: ``KHR_mesh_quantization`` geometry in ``EXT_meshopt_compression`` buffer
views (``convert --compress``).

Knows the bytes only; what is quantized how finely is chosen in :mod:`skin2gltf.compress` and
comes in as an :class:`Encoding` (the integers from :mod:`skin2gltf.quantized`). The document
is :mod:`skin2gltf.io.gltf_write`'s (every node, mesh, material, texture, image, clip, name
and extra as the plain writer writes them), built
with :class:`CompressedBuilder`, which writes:

* skinned positions as unsigned shorts on the grid of ``encoding.geometry`` (8-byte rows), the
  grid folded into the inverse bind matrices (``IBM @ D``; glTF ignores a skinned mesh node's
  transform); a rigid mesh's positions on its own grid, its mesh moved to a new node below its
  node that carries the grid as translation and scale (a rigid mesh with morph targets: the
  grid folded into its own node's transform when that node has no children and no moving
  channel, else float positions);
* normals and tangents through the OCTAHEDRAL filter (normalized bytes); texture coordinates
  used by a material's textures as normalized unsigned shorts of ``uv_bits`` bits, dequantized
  by a ``KHR_texture_transform`` on every textureInfo of that set (composed with one already
  there); joints as unsigned bytes or shorts, weights as normalized bytes or shorts summing to
  exactly 1; morph position deltas as whole steps of the grid (signed shorts);
* rotation keys through the QUATERNION filter, translation and scale keys through the
  EXPONENTIAL filter (when ``encoding`` asks), other keys as the plain writer stores them;
* every vertex attribute, index list, key list and inverse bind matrix compressed (modes
  ATTRIBUTES, TRIANGLES), the vertices reordered for the GPU's vertex cache and fetch
  (``meshopt.reorder_mesh``, the same order for every attribute and morph target). Images stay
  as they are.

Buffers: the first holds the compressed views and the images (the GLB's BIN chunk, or the
``.bin``); the second is the fallback with no data (``"fallback": true``), which the compressed
views' plain ``byteOffset``/``byteLength`` point into. A file whose uncompressed data is nowhere
can only be read with a decoder, so ``EXT_meshopt_compression`` is required, as are
``KHR_mesh_quantization`` and, when it dequantizes texture coordinates, ``KHR_texture_transform``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .. import quat
from ..quantized import SKINNED, Geometry, PositionGrid
from ..rig import Mesh, Rig
from ..skinning import limit_influences
from .gltf_json import json_entries
from .gltf_write import (
    ARRAY_BUFFER,
    ELEMENT_ARRAY_BUFFER,
    BufferBuilder,
    built_document,
    float32_values,
    index_dtype,
)

MESHOPT = "EXT_meshopt_compression"
QUANTIZATION = "KHR_mesh_quantization"
TEXTURE_TRANSFORM = "KHR_texture_transform"
_BYTE, _UBYTE, _SHORT, _USHORT, _FLOAT = 5120, 5121, 5122, 5123, 5126
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


@dataclass(frozen=True)
class Encoding:
    """What the compressed file stores how.

    geometry : positions' grids and weights' bits (:func:`skin2gltf.compress.choose_geometry`).
    normal_bits : bits of the octahedral normals and tangents (stored in bytes: at most 8).
    uv_bits : bits of texture coordinates (stored in unsigned shorts).
    rotation_bits : bits of the QUATERNION filter for rotation keys (None: no filter).
    exp_bits : mantissa bits of the EXPONENTIAL filter for translation and scale keys (None:
        float32).
    """

    geometry: Geometry
    normal_bits: int = 8
    uv_bits: int = 12
    rotation_bits: int | None = 16
    exp_bits: int | None = 16


# --- keys ----------------------------------------------------------------------------------------


#: How far from unit length a rotation key may be for the QUATERNION filter, which decodes unit
#: quaternions only: int16 keys (:func:`skin2gltf.quantize.snorm16_rotations`) are within
#: 5e-5; keys further off are played as they are (three.js scales by them) and keep their form.
UNIT_LENGTH = 1e-4


def _is_unit(values: np.ndarray) -> bool:
    return values.ndim == 2 and values.shape[1] == 4 and bool(
        np.all(np.abs(np.linalg.norm(values, axis=1) - 1.0) < UNIT_LENGTH))


def filtered_keys(path: str, flat: np.ndarray, encoding: Encoding
                  ) -> tuple[np.ndarray, str, int, bool] | None:
    """Key values ``flat`` of ``path`` as a filter stores them: (rows of bytes, filter name,
    component type, normalized), or None where no filter applies."""
    import meshopt

    if path == "rotation" and encoding.rotation_bits and _is_unit(flat):
        q = flat / np.linalg.norm(flat, axis=1, keepdims=True)
        return meshopt.encode_filter_quat(q, 8, encoding.rotation_bits), "QUATERNION", _SHORT, True
    if path in ("translation", "scale") and encoding.exp_bits and flat.ndim == 2:
        rows = meshopt.encode_filter_exp(flat, encoding.exp_bits, "SharedComponent")
        return rows, "EXPONENTIAL", _FLOAT, False
    return None


def _decode_filtered(rows: np.ndarray, name: str) -> np.ndarray:
    import meshopt

    data = meshopt.encode_gltf_buffer(rows, "ATTRIBUTES")
    out = meshopt.decode_gltf_buffer(data, rows.shape[0], rows.shape[1], "ATTRIBUTES", name)
    if name == "QUATERNION":
        return out.view("<i2").astype(np.float64) / 32767.0
    return out.view("<f4").astype(np.float64)


def decoded_keys(rig: Rig, encoding: Encoding) -> Rig:
    """``rig`` as a viewer decodes the compressed file's nodes and keys: rest transforms as
    written (:func:`written_rest`), key times in float32, rotations made continuous (as
    written) and through their filter, translations and scales through theirs, the rest in
    float32 (weights as the plain writer stores them). Each channel is written on its own key
    times (:func:`skin2gltf.deliver.prepare` has put those of a clip on shared ones where that
    pays: :func:`skin2gltf.quantized.shared_key_times`)."""
    rig = written_rest(rig)
    clips = []
    for a in rig.animations:
        channels = []
        for c in a.channels:
            values = c.values
            if c.path == "rotation" and c.interpolation != "CUBICSPLINE":
                values = quat.make_continuous(values, axis=0)
            flat = values.reshape(-1) if c.path == "weights" else values.reshape(
                -1, values.shape[-1])
            f = filtered_keys(c.path, flat, encoding)
            out = _decode_filtered(f[0], f[1]) if f is not None else flat.astype("<f4")
            channels.append(replace(c, times=c.times.astype("<f4").astype(np.float64),
                                    values=np.asarray(out, np.float64).reshape(values.shape)))
        clips.append(replace(a, channels=channels))
    return replace(rig, animations=clips)


# --- node transforms ----------------------------------------------------------------------------

#: Significant digits a node's rest translation, rotation and scale are written with; and the
#: fraction of a vector's largest component under which a component is written as 0.
REST_DIGITS = 7
REST_TINY = 1e-7


def _short_rows(a: np.ndarray) -> np.ndarray:
    """(N, C) vectors as written: components under :data:`REST_TINY` of their vector's
    largest made 0, the others rounded to :data:`REST_DIGITS` significant digits (about
    float32's precision: a joint turns by under 1e-7 rad, and moves as little)."""
    big = np.abs(a).max(axis=1, keepdims=True)
    kept = np.where(np.abs(a) < REST_TINY * big, 0.0, a)
    return np.array([[float(f"{x:.{REST_DIGITS}g}") for x in row] for row in kept.tolist()]
                    ).reshape(a.shape)


def written_rest(rig: Rig) -> Rig:
    """``rig`` with every node's rest transform as the compressed file writes it
    (:func:`_short_rows`): tiny components gone and fewer digits, a shorter JSON (RobotExpressive
    carries components such as 1e-18 and -4e-41 beside ones of 1e-3)."""
    sk = rig.skeleton
    if not len(sk):
        return rig
    short = replace(sk, translations=_short_rows(sk.translations),
                    rotations=_short_rows(sk.rotations), scales=_short_rows(sk.scales))
    return replace(rig, skeleton=short)


# --- texture coordinates ------------------------------------------------------------------------


def _texture_infos(material: dict) -> list[dict]:
    """Every textureInfo of a material (core and extensions): a dict under a key ending in
    ``Texture`` with an ``index``."""
    return [v for k, v in json_entries(material)
            if k.endswith("Texture") and isinstance(v, dict) and "index" in v]


def _info_set(info: dict) -> int:
    ext = info.get("extensions", {}).get(TEXTURE_TRANSFORM, {})
    return int(ext.get("texCoord", info.get("texCoord", 0)))


def _uv_arrays(mesh: Mesh) -> dict[int, np.ndarray]:
    out = {0: mesh.uvs} if mesh.uvs is not None else {}
    for key, a in mesh.attributes.items():
        if key.startswith("TEXCOORD_") and key[9:].isdigit() and a.shape[1] == 2:
            out[int(key[9:])] = a
    return out


def uv_ranges(rig: Rig) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
    """(material, set) -> (low, high) corners of the texture coordinates of that set over every
    primitive of that material, for each set that one of the material's textures reads."""
    sets = {i: {_info_set(t) for t in _texture_infos(m)}
            for i, m in enumerate(rig.scene.materials)}
    ranges: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    for m in rig.meshes:
        if m.material is None or m.material not in sets:
            continue
        for n, uv in _uv_arrays(m).items():
            if n not in sets[m.material] or not uv.size:
                continue
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            if (m.material, n) in ranges:
                a, b = ranges[(m.material, n)]
                lo, hi = np.minimum(lo, a), np.maximum(hi, b)
            ranges[(m.material, n)] = (lo, hi)
    return ranges


def _uv_step(lo: np.ndarray, hi: np.ndarray, bits: int) -> np.ndarray:
    span = np.where(hi > lo, hi - lo, 1.0)
    return span / (2**bits - 1)


def _with_uv_transforms(rig: Rig, ranges: dict, bits: int) -> Rig:
    """The rig's materials with each textureInfo of a quantized set dequantizing it: its
    ``KHR_texture_transform`` (offset o, rotation r, scale s; identity if none) composed with
    ``uv = low + step * 65535 * c``: offset ``o + R(r) (s * low)``, scale ``s * step * 65535``."""
    import copy

    materials = copy.deepcopy(rig.scene.materials)
    for (mi, n), (lo, hi) in ranges.items():
        step = _uv_step(lo, hi, bits) * 65535.0
        for info in _texture_infos(materials[mi]):
            if _info_set(info) != n:
                continue
            ext = info.setdefault("extensions", {}).setdefault(TEXTURE_TRANSFORM, {})
            o = np.asarray(ext.get("offset", [0.0, 0.0]), np.float64)
            s = np.asarray(ext.get("scale", [1.0, 1.0]), np.float64)
            r = float(ext.get("rotation", 0.0))
            rot = np.array([[math.cos(r), math.sin(r)], [-math.sin(r), math.cos(r)]])
            ext["offset"] = (o + rot @ (s * lo)).tolist()
            ext["scale"] = (s * step).tolist()
    return replace(rig, scene=replace(rig.scene, materials=materials))


# --- the buffer ----------------------------------------------------------------------------------


def _rows(a: np.ndarray, stride: int) -> np.ndarray:
    """(V, ...) array as (V, stride) bytes, zero-padded at the end of each row."""
    a = np.ascontiguousarray(a)
    raw = a.view(np.uint8).reshape(a.shape[0], -1)
    if raw.shape[1] == stride:
        return raw
    out = np.zeros((a.shape[0], stride), np.uint8)
    out[:, :raw.shape[1]] = raw
    return out


def _padded_rows(a: np.ndarray) -> np.ndarray:
    """An array's bytes zero-padded to a multiple of 4, as (N, 4) rows."""
    raw = np.ascontiguousarray(a).view(np.uint8).reshape(-1)
    return np.pad(raw, (0, (-raw.size) % 4)).reshape(-1, 4)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v[:, :3], axis=1, keepdims=True)
    out = np.array(v, np.float64)
    out[:, :3] = np.where(n > 0, v[:, :3] / np.where(n > 0, n, 1.0), [0.0, 0.0, 1.0])
    return out


@dataclass
class _Stream:
    """One vertex attribute of a primitive as it is stored: (V, stride) bytes a vertex, and
    what its accessor says of them (``values``: the elements, for min and max)."""

    rows: np.ndarray
    component: int
    width: int
    normalized: bool = False
    values: np.ndarray | None = None
    filter_name: str | None = None


def _plain(a: np.ndarray, what: str, minmax: bool = False) -> _Stream:
    f = float32_values(a, what)
    return _Stream(_rows(f, 4 * f.shape[1]), _FLOAT, f.shape[1], values=f if minmax else None)


class CompressedBuilder(BufferBuilder):
    """A :class:`~skin2gltf.io.gltf_write.BufferBuilder` that writes the encoding of the module
    (see there): its ``size`` and parts are the first buffer's (compressed views and images);
    :attr:`fallback_size` the second's. Accessors of one kind (target, row size, filter) share
    one compressed view (their rows one after the other), made by :meth:`finish`."""

    def __init__(self, doc: dict, rig: Rig, encoding: Encoding,
                 ranges: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]) -> None:
        super().__init__(doc)
        self.encoding = encoding
        self.ranges = ranges
        self.fallback_size = 0
        self.index_of = {id(m): k for k, m in enumerate(rig.meshes)}
        self.rigid_grids: dict[int, PositionGrid] = {}  # POSITION accessor -> its grid
        self.skinned = {m.skin for m in rig.meshes if m.skin is not None}
        self.pools: dict[tuple, tuple[int, list[np.ndarray]]] = {}  # kind -> (view, rows)
        # The plain writer drops these lists from a document whose buffer is empty, which
        # this one's is until the pools are compressed.
        self.lists = {k: doc[k] for k in ("bufferViews", "accessors")}
        self._offset = 0  # byte offset in its view of the accessor being made
        self._ibm_next = False  # the next accessor holds a skin's inverse bind matrices
        self._ibms: dict[bytes, int] = {}  # their float32 bytes -> accessor

    # -- views: pooled and compressed where meshopt takes the rows, plain otherwise

    def view(self, raw: bytes | np.ndarray, target: int | None = None,
             stride: int | None = None, filter_name: str | None = None) -> int:
        """The view of ``raw`` (an array of rows, or bytes kept plain, e.g. an image); the
        accessor's offset in it is left in ``_offset``. Rows of one target, size and filter
        share a view whatever they are: the codec codes each element against the one before
        it, so joining two streams costs about one element, where a view of its own costs
        some 200 bytes of JSON and a 32-byte tail."""
        self._offset = 0
        if isinstance(raw, np.ndarray) and raw.size:
            stride = stride or raw.nbytes // raw.shape[0]
            if target == ELEMENT_ARRAY_BUFFER or (stride % 4 == 0 and stride <= 256):
                return self._pooled(raw, stride, target, filter_name)
            if target is None:  # keys in bytes or shorts (morph weights): 4 bytes a row
                return self._pooled(_padded_rows(raw), 4, None, None)
        return super().view(raw, target)

    def _pooled(self, raw: np.ndarray, stride: int, target: int | None,
                filter_name: str | None) -> int:
        kind = (target, stride, filter_name)
        if kind not in self.pools:
            self.doc["bufferViews"].append({})
            self.pools[kind] = (len(self.doc["bufferViews"]) - 1, [])
        view, rows = self.pools[kind]
        self._offset = sum(r.nbytes for r in rows)
        rows.append(raw.reshape(-1) if target == ELEMENT_ARRAY_BUFFER else _rows(raw, stride))
        return view

    def accessor(self, data: np.ndarray, **options) -> int:
        """An accessor over ``data`` (pooled); skins with the same inverse bind matrices share
        one (RobotExpressive's two skins of the same 43 joints)."""
        ibm, self._ibm_next = self._ibm_next, False
        key = np.ascontiguousarray(data).tobytes() if ibm else b""
        if ibm and key in self._ibms:
            return self._ibms[key]
        index = super().accessor(data, **options)
        if self._offset:
            self.doc["accessors"][index]["byteOffset"] = self._offset
        if ibm:
            self._ibms[key] = index
        return index

    def _attribute(self, stream: _Stream, target: int | None = ARRAY_BUFFER) -> int:
        """An accessor over ``stream``'s rows."""
        view = self.view(stream.rows, target, stream.rows.shape[1], stream.filter_name)
        acc = {"bufferView": view, "componentType": stream.component,
               "count": int(stream.rows.shape[0]), "type": _TYPE[stream.width]}
        if self._offset:
            acc["byteOffset"] = self._offset
        if stream.normalized:
            acc["normalized"] = True
        if stream.values is not None:
            acc["min"] = stream.values.min(axis=0).tolist()
            acc["max"] = stream.values.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def _compress_pools(self) -> None:
        import meshopt

        for (target, stride, filter_name), (view, rows) in self.pools.items():
            raw = np.concatenate(rows)
            if target == ELEMENT_ARRAY_BUFFER:
                data, mode, count = meshopt.encode_gltf_buffer(raw, "TRIANGLES"), "TRIANGLES", \
                    raw.size
            else:
                data, mode, count = meshopt.encode_gltf_buffer(raw, "ATTRIBUTES"), "ATTRIBUTES", \
                    raw.shape[0]
            pad = (-self.size) % 4
            self.parts.append(b"\0" * pad + data)
            self.size += pad
            ext = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data),
                   "byteStride": stride, "mode": mode, "count": int(count)}
            if filter_name:
                ext["filter"] = filter_name
            self.size += len(data)
            self.fallback_size += (-self.fallback_size) % 4
            entry = self.doc["bufferViews"][view]
            entry.update({"buffer": 1, "byteOffset": self.fallback_size,
                          "byteLength": int(raw.nbytes)})
            if target == ARRAY_BUFFER:
                entry["byteStride"] = stride
            if target is not None:
                entry["target"] = target
            entry["extensions"] = {MESHOPT: ext}
            self.fallback_size += raw.nbytes

    # -- the three parts the plain writer asks its builder for

    def inverse_binds(self, skin_index: int, matrices: np.ndarray) -> np.ndarray:
        self._ibm_next = True  # the plain writer makes their accessor next
        grid = self.encoding.geometry.grids.get(SKINNED)
        if grid is None or skin_index not in self.skinned:
            return matrices
        return matrices @ grid.matrix()

    def key_output(self, path: str, flat: np.ndarray, who: str) -> int:
        f = filtered_keys(path, flat, self.encoding)
        if f is None:
            return super().key_output(path, flat, who)
        rows, name, component, normalized = f
        key = ("filtered", name, rows.tobytes())
        if key not in self._outputs:
            width = 4 if name == "QUATERNION" else flat.shape[1]
            self._outputs[key] = self._attribute(
                _Stream(rows, component, width, normalized, filter_name=name), target=None)
        return self._outputs[key]

    def primitive(self, mesh: Mesh, color_weights: bool, max_influences: int,
                  joint_type: np.dtype | None) -> dict:
        """The primitive's JSON: its streams welded (vertices alike in every stored byte are
        one) and in the order :func:`_reordered` gives."""
        k = self.index_of[id(mesh)]
        grid = self.encoding.geometry.grid(mesh, k)
        streams = self._streams(mesh, grid, color_weights, max_influences, joint_type)
        targets = [self._target_streams(tg, grid) for tg in mesh.targets]
        rows = np.hstack([st.rows for st in [*streams.values(), *(
            t for tg in targets for t in tg.values())]])
        order, indices = _reordered(rows, mesh.faces)
        attrs = {name: self._attribute(_taken(st, order))
                 for name, st in streams.items()}
        if grid is not None and mesh.skin is None:
            self.rigid_grids[attrs["POSITION"]] = grid
        prim: dict = {"attributes": attrs}
        if indices is not None:
            prim["indices"] = self.accessor(indices, target=ELEMENT_ARRAY_BUFFER)
        else:
            prim["mode"] = 0
        if targets:
            prim["targets"] = [{key: self._attribute(_taken(st, order))
                                for key, st in tg.items()} for tg in targets]
        return prim

    def _streams(self, mesh: Mesh, grid: PositionGrid | None, color_weights: bool,
                 max_influences: int, joint_type: np.dtype | None) -> dict[str, _Stream]:
        if grid is None:
            out = {"POSITION": _plain(mesh.positions, "positions", minmax=True)}
        else:
            q = grid.quantize(mesh.positions)
            out = {"POSITION": _Stream(_rows(q, 8), _USHORT, 3, values=q)}
        if mesh.normals is not None:
            out["NORMAL"] = self._octahedral(mesh.normals, 3)
        for n, uv in _uv_arrays(mesh).items():
            out[f"TEXCOORD_{n}"] = self._uvs(uv, mesh.material, n)
        for key, a in mesh.attributes.items():
            if key == "TANGENT" and a.shape[1] == 4:
                out[key] = self._octahedral(a, 4)
            elif key not in out and not (color_weights and key == "COLOR_0"):
                out[key] = _plain(a, key)
        if mesh.skin is not None and joint_type is not None:
            out.update(self._skin_streams(mesh, max_influences, joint_type))
        return out

    def _octahedral(self, v: np.ndarray, width: int) -> _Stream:
        import meshopt

        u = _unit(v if width == 4 else np.c_[v, np.ones(len(v))])
        if width == 4:
            u[:, 3] = np.where(v[:, 3] < 0, -1.0, 1.0)
        rows = meshopt.encode_filter_oct(u, 4, self.encoding.normal_bits)
        return _Stream(rows, _BYTE, width, True, filter_name="OCTAHEDRAL")

    def _uvs(self, uv: np.ndarray, material: int | None, n: int) -> _Stream:
        if material is None or (material, n) not in self.ranges:
            return _plain(uv, f"TEXCOORD_{n}")
        lo, hi = self.ranges[(material, n)]
        step = _uv_step(lo, hi, self.encoding.uv_bits)
        q = np.clip(np.rint((uv - lo) / step), 0, 2**self.encoding.uv_bits - 1).astype("<u2")
        return _Stream(_rows(q, 4), _USHORT, 2, True)

    def _skin_streams(self, mesh: Mesh, max_influences: int, joint_type: np.dtype
                      ) -> dict[str, _Stream]:
        joints, weights = limit_influences(mesh.joints, mesh.weights, max_influences)
        sets = (max_influences + 3) // 4
        joints = np.pad(joints, ((0, 0), (0, 4 * sets - joints.shape[1])))
        weights = np.pad(weights, ((0, 0), (0, 4 * sets - weights.shape[1])))
        q = self.encoding.geometry.weights(weights, self.index_of[id(mesh)])
        wtype = _UBYTE if q.dtype == np.uint8 else _USHORT
        jtype = _UBYTE if joint_type == np.dtype("u1") else _USHORT
        out = {}
        for s in range(sets):
            cols = slice(4 * s, 4 * s + 4)
            if s and not np.any(q[:, cols]):
                break
            jr = np.ascontiguousarray(joints[:, cols].astype(joint_type))
            out[f"JOINTS_{s}"] = _Stream(_rows(jr, jr.itemsize * 4), jtype, 4)
            wr = np.ascontiguousarray(q[:, cols])
            out[f"WEIGHTS_{s}"] = _Stream(_rows(wr, wr.itemsize * 4), wtype, 4, True)
        return out

    def _target_streams(self, tg: dict, grid: PositionGrid | None) -> dict[str, _Stream]:
        out = {}
        for key, d in tg.items():
            steps = grid.deltas(d) if grid is not None and key == "POSITION" else None
            if steps is not None:
                out[key] = _Stream(_rows(steps, 8), _SHORT, 3, values=steps)
            else:
                out[key] = _plain(d, f"morph target {key}", minmax=key == "POSITION")
        return out

    # -- after the document

    def finish(self, doc: dict) -> None:
        """The pooled views compressed, the fallback buffer, the rigid meshes' grid nodes, the
        extensions declared."""
        for key, items in self.lists.items():
            if items:
                doc[key] = items
        self._compress_pools()
        if self.size and "buffers" not in doc:
            doc["buffers"] = [{"byteLength": 0}]
        if self.size:
            doc["buffers"][0]["byteLength"] = self.padded_size
        if self.fallback_size:
            doc["buffers"].append({"byteLength": self.fallback_size + (-self.fallback_size) % 4,
                                   "extensions": {MESHOPT: {"fallback": True}}})
        _grid_nodes(doc, self.rigid_grids)
        for animation in doc.get("animations", []):
            for sampler in animation["samplers"]:
                if sampler.get("interpolation") == "LINEAR":
                    del sampler["interpolation"]  # the default: its bytes are saved
        _short_numbers(doc)
        names = ([QUANTIZATION] if doc.get("meshes") else []) + (
            [MESHOPT] if self.fallback_size else [])
        if self.ranges:
            names.append(TEXTURE_TRANSFORM)
        used = doc.get("extensionsUsed", [])
        required = doc.get("extensionsRequired", [])
        asset = doc["asset"]
        rest = {k: v for k, v in doc.items() if k not in ("asset", "extensionsUsed",
                                                          "extensionsRequired")}
        doc.clear()
        used = used + [n for n in names if n not in used]
        required = required + [n for n in names if n not in required]
        doc.update({"asset": asset,
                    **({"extensionsUsed": used} if used else {}),
                    **({"extensionsRequired": required} if required else {}), **rest})


def _grid_nodes(doc: dict, grids: dict[int, PositionGrid]) -> None:
    """Place the grid of every rigid mesh with grid positions: into the transform of its node
    when the mesh has morph targets (its node, the target of their weights' channel, has no
    children and no moving channel: :func:`skin2gltf.quantized.foldable`), else on a new node
    below its node that carries the mesh and the grid as translation and uniform scale."""
    for node in list(doc.get("nodes", [])):
        mi = node.get("mesh")
        if mi is None or "skin" in node:
            continue
        primitives = doc["meshes"][mi]["primitives"]
        grid = grids.get(primitives[0]["attributes"]["POSITION"])
        if grid is None:
            continue
        if any("targets" in p for p in primitives):
            _fold(node, grid)
            continue
        doc["nodes"].append({"mesh": node.pop("mesh"), "translation": grid.offset.tolist(),
                             "scale": [grid.scale] * 3})
        node.setdefault("children", []).append(len(doc["nodes"]) - 1)


def _float32_text(values: list) -> list:
    """Each number as the shortest decimal that reads back as the same float32 (a whole
    number as an integer: ``0`` for ``0.0``): what a GPU gets of it is unchanged, its JSON
    about half as long as float64's 17 digits."""
    out = []
    for v in values:
        f = v if isinstance(v, int) else float(str(np.float32(v)))
        out.append(int(f) if isinstance(f, float) and f.is_integer() and abs(f) < 1e6 else f)
    return out


def _short_numbers(doc: dict) -> None:
    """Node transforms, accessor bounds and texture transforms written as float32 text."""
    for node in doc.get("nodes", []):
        for key in ("translation", "rotation", "scale"):
            if key in node:
                node[key] = _float32_text(node[key])
    for acc in doc.get("accessors", []):
        for key in ("min", "max"):
            if key in acc and acc["componentType"] == _FLOAT:
                acc[key] = _float32_text(acc[key])
    for material in doc.get("materials", []):
        for info in _texture_infos(material):
            ext = info.get("extensions", {}).get(TEXTURE_TRANSFORM, {})
            for key in ("offset", "scale"):
                if key in ext:
                    ext[key] = _float32_text(ext[key])


def _fold(node: dict, grid: PositionGrid) -> None:
    """The node's TRS followed by the grid's (translation ``offset``, uniform scale ``s``):
    ``T R S T_o s = T(t + R (S * offset)) R (S s)``."""
    t = np.asarray(node.get("translation", [0.0, 0.0, 0.0]), np.float64)
    r = np.asarray(node.get("rotation", [0.0, 0.0, 0.0, 1.0]), np.float64)
    sc = np.asarray(node.get("scale", [1.0, 1.0, 1.0]), np.float64)
    node["translation"] = (t + quat.rotate(r, sc * grid.offset)).tolist()
    node["scale"] = (sc * grid.scale).tolist()


def _taken(stream: _Stream, order: np.ndarray) -> _Stream:
    values = stream.values[order] if stream.values is not None else None
    return replace(stream, rows=np.ascontiguousarray(stream.rows[order]), values=values)


def _reordered(rows: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Vertices whose (V, B) stored bytes ``rows`` are alike welded into one, in the order for
    the GPU's cache (strip-friendly) and fetch (``meshopt.reorder_mesh``; vertices no face
    uses go last, in their order): each new vertex's old one, and the faces in the new
    numbering (None for points)."""
    import meshopt

    if not faces.size:
        return np.arange(rows.shape[0]), None
    _, first, alike = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    keep = np.sort(first)  # the welded vertices in their first order
    new_of = np.empty(first.size, np.int64)
    new_of[np.argsort(first)] = np.arange(first.size)
    welded = new_of[alike.reshape(-1)][faces.reshape(-1)]
    # optsize: the strip-friendly cache order (meshoptimizer's optimizeVertexCacheStrip), a
    # little less cache-friendly, 1.5 to 6 % smaller compressed geometry on the samples.
    indices, remap, used = meshopt.reorder_mesh(welded.astype(np.uint32), True, True)
    remap = np.append(remap.astype(np.int64), np.full(keep.size - remap.size, keep.size))
    unused = remap >= used
    remap[unused] = used + np.arange(int(unused.sum()))
    order = np.empty(keep.size, np.int64)
    order[remap] = keep
    return order, indices.astype(index_dtype(keep.size))


def compressed_document(rig: Rig, encoding: Encoding, max_influences: int = 4,
                        color_weights: bool = False) -> tuple[dict, CompressedBuilder]:
    """The compressed glTF JSON and its builder (see the module)."""
    ranges = uv_ranges(rig)
    shown = _with_uv_transforms(written_rest(rig), ranges, encoding.uv_bits)
    doc, blob = built_document(shown, color_weights=color_weights, max_influences=max_influences,
                          builder=lambda d: CompressedBuilder(d, shown, encoding, ranges))
    blob.finish(doc)
    return doc, blob


# --- what the file is made of --------------------------------------------------------------------


def part_bytes(doc: dict, json_length: int) -> dict[str, int]:
    """Bytes of a glTF document by part: ``geometry`` (meshes and skins), ``keys`` (clips),
    ``images`` and ``json``; a compressed view counts its compressed bytes."""
    images = {im.get("bufferView") for im in doc.get("images", [])}
    keys = set()
    accessors = doc.get("accessors", [])
    for a in doc.get("animations", []):
        for s in a.get("samplers", []):
            keys |= {accessors[s["input"]].get("bufferView"),
                     accessors[s["output"]].get("bufferView")}
    out = {"geometry": 0, "keys": 0, "images": 0, "json": json_length}
    for i, v in enumerate(doc.get("bufferViews", [])):
        ext = v.get("extensions", {}).get(MESHOPT)
        n = ext["byteLength"] if ext else v["byteLength"]
        out["images" if i in images else "keys" if i in keys else "geometry"] += n
    return out
