"""Vertex-animation glTF: a baked cache as morph targets, for viewers that do not skin.

The file holds one mesh at the scene root (no skin, no skeleton) with one primitive per rig mesh:
the rest positions, and one morph target per sampled frame whose POSITION (and, with normals,
NORMAL) is the difference between that frame and the rest mesh. One animation with a single STEP
``weights`` channel shows one target at a time: at key ``f`` (time ``times[f]``) the weights are
one-hot ``f``. The mesh's default weights show frame 0, so a viewer that does not play animations
shows the first frame.

Targets are streamed: the caller passes a function that yields the frames chunk by chunk, so the
cache never has to fit in memory. ``.gltf`` with a ``.bin`` beside it is written in one pass (the
``.bin`` first, then the JSON with the targets' min/max); ``.glb`` and ``--embed`` need the
min/max before the data, so they read the chunks twice.
"""

from __future__ import annotations

import base64
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from .. import skinning
from ..errors import Skin2GltfError
from ..playback import check_bake_times
from ..rig import Mesh, Rig
from .atomic import write_gltf_file, write_gltf_with_bin
from .gltf_document import FLOAT_ONLY, GltfDocument
from .gltf_write import (
    ARRAY_BUFFER,
    ELEMENT_ARRAY_BUFFER,
    GENERATOR,
    BufferBuilder,
    glb_frame,
    gltf_suffix,
    index_dtype,
    json_bytes,
)

#: Most frames (morph targets) one file may hold. Every target is a full copy of the mesh, every
#: key of the weights channel lists every target (F * F floats), and three.js keeps all targets
#: in one texture array whose layer count WebGL 2 only guarantees up to 256 (desktop GPUs
#: commonly allow 2048).
MAX_MORPH_FRAMES = 1024

#: One chunk of baked frames: (index of its first frame, positions (n, V, 3) float32,
#: normals (n, V, 3) float32 or None). V counts the vertices of all rig meshes, in mesh order.
Chunk = tuple[int, np.ndarray, "np.ndarray | None"]


def write_morph_gltf(
    rig: Rig,
    times: ArrayLike,
    positions: ArrayLike,
    path: str | Path,
    *,
    normals: ArrayLike | None = None,
    embed: bool = False,
) -> list[Path]:
    """Write baked frames already in memory as a morph-target glTF.

    Parameters
    ----------
    rig : the rig whose meshes were baked (rest positions, faces, UVs come from it).
    times : (F,) strictly increasing seconds of the frames.
    positions : (F, V, 3) world-space (Y-up) positions; V is the vertex count of all of
        ``rig.meshes`` concatenated in order.
    path : ``.glb`` or ``.gltf`` (with a ``.bin`` beside it unless ``embed``).
    normals : optional (F, V, 3) unit normals, stored as NORMAL target deltas.

    Returns
    -------
    The paths written.
    """
    p = np.asarray(positions, dtype=np.float32)
    n = None if normals is None else np.asarray(normals, dtype=np.float32)
    if p.ndim != 3 or p.shape[2] != 3 or (n is not None and n.shape != p.shape):
        raise Skin2GltfError(f"{path}: positions must be (frames, vertices, 3), not {p.shape}")
    return write_morph_chunks(
        rig, times, lambda: [(0, p, n)], path, with_normals=n is not None, embed=embed
    )


