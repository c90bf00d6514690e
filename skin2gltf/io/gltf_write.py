"""Skinned glTF 2.0 writer (.glb, .gltf with a .bin beside it, or .gltf with a data URI).

Knows the file format; all geometry comes from the rig and the core. Values are float64 in
the rig and become float32 little-endian here (rotation and morph-weight keys that a normalized
integer type holds exactly become those integers: :func:`skin2gltf.quantize.normalized_ints`);
matrices are transposed to glTF's column-major order here and nowhere else.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .. import __version__, quat
from ..errors import Skin2GltfError
from ..quantize import NORMALIZED_PATHS, normalized_ints
from ..rig import (
    Mesh,
    MeshInfo,
    Rig,
    common_ancestor,
    mesh_key,
    node_title,
    with_exact_last_rows,
)
from ..skinning import limit_influences, weight_colors
from .atomic import write_gltf_file, write_gltf_with_bin
from .gltf_json import json_entries

GENERATOR = f"skin2gltf {__version__}"
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
COMPONENTS = {
    np.dtype("<f4"): 5126,
    np.dtype("i1"): 5120,
    np.dtype("u1"): 5121,
    np.dtype("<i2"): 5122,
    np.dtype("<u2"): 5123,
    np.dtype("<u4"): 5125,
}
#: Largest vertex count indexed with UNSIGNED_SHORT: 65535 itself is the primitive-restart
#: value, which glTF forbids as an index.
MAX_U16_VERTICES = 65535


class BufferBuilder:
    """Accumulates one binary buffer and its views and accessors (each view 4-byte aligned).

    ``doc`` is the glTF JSON being built, a plain dict; views and accessors are appended to
    its ``bufferViews`` and ``accessors`` lists. The parts are kept as given (an accessor's
    array itself, not a copy of its bytes) and joined only by :meth:`data`, or written one
    after the other by :meth:`write_to`, so that writing a file holds its buffer once.
    """

    def __init__(self, doc: dict) -> None:
        self.doc = doc
        doc.setdefault("bufferViews", [])
        doc.setdefault("accessors", [])
        self.parts: list[bytes | np.ndarray] = []
        self.size = 0
        self._inputs: dict[bytes, int] = {}
        self._outputs: dict[tuple, int] = {}

    def view(self, raw: bytes | np.ndarray, target: int | None = None) -> int:
        """Append ``raw`` (bytes, or a C-contiguous array) as a new buffer view; return its
        index."""
        pad = (-self.size) % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        length = memoryview(raw).nbytes
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": length}
        if target is not None:
            view["target"] = target
        self.doc["bufferViews"].append(view)
        self.parts.append(raw)
        self.size += length
        return len(self.doc["bufferViews"]) - 1

    def accessor(
        self,
        data: np.ndarray,
        *,
        target: int | None = None,
        minmax: bool = False,
        width: int | None = None,
        normalized: bool = False,
    ) -> int:
        """Append ``data`` (count, width) as a new buffer view and accessor; return its index.

        ``normalized`` marks integer ``data`` as glTF normalized values (int / type max)."""
        data = np.ascontiguousarray(data)
        count = data.shape[0]
        width = width or (int(np.prod(data.shape[1:])) if data.ndim > 1 else 1)
        acc = {
            "bufferView": self.view(data, target),
            "componentType": COMPONENTS[data.dtype],
            "count": count,
            "type": TYPES[width],
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = data.reshape(count, width)
            acc["min"] = flat.min(axis=0).tolist()
            acc["max"] = flat.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def times(self, times: np.ndarray) -> int:
        """Accessor of a sampler input, shared between samplers with the same key times."""
        t32 = times.astype("<f4")
        key = t32.tobytes()
        if key not in self._inputs:
            self._inputs[key] = self.accessor(t32, minmax=True)
        return self._inputs[key]

    def output(self, data: np.ndarray, normalized: bool = False) -> int:
        """Accessor of a sampler output, shared between samplers with the same values (two
        channels that move alike, such as the two sides of a symmetric rig)."""
        data = np.ascontiguousarray(data)
        key = (data.dtype.str, data.shape[1:], normalized, data.tobytes())
        if key not in self._outputs:
            self._outputs[key] = self.accessor(data, normalized=normalized)
        return self._outputs[key]

    @property
    def padded_size(self) -> int:
        """The buffer's length in bytes, padded to a multiple of 4."""
        return self.size + (-self.size) % 4

    def data(self) -> bytes:
        """The whole buffer, padded to a multiple of 4 bytes."""
        return b"".join([*self.parts, b"\0" * ((-self.size) % 4)])

    def write_to(self, write: Callable[[bytes | np.ndarray], object]) -> None:
        """Pass the buffer to ``write`` (a file's), part after part, padded as :meth:`data`."""
        for part in self.parts:
            write(part)
        write(b"\0" * ((-self.size) % 4))

    # What a primitive, a skin's inverse binds and a key output are written as: plain float32
    # here; a builder of another encoding (io/gltf_compress.py) overrides these three.

    def primitive(self, mesh: Mesh, color_weights: bool, max_influences: int,
                  joint_type: np.dtype | None) -> dict:
        """The JSON of ``mesh``'s primitive (without material and extras), its data appended."""
        return _primitive_data(self, mesh, color_weights, max_influences, joint_type)

    def inverse_binds(self, skin_index: int, matrices: np.ndarray) -> np.ndarray:
        """The (J, 4, 4) inverse bind matrices written for skin ``skin_index``."""
        return matrices

    def key_output(self, path: str, flat: np.ndarray, who: str) -> int:
        """The output accessor of a sampler of ``path`` with (K, C) or (K,) values ``flat``."""
        ints = normalized_ints(flat) if path in NORMALIZED_PATHS else None
        if ints is not None:
            return self.output(ints, normalized=True)
        return self.output(float32_values(flat, f"{who}: {path} keys"))


