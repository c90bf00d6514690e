"""Skinned glTF 2.0 writer (.glb, .gltf with a .bin beside it, or .gltf with a data URI).

Knows the file format; all geometry comes from the rig and the core. Values are float64 in
the rig and become float32 little-endian here; matrices are transposed to glTF's
column-major order here and nowhere else.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pygltflib as g

from .. import __version__, quat
from ..errors import Skin2GltfError
from ..geometry import vertex_normals
from ..rig import Rig
from ..skinning import limit_influences, weight_colors
from .files import write_many_atomic

GENERATOR = f"skin2gltf {__version__}"
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
COMPONENTS = {
    np.dtype("<f4"): g.FLOAT,
    np.dtype("u1"): g.UNSIGNED_BYTE,
    np.dtype("<u2"): g.UNSIGNED_SHORT,
    np.dtype("<u4"): g.UNSIGNED_INT,
}


class BufferBuilder:
    """Accumulates one binary buffer and its views and accessors (each view 4-byte aligned)."""

    def __init__(self, doc: g.GLTF2) -> None:
        self.doc = doc
        self.parts: list[bytes] = []
        self.size = 0
        self._inputs: dict[bytes, int] = {}

    def accessor(
        self,
        data: np.ndarray,
        *,
        target: int | None = None,
        minmax: bool = False,
        width: int | None = None,
    ) -> int:
        """Append ``data`` (count, width) as a new buffer view and accessor; return its index."""
        data = np.ascontiguousarray(data)
        count = data.shape[0]
        width = width or (int(np.prod(data.shape[1:])) if data.ndim > 1 else 1)
        raw = data.tobytes()
        pad = (-self.size) % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        self.doc.bufferViews.append(
            g.BufferView(buffer=0, byteOffset=self.size, byteLength=len(raw), target=target)
        )
        self.parts.append(raw)
        self.size += len(raw)
        acc = g.Accessor(
            bufferView=len(self.doc.bufferViews) - 1,
            componentType=COMPONENTS[data.dtype],
            count=count,
            type=TYPES[width],
        )
        if minmax:
            flat = data.reshape(count, width)
            acc.min = flat.min(axis=0).tolist()
            acc.max = flat.max(axis=0).tolist()
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def times(self, times: np.ndarray) -> int:
        """Accessor of a sampler input, shared between samplers with the same key times."""
        t32 = times.astype("<f4")
        key = t32.tobytes()
        if key not in self._inputs:
            self._inputs[key] = self.accessor(t32, minmax=True)
        return self._inputs[key]

    def data(self) -> bytes:
        out = b"".join(self.parts)
        return out + b"\0" * ((-len(out)) % 4)


def _f32(a: np.ndarray, what: str) -> np.ndarray:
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


def _skeleton_root(parents: np.ndarray, joints: np.ndarray) -> int | None:
    """Lowest common ancestor (or self) of all skin joints, None if they are in several trees."""

    def chain(j: int) -> list[int]:
        out = [j]
        while parents[out[-1]] >= 0:
            out.append(int(parents[out[-1]]))
        return out[::-1]

    common: list[int] | None = None
    for j in joints:
        c = chain(int(j))
        if common is None:
            common = c
        else:
            n = 0
            while n < min(len(common), len(c)) and common[n] == c[n]:
                n += 1
            common = common[:n]
    return common[-1] if common else None


def build_document(
    rig: Rig, *, color_weights: bool = False, max_influences: int = 4
) -> tuple[g.GLTF2, bytes]:
    """The glTF document and its binary buffer for ``rig``.

    Parameters
    ----------
    rig : the rig, already in Y-up glTF space.
    color_weights : add COLOR_0 showing the weights (see :func:`weight_colors`).
    max_influences : 4 (JOINTS_0/WEIGHTS_0) or 8 (also JOINTS_1/WEIGHTS_1).
    """
    if not 1 <= max_influences <= 8:
        raise Skin2GltfError(f"--max-influences: {max_influences} is not between 1 and 8")
    doc = g.GLTF2(asset=g.Asset(version="2.0", generator=GENERATOR))
    blob = BufferBuilder(doc)
    sk = rig.skeleton
    n = len(sk)

    for j in range(n):
        node = g.Node(name=sk.names[j])
        t, r, s = sk.translations[j], sk.rotations[j], sk.scales[j]
        if np.any(t != 0.0):
            node.translation = t.tolist()
        if np.any(r != quat.IDENTITY):
            node.rotation = r.tolist()
        if np.any(s != 1.0):
            node.scale = s.tolist()
        children = sk.children(j)
        if children:
            node.children = children
        doc.nodes.append(node)

    joint_type = np.dtype("u1") if len(rig.skin.joints) < 256 else np.dtype("<u2")
    ibm = np.swapaxes(rig.skin.inverse_binds, 1, 2)  # column-major for glTF
    ibm_acc = blob.accessor(_f32(ibm, f"skin {rig.skin.name!r}").reshape(-1, 16), width=16)
    doc.skins.append(
        g.Skin(
            name=rig.skin.name,
            joints=[int(j) for j in rig.skin.joints],
            skeleton=_skeleton_root(sk.parents, rig.skin.joints),
            inverseBindMatrices=ibm_acc,
        )
    )

    for mesh in rig.meshes:
        attrs = g.Attributes()
        attrs.POSITION = blob.accessor(_f32(mesh.positions, f"mesh {mesh.name!r}: positions"),
                                        target=ARRAY_BUFFER, minmax=True)
        normals = mesh.normals if mesh.normals is not None else vertex_normals(
            mesh.positions, mesh.faces
        )
        attrs.NORMAL = blob.accessor(_f32(normals, f"mesh {mesh.name!r}: normals"),
                                      target=ARRAY_BUFFER)
        if mesh.uvs is not None:
            attrs.TEXCOORD_0 = blob.accessor(_f32(mesh.uvs, f"mesh {mesh.name!r}: uvs"),
                                              target=ARRAY_BUFFER)
        if color_weights:
            rgb = weight_colors(mesh.joints, mesh.weights)
            attrs.COLOR_0 = blob.accessor(_f32(rgb, "colours"), target=ARRAY_BUFFER)
        joints, weights = limit_influences(mesh.joints, mesh.weights, max_influences)
        w32 = _weights32(weights)
        for k in range(-(-max_influences // 4)):  # sets of four, the last padded with zeros
            pad = ((0, 0), (0, max(0, 4 * k + 4 - max_influences)))
            jk, wk = (np.pad(a, pad)[:, 4 * k : 4 * k + 4] for a in (joints, w32))
            if k and not np.any(wk > 0.0):
                break  # no vertex needs a second set
            setattr(attrs, f"JOINTS_{k}", blob.accessor(jk.astype(joint_type), target=ARRAY_BUFFER))
            setattr(attrs, f"WEIGHTS_{k}", blob.accessor(wk, target=ARRAY_BUFFER))
        index_type = np.dtype("<u2") if mesh.positions.shape[0] < 65536 else np.dtype("<u4")
        indices = blob.accessor(
            mesh.faces.reshape(-1).astype(index_type), target=ELEMENT_ARRAY_BUFFER
        )
        doc.meshes.append(
            g.Mesh(name=mesh.name, primitives=[g.Primitive(attributes=attrs, indices=indices)])
        )
        doc.nodes.append(g.Node(name=mesh.name, mesh=len(doc.meshes) - 1, skin=0))

    for anim in rig.animations:
        samplers, channels = [], []
        for c in anim.channels:
            t32 = _f32(c.times, f"animation {anim.name!r}: key times")
            if t32.size > 1 and np.any(np.diff(t32) <= 0):
                raise Skin2GltfError(
                    f"animation {anim.name!r}: key times of node {sk.names[c.node]!r} are not "
                    "strictly increasing in float32"
                )
            values = c.values
            if c.path == "rotation" and c.interpolation != "CUBICSPLINE":
                values = quat.make_continuous(values, axis=0)
            out = blob.accessor(_f32(values.reshape(-1, values.shape[-1]),
                                     f"animation {anim.name!r}: {c.path} keys"))
            samplers.append(
                g.AnimationSampler(input=blob.times(c.times), output=out,
                                   interpolation=c.interpolation)
            )
            channels.append(
                g.AnimationChannel(
                    sampler=len(samplers) - 1,
                    target=g.AnimationChannelTarget(node=c.node, path=c.path),
                )
            )
        if channels:
            doc.animations.append(g.Animation(name=anim.name, samplers=samplers,
                                              channels=channels))

    doc.scenes.append(
        g.Scene(name=rig.name, nodes=sk.roots + list(range(n, n + len(rig.meshes))))
    )
    doc.scene = 0
    data = blob.data()
    doc.buffers.append(g.Buffer(byteLength=len(data)))
    return doc, data


def json_bytes(doc: g.GLTF2) -> bytes:
    """The document as compact UTF-8 JSON, the same bytes for the same document."""
    text = doc.gltf_to_json(separators=(",", ":"), indent=None)
    # Re-dump to drop pygltflib's empty defaults consistently and keep key order stable.
    return json.dumps(json.loads(text), separators=(",", ":")).encode("utf-8")


def glb_bytes(doc: g.GLTF2, data: bytes) -> bytes:
    """A GLB container: header, JSON chunk padded with spaces, BIN chunk padded with zeros."""
    js = json_bytes(doc)
    js += b" " * ((-len(js)) % 4)
    data += b"\0" * ((-len(data)) % 4)
    total = 12 + 8 + len(js) + 8 + len(data)
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(js), b"JSON"),
            js,
            struct.pack("<I4s", len(data), b"BIN\0"),
            data,
        ]
    )


def write_gltf(
    rig: Rig,
    path: str | Path,
    *,
    embed: bool = False,
    color_weights: bool = False,
    max_influences: int = 4,
) -> list[Path]:
    """Write ``rig`` as ``.glb`` or ``.gltf`` (with a ``.bin`` beside it unless ``embed``).

    Returns the paths written. Nothing is left behind if writing fails.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".glb", ".gltf"):
        raise Skin2GltfError(f"{path}: output must end in .glb or .gltf")
    if embed and ext == ".glb":
        raise Skin2GltfError(f"{path}: --embed applies to .gltf output only")
    doc, data = build_document(rig, color_weights=color_weights, max_influences=max_influences)
    if ext == ".glb":
        payload = glb_bytes(doc, data)
        write_many_atomic([(path, lambda f: f.write(payload))])
        return [path]
    if embed:
        doc.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(
            data
        ).decode("ascii")
        js = json_bytes(doc)
        write_many_atomic([(path, lambda f: f.write(js))])
        return [path]
    bin_path = path.with_suffix(".bin")
    doc.buffers[0].uri = bin_path.name
    js = json_bytes(doc)
    write_many_atomic([(bin_path, lambda f: f.write(data)), (path, lambda f: f.write(js))])
    return [path, bin_path]