class _Targets:
    """The streamed part of the buffer: every frame's target deltas, frame after frame."""

    def __init__(self, rig: Rig, frames: int, with_normals: bool) -> None:
        # One primitive per rig mesh that has vertices (glTF accessors cannot be empty).
        self.meshes: list[Mesh] = []
        self.slices: list[slice] = []
        start = 0
        for m in rig.meshes:
            if m.positions.shape[0]:
                self.meshes.append(m)
                self.slices.append(slice(start, start + m.positions.shape[0]))
            start += m.positions.shape[0]
        self.vertex_count = start
        self.frames = frames
        self.with_normals = with_normals
        self.rest = np.concatenate([m.positions for m in rig.meshes]).astype("<f4")
        self.rest_normals = np.concatenate([_unit_normals(m) for m in rig.meshes]).astype("<f4")
        attrs = 2 if with_normals else 1
        self.nbytes = frames * self.vertex_count * 12 * attrs
        # min/max of every frame's POSITION delta, per primitive: (F, P, 2, 3)
        self.minmax = np.zeros((frames, len(self.slices), 2, 3), dtype="<f4")
        self.seen = np.zeros(frames, dtype=bool)

    def stream(self, chunks: Iterable[Chunk], write: Callable[[bytes], object] | None) -> None:
        """Check the chunks, record min/max, and pass every delta's bytes to ``write``."""
        for first, pos, nrm in chunks:
            pos = np.asarray(pos)
            if pos.ndim != 3 or pos.shape[1:] != (self.vertex_count, 3):
                raise Skin2GltfError(
                    f"morph glTF: frames of shape {pos.shape[1:]}, not ({self.vertex_count}, 3)"
                )
            if self.with_normals and nrm is None:
                raise Skin2GltfError("morph glTF: normals were asked for but not baked")
            for i in range(pos.shape[0]):
                f = first + i
                if not 0 <= f < self.frames or self.seen[f]:
                    raise Skin2GltfError(f"morph glTF: frame {f} is out of order")
                self.seen[f] = True
                delta = pos[i].astype("<f4", copy=False) - self.rest
                ndelta = None
                if self.with_normals:
                    ndelta = nrm[i].astype("<f4", copy=False) - self.rest_normals
                for p, s in enumerate(self.slices):
                    d = delta[s]
                    self.minmax[f, p, 0] = d.min(axis=0)
                    self.minmax[f, p, 1] = d.max(axis=0)
                    if write is not None:
                        write(memoryview(np.ascontiguousarray(d)).cast("B"))
                        if ndelta is not None:
                            write(memoryview(np.ascontiguousarray(ndelta[s])).cast("B"))
        if not self.seen.all():
            missing = int(np.flatnonzero(~self.seen)[0])
            raise Skin2GltfError(f"morph glTF: frame {missing} was never baked")
        self.seen[:] = False

    def add_to(self, doc: dict, offset: int) -> list[list[dict[str, int]]]:
        """Buffer views and accessors of the targets, starting at ``offset`` in buffer 0.

        Returns the ``targets`` list of every primitive.
        """
        per_prim: list[list[dict[str, int]]] = [[] for _ in self.slices]
        for f in range(self.frames):
            for p, s in enumerate(self.slices):
                count = s.stop - s.start
                target = {}
                names = ("POSITION", "NORMAL") if self.with_normals else ("POSITION",)
                for name in names:
                    doc["bufferViews"].append({"buffer": 0, "byteOffset": offset,
                                               "byteLength": count * 12,
                                               "target": ARRAY_BUFFER})
                    offset += count * 12
                    acc = {"bufferView": len(doc["bufferViews"]) - 1, "componentType": 5126,
                           "count": count, "type": "VEC3"}
                    if name == "POSITION":
                        acc["min"] = self.minmax[f, p, 0].tolist()
                        acc["max"] = self.minmax[f, p, 1].tolist()
                    doc["accessors"].append(acc)
                    target[name] = len(doc["accessors"]) - 1
                per_prim[p].append(target)
        return per_prim


def _unit_normals(mesh: Mesh) -> np.ndarray:
    assert mesh.normals is not None  # write_morph_chunks gives every mesh normals
    n = np.asarray(mesh.normals, dtype=np.float64)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    # A vertex without faces has no normal; any unit vector keeps the validator quiet.
    return np.where(length > 0.0, n / np.where(length > 0.0, length, 1.0), [[0.0, 1.0, 0.0]])


def _check_frame_times(times: ArrayLike, path: Path) -> np.ndarray:
    t = check_bake_times(times, path)
    if t.size > MAX_MORPH_FRAMES:
        raise Skin2GltfError(
            f"{path}: {t.size} frames is more than the {MAX_MORPH_FRAMES} morph targets a "
            "vertex-animation glTF may hold; lower --fps or shorten --start/--end"
        )
    # The times are stored as float32: distinct float64 times may collide.
    if np.any(np.diff(t.astype("<f4")) <= 0):
        raise Skin2GltfError(f"{path}: frame times are not strictly increasing in float32")
    return t