def float32_values(a: np.ndarray, what: str) -> np.ndarray:
    """float32 little-endian copy; refuses values that float32 cannot hold."""
    with np.errstate(over="ignore"):
        out = np.asarray(a, dtype=np.float64).astype("<f4")
    if not np.all(np.isfinite(out)):
        raise Skin2GltfError(f"{what}: a value is too large for float32 (or not finite)")
    return out


def _weights32(w: np.ndarray) -> np.ndarray:
    """float32 weights whose rows sum to 1 as closely as float32 allows."""
    w32 = w.astype("<f4")
    residual = (1.0 - w32.astype(np.float64).sum(axis=1)).astype("<f4")
    top = np.argmax(w32, axis=1)
    rows = np.arange(w32.shape[0])
    w32[rows, top] += residual
    return w32


#: Vertices limited to their heaviest influences at a time: the temporaries of sorting them
#: stay small whatever the mesh's size.
_BLOCK = 1 << 16


def _limited(joints: np.ndarray, weights: np.ndarray, count: int) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """:func:`~skin2gltf.skinning.limit_influences` and :func:`_weights32` of (V, K) joints and
    weights: (V, count) int64 joints and float32 weights, a block of vertices at a time."""
    v = joints.shape[0]
    j_out = np.zeros((v, count), dtype=np.int64)
    w_out = np.zeros((v, count), dtype="<f4")
    for start in range(0, v, _BLOCK):
        rows = slice(start, start + _BLOCK)
        j, w = limit_influences(joints[rows], weights[rows], count)
        j_out[rows], w_out[rows] = j, _weights32(w)
    return j_out, w_out


def _skeleton_root(parents: np.ndarray, joints: np.ndarray) -> int | None:
    """Lowest common ancestor (or self) of all skin joints, None if they are in several trees
    (linear in the number of nodes, whatever the depth)."""
    return common_ancestor(parents, joints)


