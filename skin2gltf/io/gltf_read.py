"""Skinned glTF 2.0 / GLB reader into the rig model.

Reads what Blender, FBX2glTF, three.js and the Khronos samples write: nodes with TRS or
matrix, skins with or without inverse bind matrices, JOINTS_n/WEIGHTS_n (float or normalised
integers), STEP/LINEAR/CUBICSPLINE samplers, several meshes and primitives sharing one skin,
skinned mesh nodes anywhere in the hierarchy (their own transforms are ignored, as the glTF
specification says). Errors name the file and the JSON pointer of the object at fault.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from .. import transforms
from ..errors import Skin2GltfError
from ..rig import PATH_WIDTH, Animation, Channel, Mesh, Rig, Skeleton, Skin

COMPONENT = {
    5120: np.dtype("i1"),
    5121: np.dtype("u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 4, 5, 6


class _Doc:
    """A parsed glTF JSON with its buffers, and accessor decoding with bounds checks."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            raw = path.read_bytes()
        except OSError as e:
            raise Skin2GltfError(f"{path}: cannot read: {e.strerror or e}") from None
        glb_bin = None
        if raw[:4] == b"glTF":
            text, glb_bin = self._split_glb(raw)
        else:
            text = raw
        try:
            self.js = json.loads(text.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise Skin2GltfError(f"{path}: not a glTF file: invalid JSON ({e})") from None
        if not isinstance(self.js, dict):
            raise Skin2GltfError(f"{path}: not a glTF file: the JSON is not an object")
        version = str(self.get("", "asset", dict).get("version", ""))
        if not version.startswith("2."):
            raise Skin2GltfError(f"{path}: /asset/version: {version!r} is not glTF 2.x")
        self.glb_bin = glb_bin
        self._buffers: dict[int, bytes] = {}

    def fail(self, pointer: str, what: str) -> Skin2GltfError:
        return Skin2GltfError(f"{self.path}: {pointer}: {what}")

    def _split_glb(self, raw: bytes) -> tuple[bytes, bytes | None]:
        if len(raw) < 20:
            raise Skin2GltfError(f"{self.path}: truncated GLB header")
        _, version, length = struct.unpack_from("<4sII", raw, 0)
        if version != 2:
            raise Skin2GltfError(f"{self.path}: GLB version {version} is not 2")
        if length > len(raw):
            raise Skin2GltfError(f"{self.path}: GLB length {length} is past the end of the file")
        pos, text, binary = 12, None, None
        while pos + 8 <= length:
            size, kind = struct.unpack_from("<I4s", raw, pos)
            pos += 8
            if pos + size > length:
                raise Skin2GltfError(f"{self.path}: GLB chunk {kind!r} runs past the file end")
            chunk = raw[pos : pos + size]
            if kind == b"JSON" and text is None:
                text = chunk
            elif kind == b"BIN\0" and binary is None:
                binary = chunk
            pos += size
        if text is None:
            raise Skin2GltfError(f"{self.path}: GLB has no JSON chunk")
        return text, binary

    def get(self, pointer: str, key: str, kind: type, default: Any = None) -> Any:
        obj = self.js if not pointer else self.at(pointer)
        value = obj.get(key, default if default is not None else kind())
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            raise self.fail(f"{pointer}/{key}", f"expected {kind.__name__}")
        return value

    def at(self, pointer: str) -> dict:
        parts = pointer.strip("/").split("/")
        obj: Any = self.js
        for p in parts:
            try:
                obj = obj[int(p)] if isinstance(obj, list) else obj[p]
            except (KeyError, IndexError, ValueError, TypeError):
                raise self.fail(pointer, "does not exist") from None
        if not isinstance(obj, dict):
            raise self.fail(pointer, "is not an object")
        return obj

    def index(self, pointer: str, key: str, collection: str, required: bool = True) -> int | None:
        obj = self.at(pointer)
        if key not in obj:
            if required:
                raise self.fail(pointer, f"has no {key!r}")
            return None
        value = obj[key]
        n = len(self.js.get(collection, []))
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < n:
            raise self.fail(f"{pointer}/{key}", f"{value!r} is not a valid {collection} index")
        return value

    def buffer(self, i: int) -> bytes:
        if i in self._buffers:
            return self._buffers[i]
        pointer = f"/buffers/{i}"
        b = self.at(pointer)
        uri = b.get("uri")
        if uri is None:
            if self.glb_bin is None or i != 0:
                raise self.fail(pointer, "has no uri and there is no GLB binary chunk")
            data = self.glb_bin
        elif not isinstance(uri, str):
            raise self.fail(f"{pointer}/uri", "expected a string")
        elif uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            if not head.endswith(";base64"):
                raise self.fail(f"{pointer}/uri", "only base64 data URIs are supported")
            try:
                data = base64.b64decode(payload, validate=True)
            except ValueError:
                raise self.fail(f"{pointer}/uri", "invalid base64 data") from None
        else:
            data = self._external(pointer, uri)
        length = b.get("byteLength")
        if not isinstance(length, int) or length < 0:
            raise self.fail(f"{pointer}/byteLength", f"{length!r} is not a byte count")
        if len(data) < length:
            raise self.fail(pointer, f"holds {len(data)} bytes, fewer than byteLength {length}")
        self._buffers[i] = data
        return data

    def _external(self, pointer: str, uri: str) -> bytes:
        name = unquote(uri)
        if ":" in name.split("/")[0] or name.startswith(("/", "\\")) or Path(name).is_absolute():
            raise self.fail(f"{pointer}/uri", f"{uri!r}: only relative paths and data: URIs "
                            "are read")
        if any(part == ".." for part in Path(name).parts):
            raise self.fail(f"{pointer}/uri", f"{uri!r} leaves the file's folder")
        target = self.path.parent / name
        try:
            return target.read_bytes()
        except OSError as e:
            raise self.fail(f"{pointer}/uri", f"cannot read {target}: {e.strerror or e}") from None

    def accessor(self, i: int, *, normalize_ints: bool = True) -> np.ndarray:
        """Decode accessor ``i`` to float64 (or int64 for non-normalised ints), (count, width)."""
        pointer = f"/accessors/{i}"
        a = self.at(pointer)
        ctype = a.get("componentType")
        if ctype not in COMPONENT:
            raise self.fail(f"{pointer}/componentType", f"{ctype!r} is not a component type")
        kind = a.get("type")
        if kind not in WIDTH:
            raise self.fail(f"{pointer}/type", f"{kind!r} is not an accessor type")
        count = a.get("count")
        if not isinstance(count, int) or count < 0:
            raise self.fail(f"{pointer}/count", f"{count!r} is not a count")
        dt, width = COMPONENT[ctype], WIDTH[kind]
        out = np.zeros((count, width), dtype=dt)
        if "bufferView" in a:
            v = self.index(pointer, "bufferView", "bufferViews")
            vp = f"/bufferViews/{v}"
            view = self.at(vp)
            buf = self.buffer(self.index(vp, "buffer", "buffers"))
            v_off = view.get("byteOffset", 0)
            v_len = view.get("byteLength", 0)
            if v_off + v_len > len(buf):
                raise self.fail(vp, f"reaches past the end of buffer {view.get('buffer')}")
            elem = dt.itemsize * width
            stride = view.get("byteStride") or elem
            if kind in ("MAT2", "MAT3") and dt.itemsize < 4:
                raise self.fail(pointer, "padded small-component matrices are not supported")
            off = a.get("byteOffset", 0)
            if count and off + stride * (count - 1) + elem > v_len:
                raise self.fail(pointer, f"reaches past the end of buffer view {v}")
            if count:
                base = np.frombuffer(buf, dtype=np.uint8, count=v_len, offset=v_off)
                rows = np.lib.stride_tricks.as_strided(
                    base[off:], shape=(count, elem), strides=(stride, 1)
                )
                out = np.ascontiguousarray(rows).view(dt).reshape(count, width)
        sparse = a.get("sparse")
        if sparse:
            out = out.copy()
            n = sparse.get("count", 0)
            idx = self._raw(f"{pointer}/sparse/indices", sparse.get("indices", {}), n, 1)
            val = self._raw(f"{pointer}/sparse/values", sparse.get("values", {}), n, width, dt)
            if idx.size and (idx.min() < 0 or idx.max() >= count):
                raise self.fail(f"{pointer}/sparse/indices", "an index is out of range")
            out[idx.reshape(-1).astype(np.int64)] = val
        if dt.kind == "f":
            result = out.astype(np.float64)
            if not np.all(np.isfinite(result)):
                raise self.fail(pointer, "holds NaN or infinity")
            return result
        if normalize_ints and a.get("normalized", False):
            scale = float(np.iinfo(dt).max)
            return np.maximum(out.astype(np.float64) / scale, -1.0)
        return out.astype(np.int64)

    def _raw(self, pointer: str, spec: dict, n: int, width: int, dt: np.dtype | None = None):
        if dt is None:
            dt = COMPONENT.get(spec.get("componentType"))
            if dt is None:
                raise self.fail(pointer, "bad componentType")
        v = spec.get("bufferView")
        if not isinstance(v, int) or not 0 <= v < len(self.js.get("bufferViews", [])):
            raise self.fail(f"{pointer}/bufferView", f"{v!r} is not a valid bufferViews index")
        view = self.js["bufferViews"][v]
        buf = self.buffer(view.get("buffer", 0))
        start = view.get("byteOffset", 0) + spec.get("byteOffset", 0)
        size = n * width * dt.itemsize
        if start + size > len(buf) or spec.get("byteOffset", 0) + size > view.get("byteLength", 0):
            raise self.fail(pointer, f"reaches past the end of buffer view {v}")
        return np.frombuffer(buf, dtype=dt, count=n * width, offset=start).reshape(n, width)


def _local_trs(doc: _Doc, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pointer = f"/nodes/{i}"
    node = doc.at(pointer)
    if "matrix" in node:
        m = np.asarray(node["matrix"], dtype=np.float64)
        if m.shape != (16,) or not np.all(np.isfinite(m)):
            raise doc.fail(f"{pointer}/matrix", "expected 16 finite numbers")
        return transforms.trs_from_matrix(m.reshape(4, 4).T)
    out = []
    for key, default in (("translation", [0, 0, 0]), ("rotation", [0, 0, 0, 1]),
                         ("scale", [1, 1, 1])):
        v = node.get(key, default)
        try:
            arr = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise doc.fail(f"{pointer}/{key}", "expected numbers") from None
        if arr.shape != (len(default),) or not np.all(np.isfinite(arr)):
            raise doc.fail(f"{pointer}/{key}", f"expected {len(default)} finite numbers")
        out.append(arr)
    return out[0], out[1], out[2]


def _triangles(doc: _Doc, pointer: str, prim: dict, vertex_count: int) -> np.ndarray:
    mode = prim.get("mode", TRIANGLES)
    if "indices" in prim:
        idx = doc.accessor(doc.index(pointer, "indices", "accessors")).reshape(-1)
    else:
        idx = np.arange(vertex_count, dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= vertex_count):
        raise doc.fail(f"{pointer}/indices", f"an index is not below the vertex count "
                       f"{vertex_count}")
    if mode == TRIANGLES:
        return idx[: idx.size - idx.size % 3].reshape(-1, 3)
    if mode == TRIANGLE_STRIP:
        tris = [
            (idx[k], idx[k + 1], idx[k + 2]) if k % 2 == 0 else (idx[k + 1], idx[k], idx[k + 2])
            for k in range(idx.size - 2)
        ]
        return np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    if mode == TRIANGLE_FAN:
        return np.column_stack([np.full(max(idx.size - 2, 0), idx[0] if idx.size else 0),
                                idx[1:-1], idx[2:]]).astype(np.int64)
    raise doc.fail(f"{pointer}/mode", f"primitive mode {mode} is not triangles")


def read_gltf(path: str | Path) -> Rig:
    """Read a skinned ``.gltf`` or ``.glb`` into a :class:`Rig` (already Y-up, as glTF is).

    Every skeleton node on the path from a root to a skin joint becomes a rig node (so that
    non-joint parents keep their transforms and animations). Unskinned meshes, morph targets
    and ``weights`` channels are skipped, and said so in ``rig.notes``.
    """
    path = Path(path)
    doc = _Doc(path)
    js = doc.js
    nodes = js.get("nodes", [])
    if not isinstance(nodes, list):
        raise doc.fail("/nodes", "expected an array")
    parent = [-1] * len(nodes)
    for i in range(len(nodes)):
        for c in doc.get(f"/nodes/{i}", "children", list):
            if not isinstance(c, int) or not 0 <= c < len(nodes):
                raise doc.fail(f"/nodes/{i}/children", f"{c!r} is not a valid nodes index")
            if parent[c] >= 0 or c == i:
                raise doc.fail(f"/nodes/{c}", "has more than one parent")
            parent[c] = i
    notes: list[str] = []

    skinned = []  # (node index, mesh index, skin index)
    for i in range(len(nodes)):
        node = doc.at(f"/nodes/{i}")
        if "mesh" not in node:
            continue
        mi = doc.index(f"/nodes/{i}", "mesh", "meshes")
        si = doc.index(f"/nodes/{i}", "skin", "skins", required=False)
        if si is None:
            notes.append(f"/nodes/{i}: mesh {mi} is not skinned and was skipped")
        else:
            skinned.append((i, mi, si))
    if not skinned:
        raise doc.fail("/nodes", "no skinned mesh node (a node with both mesh and skin)")
    skin_ids = sorted({s for _, _, s in skinned})
    joint_lists = [doc.get(f"/skins/{s}", "joints", list) for s in skin_ids]
    if any(j != joint_lists[0] for j in joint_lists[1:]):
        raise doc.fail(f"/skins/{skin_ids[1]}", "several skins with different joints are not "
                       "supported")
    skin_id = skin_ids[0]
    sp = f"/skins/{skin_id}"
    gl_joints = joint_lists[0]
    if not gl_joints:
        raise doc.fail(f"{sp}/joints", "is empty")
    for k, j in enumerate(gl_joints):
        if not isinstance(j, int) or not 0 <= j < len(nodes):
            raise doc.fail(f"{sp}/joints/{k}", f"{j!r} is not a valid nodes index")

    # Keep every ancestor of a joint; order parents before children, depth first.
    keep = set()
    for j in gl_joints:
        while j >= 0 and j not in keep:
            keep.add(j)
            j = parent[j]
    order: list[int] = []
    stack = sorted((n for n in keep if parent[n] < 0), reverse=True)
    while stack:
        n = stack.pop()
        order.append(n)
        kids = [c for c in doc.get(f"/nodes/{n}", "children", list) if c in keep]
        stack.extend(reversed(kids))
    ours = {g_i: k for k, g_i in enumerate(order)}
    trs = [_local_trs(doc, n) for n in order]
    names = []
    for n in order:
        name = nodes[n].get("name") if isinstance(nodes[n], dict) else None
        names.append(str(name) if name else f"node_{n}")
    skeleton = Skeleton(
        names=names,
        parents=[ours[parent[n]] if parent[n] >= 0 else -1 for n in order],
        translations=[t for t, _, _ in trs],
        rotations=[r for _, r, _ in trs],
        scales=[s for _, _, s in trs],
    )

    skin_obj = doc.at(sp)
    if "inverseBindMatrices" in skin_obj:
        ibm = doc.accessor(doc.index(sp, "inverseBindMatrices", "accessors"))
        if ibm.shape != (len(gl_joints), 16):
            raise doc.fail(f"{sp}/inverseBindMatrices", f"expected {len(gl_joints)} MAT4")
        ibm = np.swapaxes(ibm.reshape(-1, 4, 4), 1, 2)  # glTF is column-major
    else:
        ibm = np.tile(np.eye(4), (len(gl_joints), 1, 1))
    skin = Skin([ours[j] for j in gl_joints], ibm, name=str(skin_obj.get("name") or "skin"))

    meshes = []
    for node_i, mi, _ in skinned:
        mp = f"/meshes/{mi}"
        mesh_obj = doc.at(mp)
        prims = doc.get(mp, "primitives", list)
        base = str(mesh_obj.get("name") or nodes[node_i].get("name") or f"mesh_{mi}")
        for pi in range(len(prims)):
            pp = f"{mp}/primitives/{pi}"
            meshes.append(_primitive(doc, pp, base if len(prims) == 1 else f"{base}_{pi}",
                                     len(gl_joints), notes))

    animations = []
    for ai, anim in enumerate(js.get("animations", [])):
        ap = f"/animations/{ai}"
        samplers = doc.get(ap, "samplers", list)
        channels = []
        for ci, ch in enumerate(doc.get(ap, "channels", list)):
            cp = f"{ap}/channels/{ci}"
            target = doc.get(cp, "target", dict)
            node = target.get("node")
            tpath = target.get("path")
            if tpath == "weights" or node is None or node not in ours:
                notes.append(f"{cp}: targets {tpath} of node {node}, which does not move the "
                             "skin; skipped")
                continue
            if tpath not in PATH_WIDTH:
                raise doc.fail(f"{cp}/target/path", f"{tpath!r} is not an animation path")
            s_i = ch.get("sampler")
            if not isinstance(s_i, int) or not 0 <= s_i < len(samplers):
                raise doc.fail(f"{cp}/sampler", f"{s_i!r} is not a valid sampler index")
            spp = f"{ap}/samplers/{s_i}"
            interp = samplers[s_i].get("interpolation", "LINEAR")
            times = doc.accessor(doc.index(spp, "input", "accessors")).reshape(-1)
            values = doc.accessor(doc.index(spp, "output", "accessors"))
            width = PATH_WIDTH[tpath]
            per_key = 3 if interp == "CUBICSPLINE" else 1
            if values.shape[1] != width or values.shape[0] != per_key * times.size:
                raise doc.fail(f"{spp}/output", f"expected {per_key * times.size} "
                               f"{'VEC4' if width == 4 else 'VEC3'} values for "
                               f"{times.size} key times")
            if times.size == 0:
                raise doc.fail(f"{spp}/input", "has no key times")
            try:
                channels.append(Channel(ours[node], tpath, times, values, interp))
            except Skin2GltfError as e:
                raise doc.fail(spp, str(e)) from None
        animations.append(Animation(str(anim.get("name") or f"animation_{ai}"), channels))
    return Rig(path.stem, skeleton, skin, meshes, animations, notes)


def _primitive(doc: _Doc, pp: str, name: str, joint_count: int, notes: list[str]) -> Mesh:
    prim = doc.at(pp)
    attrs = doc.get(pp, "attributes", dict)
    ap = f"{pp}/attributes"
    if "POSITION" not in attrs:
        raise doc.fail(ap, "has no POSITION")
    pos = doc.accessor(doc.index(ap, "POSITION", "accessors"))
    v = pos.shape[0]

    def attr(key: str, width: int) -> np.ndarray | None:
        if key not in attrs:
            return None
        a = doc.accessor(doc.index(ap, key, "accessors"))
        if a.shape != (v, width):
            raise doc.fail(f"{ap}/{key}", f"expected {v} values of width {width}")
        return a

    normals = attr("NORMAL", 3)
    uvs = attr("TEXCOORD_0", 2)
    sets = []
    k = 0
    while f"JOINTS_{k}" in attrs or f"WEIGHTS_{k}" in attrs:
        j, w = attr(f"JOINTS_{k}", 4), attr(f"WEIGHTS_{k}", 4)
        if j is None or w is None:
            raise doc.fail(ap, f"JOINTS_{k} and WEIGHTS_{k} must come together")
        if j.dtype.kind == "f":
            raise doc.fail(f"{ap}/JOINTS_{k}", "joint indices must be unsigned integers")
        bad = (j >= joint_count) & (w != 0.0)
        if np.any(bad):
            vi = int(np.argwhere(bad)[0][0])
            raise doc.fail(f"{ap}/JOINTS_{k}", f"vertex {vi} uses joint {int(j[bad][0])}, but "
                           f"the skin has {joint_count} joints")
        sets.append((np.where(w != 0.0, j, 0), w))
        k += 1
    if not sets:
        raise doc.fail(ap, "has no JOINTS_0/WEIGHTS_0")
    joints = np.concatenate([s[0] for s in sets], axis=1)
    weights = np.concatenate([s[1] for s in sets], axis=1)
    if prim.get("targets"):
        notes.append(f"{pp}: morph targets are not supported and were skipped")
    faces = _triangles(doc, pp, prim, v)
    return Mesh(name, pos, faces, joints, weights, normals=normals, uvs=uvs)