def _document(rig: Rig, times: np.ndarray, targets: _Targets) -> tuple[dict, bytes]:
    """The whole document (buffer 0 without its uri) and the leading, in-memory part of its
    buffer; the streamed targets follow that part. The rig's look (materials, textures,
    samplers, images) is kept, each primitive with its material."""
    doc: dict = {"asset": {"version": "2.0", "generator": GENERATOR}}
    blob = BufferBuilder(doc)
    frames = times.shape[0]
    primitives = []
    for mesh, s in zip(targets.meshes, targets.slices, strict=True):
        attrs = {"POSITION": blob.accessor(targets.rest[s], target=ARRAY_BUFFER, minmax=True),
                 "NORMAL": blob.accessor(targets.rest_normals[s], target=ARRAY_BUFFER)}
        if mesh.uvs is not None:
            attrs["TEXCOORD_0"] = blob.accessor(mesh.uvs.astype("<f4"), target=ARRAY_BUFFER)
        for key, a in mesh.attributes.items():
            if key.startswith(("TEXCOORD_", "COLOR_")):
                attrs[key] = blob.accessor(a.astype("<f4"), target=ARRAY_BUFFER)
        prim: dict = {"attributes": attrs}
        if mesh.faces.size:
            prim["indices"] = blob.accessor(
                mesh.faces.reshape(-1).astype(index_dtype(mesh.positions.shape[0])),
                target=ELEMENT_ARRAY_BUFFER,
            )
        if mesh.material is not None:
            prim["material"] = int(mesh.material)
        primitives.append(prim)
    weights_in = blob.times(times)
    weights_out = blob.accessor(np.eye(frames, dtype="<f4").reshape(-1))
    sc = rig.scene
    images = []
    for img in sc.images:
        entry = {"bufferView": blob.view(img.data), "mimeType": img.mime_type}
        if img.name is not None:
            entry["name"] = img.name
        images.append(entry)
    data = blob.data()
    for prim, tlist in zip(primitives, targets.add_to(doc, len(data)), strict=True):
        prim["targets"] = tlist
    first = [1.0] + [0.0] * (frames - 1)
    doc["meshes"] = [{"name": rig.name, "primitives": primitives, "weights": first}]
    doc["nodes"] = [{"name": rig.name, "mesh": 0}]
    doc["animations"] = [{
        "name": rig.name + "_baked",
        "samplers": [{"input": weights_in, "output": weights_out, "interpolation": "STEP"}],
        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
    }]
    for key, items in (("materials", sc.materials), ("textures", sc.textures),
                       ("samplers", sc.samplers), ("images", images)):
        if items:
            doc[key] = items
    for key, names in (("extensionsUsed", sc.extensions_used),
                       ("extensionsRequired", sc.extensions_required)):
        if names:
            doc[key] = list(names)
    doc["scenes"] = [{"name": rig.name, "nodes": [0]}]
    doc["scene"] = 0
    doc["buffers"] = [{"byteLength": len(data) + targets.nbytes}]
    return doc, data


def morph_passes(ext: str, embed: bool) -> int:
    """How often :func:`write_morph_chunks` reads the chunks for an output ending in ``ext``
    (``.glb`` or ``.gltf``): once for a ``.gltf`` with a ``.bin``, twice otherwise."""
    return 1 if ext.lower() == ".gltf" and not embed else 2