def index_dtype(vertices: int) -> np.dtype:
    """The smallest index type for ``vertices`` vertices (never the restart value 65535)."""
    return np.dtype("<u2") if vertices <= MAX_U16_VERTICES else np.dtype("<u4")


def _prune(d: dict) -> dict:
    return {k: v for k, v in d.items() if v is not None}


def _node_jsons(rig: Rig) -> list[dict]:
    """The glTF node of every skeleton node: name, TRS (only what differs from the default)
    and children. The checks and comparisons are made over all nodes at once: a rig may have
    a million of them."""
    sk = rig.skeleton
    # JSON numbers keep float64 (viewers parse them as doubles), but they must fit float32.
    with np.errstate(over="ignore", invalid="ignore"):
        trs = np.concatenate([sk.translations, sk.rotations, sk.scales], axis=1)
        fits = np.isfinite(trs.astype("<f4")).all(axis=1)
    if not fits.all():
        j = int(np.argmin(fits))
        raise Skin2GltfError(f"{node_title(sk.names, j)}: transform: a value is too large "
                             "for float32 (or not finite)")
    moved = np.any(sk.translations != 0.0, axis=1).tolist()
    turned = np.any(sk.rotations != quat.IDENTITY, axis=1).tolist()
    scaled = np.any(sk.scales != 1.0, axis=1).tolist()
    t, r, sc = sk.translations.tolist(), sk.rotations.tolist(), sk.scales.tolist()
    kids = sk.child_lists()
    nodes = []
    for j in range(len(sk)):
        node: dict = dict(rig.scene.nodes.get(j, {}))
        if sk.names[j]:
            node["name"] = sk.names[j]
        if moved[j]:
            node["translation"] = t[j]
        if turned[j]:
            node["rotation"] = r[j]
        if scaled[j]:
            node["scale"] = sc[j]
        if kids[j]:
            node["children"] = kids[j]
        nodes.append(node)
    return nodes


def _data_key(mesh: Mesh, joint_type: np.dtype | None) -> tuple:
    """What a primitive's accessors are made of: the identity of each of its arrays (the
    reader shares them between the instances of one primitive), with their roles."""
    arrays = [mesh.positions, mesh.faces, mesh.joints, mesh.weights, mesh.normals, mesh.uvs,
              *mesh.attributes.values(), *(a for t in mesh.targets for a in t.values())]
    return (tuple(map(id, arrays)), tuple(mesh.attributes), tuple(map(tuple, mesh.targets)),
            mesh.skin is not None, joint_type)


def _primitive_json(blob: BufferBuilder, rig: Rig, mesh: Mesh, color_weights: bool,
                    max_influences: int, joint_type: np.dtype | None,
                    seen: dict[tuple, tuple[dict, Mesh]] | None = None) -> dict:
    """The primitive's JSON, its data appended to ``blob``; a primitive made of the same
    arrays as one in ``seen`` (see :func:`_data_key`) shares that one's accessors."""
    key = _data_key(mesh, joint_type) if seen is not None else None
    if seen is not None and key in seen:
        first = seen[key][0]
        prim = {k: (dict(v) if k == "attributes" else v) for k, v in first.items()}
    else:
        prim = blob.primitive(mesh, color_weights, max_influences, joint_type)
        if seen is not None:
            seen[key] = (prim, mesh)  # the mesh keeps its arrays, and so their ids, alive
        prim = dict(prim)
    if mesh.material is not None:
        prim["material"] = int(mesh.material)
    prim.update(mesh.extras)
    return prim