def morph_bytes(rig: Rig, times: ArrayLike, path: str | Path, *, with_normals: bool = False,
                embed: bool = False) -> int:
    """About how many bytes :func:`write_morph_chunks` writes for ``rig`` at ``times`` into
    ``path`` (both files of a ``.gltf`` with its ``.bin``), without baking: the binary part is
    exact, the JSON is laid out with every target's min/max at zero, whose printed length
    differs from the baked values' by up to about 100 bytes a frame and mesh."""
    path = Path(path)
    ext = gltf_suffix(path, embed, "a vertex-animation glTF")
    t = _check_frame_times(times, path)
    rig = skinning.with_normals(rig)
    targets = _Targets(rig, t.shape[0], with_normals)
    doc, data = _document(rig, t, targets)
    binary = len(data) + targets.nbytes
    if ext == ".glb":
        js = len(json_bytes(doc))
        return 12 + 8 + js + (-js) % 4 + (8 + binary + (-binary) % 4 if binary else 0)
    if embed:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64,"
        return len(json_bytes(doc)) + 4 * ((binary + 2) // 3)
    doc["buffers"][0]["uri"] = f"{path.stem}.01234567.bin"
    return len(json_bytes(doc)) + binary


def write_morph_chunks(
    rig: Rig,
    times: ArrayLike,
    chunks: Callable[[], Iterable[Chunk]],
    path: str | Path,
    *,
    with_normals: bool = False,
    embed: bool = False,
) -> list[Path]:
    """Write a morph-target glTF from frames produced chunk by chunk.

    Parameters
    ----------
    rig, times, path, embed : as :func:`write_morph_gltf`.
    chunks : called once or twice (see the module docstring); each call returns a fresh iterable
        of :data:`Chunk` covering every frame exactly once, in any chunking. Arrays may be reused
        between chunks.
    with_normals : the chunks carry normals, to be stored as NORMAL target deltas.

    Returns
    -------
    The paths written; nothing is left behind on failure.
    """
    path = Path(path)
    ext = gltf_suffix(path, embed, "a vertex-animation glTF")
    if not any(m.positions.shape[0] for m in rig.meshes):
        raise Skin2GltfError(f"{path}: the rig has no mesh vertices to bake")
    t = _check_frame_times(times, path)
    rig = skinning.with_normals(rig)
    targets = _Targets(rig, t.shape[0], with_normals)

    if morph_passes(ext, embed) == 1:
        return _write_with_bin(rig, t, targets, chunks, path)
    targets.stream(chunks(), None)  # first pass: min/max only
    doc, data = _document(rig, t, targets)
    if embed:
        _write_embedded(doc, data, targets, chunks, path)
    else:
        _write_glb(doc, data, targets, chunks, path)
    return [path]


def _write_with_bin(rig: Rig, t: np.ndarray, targets: _Targets,
                    chunks: Callable[[], Iterable[Chunk]], path: Path) -> list[Path]:
    """A ``.gltf`` and its ``.bin`` in one pass: the ``.bin`` first, then the JSON."""
    state: dict[str, dict] = {}

    def fill_bin(f: BinaryIO) -> None:
        _, data = _document(rig, t, targets)  # the leading part needs no min/max
        f.write(data)
        targets.stream(chunks(), f.write)
        state["doc"], _ = _document(rig, t, targets)

    def named(uri: str) -> bytes:
        state["doc"]["buffers"][0]["uri"] = uri
        return json_bytes(state["doc"])

    return write_gltf_with_bin(path, fill_bin, named)  # <stem>.<hash8>.bin, as a unit


def _write_embedded(doc: dict, data: bytes, targets: _Targets,
                    chunks: Callable[[], Iterable[Chunk]], path: Path) -> None:
    """A ``.gltf`` with its buffer inside as a data URI (the second pass over the chunks)."""
    marker = "@@skin2gltf-buffer@@"
    doc["buffers"][0]["uri"] = marker
    head, tail = json_bytes(doc).split(marker.encode("ascii"))

    def fill_embedded(f: BinaryIO) -> None:
        f.write(head + b"data:application/octet-stream;base64,")
        enc = _Base64Writer(f)
        enc.write(data)
        targets.stream(chunks(), enc.write)
        enc.close()
        f.write(tail)

    write_gltf_file(path, fill_embedded)


def _write_glb(doc: dict, data: bytes, targets: _Targets,
               chunks: Callable[[], Iterable[Chunk]], path: Path) -> None:
    """A ``.glb`` (the second pass over the chunks)."""
    try:
        head, bin_head, pad = glb_frame(json_bytes(doc), len(data) + targets.nbytes)
    except Skin2GltfError as e:
        raise Skin2GltfError(f"{path}: {e}") from None

    def fill_glb(f: BinaryIO) -> None:
        f.write(head)
        f.write(bin_head)
        f.write(data)
        targets.stream(chunks(), f.write)
        f.write(pad)

    write_gltf_file(path, fill_glb)


class _Base64Writer:
    """Streams base64 of everything written to it; 3-byte groups never straddle two writes."""

    def __init__(self, f: BinaryIO) -> None:
        self.f = f
        self.rest = b""

    def write(self, data: bytes | memoryview) -> None:
        buf = self.rest + bytes(data)
        cut = len(buf) - len(buf) % 3
        self.f.write(base64.b64encode(buf[:cut]))
        self.rest = buf[cut:]

    def close(self) -> None:
        self.f.write(base64.b64encode(self.rest))
        self.rest = b""


def _vec3(doc: GltfDocument, pointer: str, key: str, count: int | None = None) -> np.ndarray:
    """The VEC3 float accessor ``pointer/key`` (of ``count`` values, when given)."""
    where = f"{pointer}/{key}"
    a = doc.accessor(doc.index(pointer, key, "accessors"), where, ("VEC3",), FLOAT_ONLY)
    if count is not None and a.shape[0] != count:
        raise doc.fail(where, f"holds {a.shape[0]} values for {count} vertices")
    return a


def _primitive_frames(doc: GltfDocument, pp: str, frames: int
                      ) -> tuple[np.ndarray, np.ndarray | None]:
    """Positions (F, V, 3) and normals (or None) of every frame of the primitive at ``pp``."""
    targets = doc.get(pp, "targets", list)
    if len(targets) != frames:
        raise doc.fail(f"{pp}/targets", f"{len(targets)} morph targets for {frames} frames")
    attrs = f"{pp}/attributes"
    doc.get(pp, "attributes", dict)
    base = _vec3(doc, attrs, "POSITION")
    v = base.shape[0]
    pos = np.empty((frames, v, 3), dtype=np.float32)
    with_normals = all(isinstance(t, dict) and "NORMAL" in t for t in targets)
    nrm = np.empty((frames, v, 3), dtype=np.float32) if with_normals else None
    nbase = _vec3(doc, attrs, "NORMAL", v) if with_normals else None
    for k in range(len(targets)):
        tp = f"{pp}/targets/{k}"
        pos[k] = base + _vec3(doc, tp, "POSITION", v)
        if nrm is not None:
            nrm[k] = nbase + _vec3(doc, tp, "NORMAL", v)
    return pos, nrm


def read_morph_gltf(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Read back a file written by :func:`write_morph_chunks`.

    Returns times (F,) float64 (the weights channel's keys), positions (F, V, 3) float32 (rest
    plus each frame's target, primitives concatenated in order) and normals (F, V, 3) float32
    when the targets have NORMAL deltas, else None. The file is parsed and checked by
    :class:`~skin2gltf.io.gltf_document.GltfDocument`, so bad input names its JSON pointer.
    """
    doc = GltfDocument(path)
    what = "not a skin2gltf vertex-animation glTF"
    if not doc.array("animations"):
        raise doc.fail("/animations", f"is empty: {what}")
    ap = "/animations/0"
    samplers = doc.get(ap, "samplers", list)
    if not doc.get(ap, "channels", list):
        raise doc.fail(f"{ap}/channels", f"is empty: {what}")
    cp = f"{ap}/channels/0"
    tp = f"{cp}/target"
    if doc.get(cp, "target", dict).get("path") != "weights":
        raise doc.fail(f"{tp}/path", f"is not 'weights': {what}")
    node = doc.index(tp, "node", "nodes")
    s_i = doc.check_index(f"{cp}/sampler", doc.at(cp).get("sampler"), len(samplers), "sampler")
    spp = f"{ap}/samplers/{s_i}"
    times = doc.accessor(doc.index(spp, "input", "accessors"), f"{spp}/input", ("SCALAR",),
                         FLOAT_ONLY).reshape(-1)
    mp = f"/meshes/{doc.index(f'/nodes/{node}', 'mesh', 'meshes')}"
    prims = doc.get(mp, "primitives", list)
    if not prims:
        raise doc.fail(f"{mp}/primitives", "is empty")

    pos_parts, nrm_parts = [], []
    for pi in range(len(prims)):
        pos, nrm = _primitive_frames(doc, f"{mp}/primitives/{pi}", times.size)
        pos_parts.append(pos)
        nrm_parts.append(nrm)
    normals = None
    if all(n is not None for n in nrm_parts):
        normals = np.concatenate(nrm_parts, axis=1)
    return times, np.concatenate(pos_parts, axis=1), normals