def _primitive_data(blob: BufferBuilder, mesh: Mesh, color_weights: bool,
                    max_influences: int, joint_type: np.dtype | None) -> dict:
    who = f"mesh {mesh.name!r}"
    attrs: dict[str, int] = {}
    attrs["POSITION"] = blob.accessor(float32_values(mesh.positions, f"{who}: positions"),
                                      target=ARRAY_BUFFER, minmax=True)
    if mesh.normals is not None:
        attrs["NORMAL"] = blob.accessor(float32_values(mesh.normals, f"{who}: normals"),
                                        target=ARRAY_BUFFER)
    if mesh.uvs is not None:
        attrs["TEXCOORD_0"] = blob.accessor(float32_values(mesh.uvs, f"{who}: uvs"),
                                            target=ARRAY_BUFFER)
    for key, a in mesh.attributes.items():
        if color_weights and key == "COLOR_0":
            continue
        attrs[key] = blob.accessor(float32_values(a, f"{who}: {key}"), target=ARRAY_BUFFER)
    if mesh.skin is not None and joint_type is not None:
        if color_weights:
            rgb = weight_colors(mesh.joints, mesh.weights)
            attrs["COLOR_0"] = blob.accessor(float32_values(rgb, "colours"), target=ARRAY_BUFFER)
        joints, w32 = _limited(mesh.joints, mesh.weights, max_influences)
        for k in range((max_influences + 3) // 4):
            cols = slice(4 * k, 4 * k + 4)
            if k and not np.any(w32[:, cols] > 0.0):
                break  # no vertex needs another set
            jk, wk = joints[:, cols], w32[:, cols]
            if jk.shape[1] < 4:
                jk = np.pad(jk, ((0, 0), (0, 4 - jk.shape[1])))
                wk = np.pad(wk, ((0, 0), (0, 4 - wk.shape[1])))
            attrs[f"JOINTS_{k}"] = blob.accessor(jk.astype(joint_type), target=ARRAY_BUFFER)
            attrs[f"WEIGHTS_{k}"] = blob.accessor(np.ascontiguousarray(wk, dtype="<f4"),
                                                  target=ARRAY_BUFFER)
    prim: dict = {"attributes": attrs}
    if mesh.faces.size:
        prim["indices"] = blob.accessor(
            mesh.faces.reshape(-1).astype(index_dtype(mesh.positions.shape[0])),
            target=ELEMENT_ARRAY_BUFFER)
    else:
        prim["mode"] = 0  # points: a mesh without triangles still shows where it is
    if mesh.targets:
        prim["targets"] = []
        for k, tg in enumerate(mesh.targets):
            out = {}
            for key, d in tg.items():
                out[key] = blob.accessor(float32_values(d, f"{who}: morph target {k} {key}"),
                                         target=ARRAY_BUFFER, minmax=key == "POSITION")
            prim["targets"].append(out)
    return prim


def _skin_root(rig: Rig, s_i: int) -> int | None:
    skin = rig.skins[s_i]
    if skin.root is not None:
        return skin.root
    return _skeleton_root(rig.skeleton.parents, skin.joints)


def build_document(
    rig: Rig, *, color_weights: bool = False, max_influences: int = 4
) -> tuple[dict, bytes]:
    """The glTF JSON (a dict) and its binary buffer for ``rig`` (see :func:`built_document`)."""
    doc, blob = built_document(rig, color_weights=color_weights, max_influences=max_influences)
    return doc, blob.data()


def built_document(
    rig: Rig, *, color_weights: bool = False, max_influences: int = 4,
    builder: Callable[[dict], BufferBuilder] = BufferBuilder
) -> tuple[dict, BufferBuilder]:
    """The glTF JSON (a dict) and the builder of its binary buffer for ``rig``.

    Parameters
    ----------
    rig : the rig, already in Y-up glTF space.
    color_weights : add COLOR_0 showing the weights (see :func:`weight_colors`).
    max_influences : 1 to 8 joints a vertex (5 to 8 also write JOINTS_1/WEIGHTS_1).
    builder : makes the :class:`BufferBuilder` (of the encoding written) from the JSON.

    Every node is written in the rig's order, with what ``rig.scene`` carries; the meshes
    placed on a node (one glTF mesh per :attr:`Mesh.group`, all its primitives) go on that
    node, and a mesh without a node gets one at the scene root. The buffer holds the inverse
    bind matrices first, then the meshes, the animations and the images.
    """
    if not 1 <= max_influences <= 8:
        raise Skin2GltfError(f"{max_influences} is not between 1 and 8",
                             option="max_influences")
    sc = rig.scene
    doc: dict = {"asset": {"version": "2.0", "generator": GENERATOR}}
    blob = builder(doc)
    nodes = _node_jsons(rig)
    extra_roots: list[int] = []
    skins, joint_type = _skin_jsons(rig, blob)
    meshes, placed = _mesh_jsons(rig, blob, nodes, extra_roots, color_weights,
                                 max_influences, joint_type)
    _place_meshes(rig, nodes, extra_roots, placed)
    animations = _animation_jsons(rig, blob)
    images = _image_jsons(rig, blob)

    scene = {"nodes": rig.skeleton.roots + extra_roots}
    name = sc.name if sc.name is not None or sc.meshes else rig.name
    if name is not None:
        scene["name"] = name
    scene.update({k: v for k, v in sc.extras.items() if k != "root_extensions"})
    doc.update(_prune({
        "extensionsUsed": list(sc.extensions_used) or None,
        "extensionsRequired": list(sc.extensions_required) or None,
        "extensions": sc.extras.get("root_extensions") or None,
        "scene": 0,
        "scenes": [scene],
        "nodes": nodes or None,
        "meshes": meshes or None,
        "skins": skins or None,
        "animations": animations or None,
        "materials": sc.materials or None,
        "textures": sc.textures or None,
        "samplers": sc.samplers or None,
        "images": images or None,
        "cameras": sc.cameras or None,
    }))
    if blob.size:
        doc["buffers"] = [{"byteLength": blob.padded_size}]
    else:
        doc.pop("bufferViews", None)
        doc.pop("accessors", None)
    _declare_extensions(doc)
    return doc, blob


def _skin_jsons(rig: Rig, blob: BufferBuilder) -> tuple[list[dict], np.dtype]:
    """The glTF skins, their inverse bind matrices appended to ``blob``; and the component
    type of JOINTS_n: UNSIGNED_BYTE, or UNSIGNED_SHORT when a skin has over 256 joints."""
    skins = []
    big = any(len(skin.joints) > 256 for skin in rig.skins)  # 8 bits index joints 0 to 255
    joint_type = np.dtype("<u2") if big else np.dtype("u1")
    for s_i, skin in enumerate(rig.skins):
        who = f"skin {skin.name if skin.name is not None else s_i!r}"
        # Last rows exactly 0 0 0 1 in float32, as the validator asks (rig.near_affine).
        ibm = np.swapaxes(blob.inverse_binds(s_i, with_exact_last_rows(skin.inverse_binds)),
                          1, 2)  # column-major
        entry = {"joints": [int(j) for j in skin.joints],
                 "inverseBindMatrices": blob.accessor(float32_values(ibm, who).reshape(-1, 16),
                                                      width=16)}
        if skin.name is not None:
            entry["name"] = skin.name
        root = _skin_root(rig, s_i)
        if root is not None:
            entry["skeleton"] = int(root)
        entry.update(skin.extras)
        skins.append(entry)
    return skins, joint_type


def _mesh_jsons(rig: Rig, blob: BufferBuilder, nodes: list[dict], extra_roots: list[int],
                color_weights: bool, max_influences: int, joint_type: np.dtype
                ) -> tuple[list[dict], dict[int, tuple[int, int | None]]]:
    """The glTF meshes, their data appended to ``blob``; and where each goes: node index ->
    (mesh index, skin index or None). A mesh without a node gets a new root node (appended to
    ``nodes`` and ``extra_roots``).

    One glTF mesh per group (or per ungrouped part), written once from the parts of the first
    node showing it, and placed on every node that shows it.
    """
    sc = rig.scene
    meshes: list[dict] = []
    written: dict[tuple, int] = {}
    owner: dict[tuple, int | None] = {}
    placed: dict[int, tuple[int, int | None]] = {}
    seen: dict[tuple, tuple[dict, Mesh]] = {}
    for k, part in enumerate(rig.meshes):
        key = mesh_key(part, k)
        if key in written and owner[key] != part.node:
            node = part.node if part.node is not None else None
            if node is not None:
                placed[node] = (written[key], part.skin)
            continue
        if key not in written:
            owner[key] = part.node
            info = sc.meshes[part.group] if part.group is not None and part.group < len(
                sc.meshes) else None
            written[key] = len(meshes)
            meshes.append(_mesh_json(part, info))
            if part.node is None:
                nodes.append({"name": part.name} if part.name else {})
                node = len(nodes) - 1
                extra_roots.append(node)
            else:
                node = part.node
            if node in placed and placed[node][0] != written[key]:
                raise Skin2GltfError(f"mesh {part.name!r}: "
                                     f"{node_title(rig.skeleton.names, node)} already "
                                     "carries another mesh")
            placed[node] = (written[key], part.skin)
        jt = joint_type if part.skin is not None else None
        meshes[written[key]]["primitives"].append(
            _primitive_json(blob, rig, part, color_weights, max_influences, jt, seen))
    return meshes, placed


def _mesh_json(part: Mesh, info: MeshInfo | None) -> dict:
    """A glTF mesh without its primitives, for the first part of it: its name and default
    morph weights from the source's mesh ``info`` (or from the part), and its extras."""
    entry: dict = {"primitives": []}
    name = info.name if info is not None else part.name
    if name:
        entry["name"] = name
    if info is not None and info.weights is not None:
        entry["weights"] = [float(w) for w in info.weights]
    elif part.targets and np.any(part.morph_weights != 0.0):
        entry["weights"] = part.morph_weights.tolist()
    if info is not None:
        entry.update(info.extras)
    return entry


def _place_meshes(rig: Rig, nodes: list[dict], extra_roots: list[int],
                  placed: dict[int, tuple[int, int | None]]) -> None:
    """Put each mesh (and its skin) on its node. glTF ignores a skinned mesh node's
    transforms, so they are dropped; a skinned mesh node that is not a root is lifted to the
    scene root or, when nodes hang below it, its mesh goes on a new root node of its name."""
    sk = rig.skeleton
    kids = sk.child_lists()
    for node, (mi, si) in placed.items():
        if si is not None and node < len(sk) and sk.parents[node] < 0 and not kids[node]:
            for key in ("translation", "rotation", "scale"):
                nodes[node].pop(key, None)
        elif si is not None and node < len(sk) and sk.parents[node] >= 0:
            # glTF ignores a skinned mesh node's transforms, and the validator warns when it
            # is not a root (NODE_SKINNED_MESH_NON_ROOT): lift it to the scene root, or, if
            # other nodes hang below it, put its mesh on a root node of the same name.
            if not kids[node]:
                parent = nodes[int(sk.parents[node])]
                for key in ("translation", "rotation", "scale"):  # ignored for skinned
                    nodes[node].pop(key, None)  # meshes (NODE_SKINNED_MESH_LOCAL_TRANSFORMS)
                parent["children"] = [c for c in parent["children"] if c != node]
                if not parent["children"]:
                    del parent["children"]
                extra_roots.append(node)
            else:
                nodes.append({"name": sk.names[node]} if sk.names[node] else {})
                node = len(nodes) - 1
                extra_roots.append(node)
        nodes[node]["mesh"] = mi
        if si is not None:
            nodes[node]["skin"] = int(si)


def _animation_jsons(rig: Rig, blob: BufferBuilder) -> list[dict]:
    """The glTF animations (those with channels), their keys appended to ``blob``: rotations
    made continuous (no sign flips between keys), rotation and weight keys that a normalized
    integer type holds exactly stored as those integers."""
    sk = rig.skeleton
    animations = []
    for anim in rig.animations:
        samplers, channels = [], []
        who = f"animation {anim.label!r}"
        for c in anim.channels:
            t32 = float32_values(c.times, f"{who}: key times")
            if t32.size > 1 and np.any(np.diff(t32) <= 0):
                raise Skin2GltfError(
                    f"{who}: key times of {node_title(sk.names, c.node)} are not "
                    "strictly increasing in float32"
                )
            values = c.values
            if c.path == "rotation" and c.interpolation != "CUBICSPLINE":
                values = quat.make_continuous(values, axis=0)
            flat = values.reshape(-1) if c.path == "weights" else values.reshape(
                -1, values.shape[-1])
            out = blob.key_output(c.path, flat, who)
            samplers.append({"input": blob.times(c.times), "output": out,
                             "interpolation": c.interpolation})
            channels.append({"sampler": len(samplers) - 1,
                             "target": {"node": int(c.node), "path": c.path}})
        if channels:
            entry = {"samplers": samplers, "channels": channels}
            if anim.name is not None:
                entry["name"] = anim.name
            entry.update(anim.extras)
            animations.append(entry)
    return animations


def _image_jsons(rig: Rig, blob: BufferBuilder) -> list[dict]:
    """The glTF images, their bytes (untouched) appended to ``blob`` as buffer views."""
    images = []
    for img in rig.scene.images:
        entry = {"bufferView": blob.view(img.data), "mimeType": img.mime_type}
        if img.name is not None:
            entry["name"] = img.name
        entry.update(img.extras)
        images.append(entry)
    return images


def extension_names(value: object) -> set[str]:
    """The names of every extension object in a glTF JSON value (``extras`` not looked in)."""
    return {name for key, item in json_entries(value)
            if key == "extensions" and isinstance(item, dict) for name in item}


def _declare_extensions(doc: dict) -> None:
    """Every extension object written is declared in ``extensionsUsed`` (the validator's
    UNDECLARED_EXTENSION), and ``extensionsRequired`` names only extensions still used (its
    UNUSED_EXTENSION_REQUIRED); the source's order first, then the others by name."""
    used = list(doc.get("extensionsUsed", []))
    body = {k: v for k, v in doc.items() if k not in ("extensionsUsed", "extensionsRequired")}
    used += sorted(extension_names(body) - set(used))
    required = [n for n in doc.get("extensionsRequired", []) if n in used]
    doc.pop("extensionsUsed", None)
    doc.pop("extensionsRequired", None)
    ordered = {}
    if used:
        ordered["extensionsUsed"] = used
    if required:
        ordered["extensionsRequired"] = required
    rest = dict(doc)
    doc.clear()
    doc.update(rest if not ordered else {**{k: rest[k] for k in ("asset",) if k in rest},
                                         **ordered, **rest})


def json_bytes(doc: dict) -> bytes:
    """The document as compact UTF-8 JSON, the same bytes for the same document."""
    try:
        return json.dumps(doc, separators=(",", ":"), allow_nan=False,
                          ensure_ascii=False).encode("utf-8")
    except ValueError as e:
        raise Skin2GltfError(f"the glTF JSON cannot be written: {e}") from None


GLB_MAX_BYTES = 2**32 - 1


def glb_frame(js: bytes, data_length: int) -> tuple[bytes, bytes, bytes]:
    """GLB framing around a JSON chunk and a BIN chunk of ``data_length`` bytes.

    Returns the header plus padded JSON chunk, the BIN chunk header, and the zero padding
    that follows the data. Refuses files past GLB's 4 GiB limit.
    """
    js = js + b" " * ((-len(js)) % 4)
    pad = b"\0" * ((-data_length) % 4)
    total = 12 + 8 + len(js) + (8 + data_length + len(pad) if data_length else 0)
    if total > GLB_MAX_BYTES:
        raise Skin2GltfError(f"a GLB holds at most {GLB_MAX_BYTES:,} bytes; this one would "
                             f"take {total:,} (write .gltf instead)")
    head = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
    bin_head = struct.pack("<I4s", data_length + len(pad), b"BIN\0") if data_length else b""
    return head, bin_head, pad if data_length else b""


def gltf_suffix(path: Path, embed: bool, what: str = "output") -> str:
    """The lower-case suffix of the glTF output ``path``, ``.glb`` or ``.gltf``; refused when
    it is neither (``what`` names the output in the message) or when ``embed`` asks a
    ``.glb`` to embed its buffer."""
    ext = path.suffix.lower()
    if ext not in (".glb", ".gltf"):
        raise Skin2GltfError(f"{path}: {what} must end in .glb or .gltf")
    if embed and ext == ".glb":
        # The flag is the sentence's subject here, not a prefix: the text stays as it was.
        raise Skin2GltfError(f"{path}: --embed applies to .gltf output only")
    return ext


def write_gltf(
    rig: Rig,
    path: str | Path,
    *,
    embed: bool = False,
    color_weights: bool = False,
    max_influences: int = 4,
) -> list[Path]:
    """Write ``rig`` as ``.glb`` or ``.gltf`` (with a ``<stem>.<hash8>.bin`` beside it unless
    ``embed``: the buffer is named by the first 8 hex digits of its SHA-256).

    Returns the paths written. Nothing is left behind if writing fails.
    """
    path = Path(path)
    gltf_suffix(path, embed)
    doc, blob = built_document(rig, color_weights=color_weights, max_influences=max_influences)
    return write_document(doc, blob, path, embed)


def glb_bytes(rig: Rig, *, color_weights: bool = False, max_influences: int = 4) -> bytes:
    """``rig`` as the ``.glb`` :func:`write_gltf` writes, in memory (for a file that embeds
    it, such as the page of ``preview -o rig.html``)."""
    doc, blob = built_document(rig, color_weights=color_weights, max_influences=max_influences)
    head, bin_head, pad = glb_frame(json_bytes(doc), blob.padded_size if blob.size else 0)
    return head + (bin_head + blob.data() + pad if blob.size else b"")


def write_document(doc: dict, blob: BufferBuilder, path: Path, embed: bool) -> list[Path]:
    """Write the glTF JSON ``doc`` with the buffer ``blob`` builds (its first buffer) as
    ``path`` (``.glb``, or ``.gltf`` with a ``.bin`` beside it unless ``embed``)."""
    ext = gltf_suffix(path, embed)
    # The buffer is written part after part, never joined into one more copy of itself (an
    # embedded buffer, base64 in the JSON, excepted).
    if ext == ".glb":
        head, bin_head, pad = glb_frame(json_bytes(doc), blob.padded_size if blob.size else 0)

        def fill_glb(f: BinaryIO) -> None:
            f.write(head)
            if blob.size:
                f.write(bin_head)
                blob.write_to(f.write)
                f.write(pad)

        write_gltf_file(path, fill_glb)
        return [path]
    if embed or not blob.size:
        if blob.size:
            doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + \
                base64.b64encode(blob.data()).decode("ascii")
        js = json_bytes(doc)
        write_gltf_file(path, lambda f: f.write(js))
        return [path]

    def named(uri: str) -> bytes:
        doc["buffers"][0]["uri"] = uri
        return json_bytes(doc)

    # The buffer is named by its content (<stem>.<hash8>.bin), so the new pair replaces the
    # old one as a unit (see skin2gltf.io.atomic.write_gltf_with_bin).
    return write_gltf_with_bin(path, lambda f: blob.write_to(f.write), named)
