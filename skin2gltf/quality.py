"""Deformation quality metrics: volume, edge stretch, flipped triangles, cylinder pinch/bulge.

Pure numpy (scipy for welding), no I/O, float64, batched over frames. The report of
:func:`quality_report` is plain JSON-ready data (floats, ints, None where a metric does not
apply), laid out as ``skin2gltf quality --json`` prints it.

Definitions
-----------
volume ratio
    ``V / V0`` with ``V = sum_t p0 . (p1 x p2) / 6`` over the triangles (divergence
    theorem) of the closed meshes; ``V0`` at the rest (bind) positions. A mesh is closed when,
    after welding coincident positions (:func:`weld`), every edge is used by exactly two
    triangles, once in each direction (closed and consistently wound, which the divergence
    theorem needs). None when no mesh is closed.
edge ratio
    Posed over rest length of every unique edge (edges of zero rest length are skipped);
    the share of edges outside ``[0.9, 1.1]`` is reported too.
flipped triangles
    Triangles whose posed normal points against their rest normal turned by the triangle's
    own blended rotation (the normalised, hemisphere-aligned blend of its joints'
    quaternions with the average of its corners' weights), i.e. triangles turned inside
    out relative to how the skeleton turns them. Degenerate rest triangles are skipped; a
    triangle collapsed to zero area does not count.
ring ratio and bulge (generated cylinder only, :class:`CylinderInfo`)
    Ring ratio: the mean distance of the middle ring's vertices (the ring at ``y = L/2``) to
    joint 1's posed position, over ``r``: 1 for a perfect elbow, about 0.86 for LBS at 90
    degrees, 0 for LBS at a 180 degree twist. Bulge: the largest distance of any vertex to
    the posed bone segments (joint 0 to 1 and 1 to 2), over ``r``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import deformers, quat, transforms
from .deformers import Deformer
from .dtypes import F64, I64
from .errors import Skin2GltfError
from .evaluate import as_deformer, evaluate, matrices
from .geometry import is_closed, segment_distance, signed_volume, unique_edges
from .rig import Animation, Rig
from .skinning import flat_view

EDGE_BAND = (0.9, 1.1)
"""Edge ratios inside this band count as not stretched."""

WORST_KEYS = ("volume_ratio_min", "volume_ratio_max", "edge_ratio_min", "edge_ratio_max",
              "edges_outside_share", "flipped_triangles", "ring_ratio_min", "bulge_max")
FRAME_KEYS = ("time", "volume_ratio", "edge_ratio_min", "edge_ratio_max", "edges_outside_share",
              "flipped_triangles", "ring_ratio", "bulge")


# --------------------------------------------------------------------------- cylinder


@dataclass
class CylinderInfo:
    """What the cylinder metrics need to know about a generated cylinder rig.

    Attributes
    ----------
    radius, length : r and L of the cylinder (rest).
    mesh : index of the cylinder mesh in ``rig.meshes``.
    joints : (3,) skin joint indices of joints 0, 1 (the elbow) and 2 (the end).
    ring : (R,) int64 vertex indices of the middle ring (rest ``y = L/2``, on the side);
        empty when the cylinder has no ring there (ring metric then None).
    """

    radius: float
    length: float
    mesh: int
    joints: tuple[int, int, int]
    ring: I64

    def __post_init__(self) -> None:
        self.ring = np.asarray(self.ring, dtype=np.int64).reshape(-1)


def cylinder_info(rig: Rig, tolerance: float = 1e-4) -> CylinderInfo | None:
    """Recognise the generated cylinder by its shape, not its name; None for anything else.

    A rig qualifies when it has one mesh and a skin of three joints forming a chain
    ``0 -> 1 -> 2`` whose bind positions are collinear with joint 1 halfway, and every
    vertex lies between joint 0 and joint 2 along that axis, either on one radius ``r`` from
    it (the side and the cap rims) or on it (the cap centres), to ``tolerance`` times L (so
    float32 round trips through glTF still qualify).
    """
    if len(rig.meshes) != 1 or len(rig.skins) != 1 or rig.meshes[0].skin != 0:
        return None
    skin = rig.skins[0]
    if skin.joints.shape[0] != 3:
        return None
    nodes = skin.joints
    par = rig.skeleton.parents
    if par[nodes[1]] != nodes[0] or par[nodes[2]] != nodes[1]:
        return None
    heads = transforms.invert(skin.inverse_binds)[:, :3, 3]
    axis = heads[2] - heads[0]
    length = float(np.linalg.norm(axis))
    if not length > 0:
        return None
    tol = tolerance * length
    if np.linalg.norm(heads[1] - 0.5 * (heads[0] + heads[2])) > tol:
        return None
    u = axis / length
    p = rig.meshes[0].positions
    if p.shape[0] == 0:
        return None
    rel = p - heads[0]
    s = rel @ u
    radial = np.linalg.norm(rel - s[:, None] * u, axis=1)
    r = float(radial.max())
    if not r > tol:
        return None
    if abs(s.min()) > tol or abs(s.max() - length) > tol:
        return None
    if not np.all((np.abs(radial - r) <= tol) | (radial <= tol)):
        return None
    ring = np.flatnonzero((np.abs(s - 0.5 * length) <= tol) & (np.abs(radial - r) <= tol))
    return CylinderInfo(r, length, 0, (0, 1, 2), ring)


# --------------------------------------------------------------------------- per-frame metrics


class _MeshData:
    """Rest data of one mesh that every frame needs."""

    def __init__(self, positions: F64, faces: I64, joints: I64, weights: F64) -> None:
        self.faces = faces
        self.edges = unique_edges(faces)
        rest = np.linalg.norm(positions[self.edges[:, 1]] - positions[self.edges[:, 0]], axis=1)
        keep = rest > 0.0
        self.edges, self.rest_len = self.edges[keep], rest[keep]
        self.closed = is_closed(positions, faces)
        self.volume0 = float(signed_volume(positions, faces)) if self.closed else None
        tri = positions[faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        scale = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0))) if \
            positions.size else 0.0
        good = np.linalg.norm(n, axis=1) > 1e-12 * max(scale, 1e-300) ** 2
        self.tri = np.flatnonzero(good)
        self.rest_normals = n[good]
        k = joints.shape[1]
        tj = joints[faces[self.tri]].reshape(-1, 3 * k)
        tw = weights[faces[self.tri]].reshape(-1, 3 * k) / 3.0
        jc = int(joints.max(initial=0)) + 1
        cols, vals = deformers.padded_rows(deformers.weight_matrix(tj, tw, jc))
        self.tri_joints = np.where(cols >= 0, cols, 0)
        self.tri_weights = vals


#: Scales closer to 1 than this are float32 rounding of rigid inverse bind matrices.
UNIT_SCALE = 1e-5


def bind_scales(flat: Rig) -> list[float]:
    """The uniform scale from each mesh's stored positions to its bind pose, for every mesh of
    the flat view ``flat``: the cube root of the skinning matrices' determinant at the rest
    pose (the median over the joints the mesh uses). 1 for most files; a file whose inverse
    bind matrices carry a scale (a rig exported in centimetres; quantized positions, which
    KHR_mesh_quantization dequantizes through them) has its rest shape measured in the units
    it is posed in. A scale within float32 rounding of 1 (:data:`UNIT_SCALE`), or one that is
    zero or not finite, counts as 1; a mirroring bind counts by the size of its determinant."""
    _, skin = matrices(flat, None, np.zeros(1))
    dets = np.abs(np.linalg.det(skin[0, :, :3, :3]))
    out = []
    for m in flat.meshes:
        used = np.unique(m.joints[m.weights > 0])
        d = dets[used] if used.size else np.ones(1)
        s = float(np.cbrt(np.median(d)))
        out.append(s if np.isfinite(s) and s > 0.0 and abs(s - 1.0) > UNIT_SCALE else 1.0)
    return out


def _frame_metrics(data: list[_MeshData], posed: list[F64], q: F64) -> dict[str, Any]:
    """Metrics of F frames: dict of (F,) arrays (or None) for the mesh-wide metrics."""
    f = q.shape[0]
    ratios = []
    flipped = np.zeros(f, dtype=np.int64)
    vol = np.zeros(f)
    vol0 = 0.0
    closed = False
    for d, p in zip(data, posed, strict=True):
        if d.edges.size:
            length = np.linalg.norm(p[:, d.edges[:, 1]] - p[:, d.edges[:, 0]], axis=-1)
            ratios.append(length / d.rest_len)
        if d.closed:
            closed = True
            vol += signed_volume(p, d.faces)
            vol0 += d.volume0
        if d.tri.size:
            tri = p[:, d.faces[d.tri]]
            n = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
            rq = deformers.blended_rotations(d.tri_joints, d.tri_weights, q)
            ref = quat.rotate(rq, d.rest_normals[None])
            flipped += np.count_nonzero(np.sum(n * ref, axis=-1) < 0.0, axis=1)
    out: dict[str, Any] = {"flipped_triangles": flipped}
    if ratios:
        r = np.concatenate(ratios, axis=1)
        out["edge_ratio_min"] = r.min(axis=1)
        out["edge_ratio_max"] = r.max(axis=1)
        out["edges_outside_share"] = np.mean((r < EDGE_BAND[0]) | (r > EDGE_BAND[1]), axis=1)
    else:
        out["edge_ratio_min"] = out["edge_ratio_max"] = out["edges_outside_share"] = None
    out["volume_ratio"] = vol / vol0 if closed and vol0 != 0.0 else None
    return out


def _cylinder_metrics(info: CylinderInfo, p: F64, joint_pos: F64) -> tuple[F64 | None, F64]:
    """Ring ratio (F,) or None, and bulge (F,), from posed positions (F, V, 3) and the three
    joints' posed positions (F, 3, 3)."""
    r = info.radius
    ring = None
    if info.ring.size:
        ring = np.linalg.norm(p[:, info.ring] - joint_pos[:, 1, None], axis=-1).mean(axis=1) / r
    d = np.minimum(segment_distance(p, joint_pos[:, 0], joint_pos[:, 1]),
                   segment_distance(p, joint_pos[:, 1], joint_pos[:, 2]))
    return ring, d.max(axis=1) / r


def _py(x: Any) -> Any:
    if x is None:
        return None
    if isinstance(x, np.integer | int):
        return int(x)
    return float(x)


def quality_report(
    rig: Rig,
    animation: Animation | None,
    times: ArrayLike,
    deformer: Deformer | str = "lbs",
    cylinder: CylinderInfo | str | None = "auto",
    frames_per_chunk: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Quality metrics of a clip skinned by ``deformer``, per sampled frame and worst.

    Parameters
    ----------
    rig : the rig; animation : the clip (None: the bind pose); times : (F,) seconds.
    deformer : a :class:`~skin2gltf.deformers.Deformer` or a method name of
        :data:`skin2gltf.deformers.METHODS`.
    cylinder : :class:`CylinderInfo` for the ring and bulge metrics, ``'auto'`` to use
        :func:`cylinder_info` (recognises a generated cylinder, also read back from glTF),
        or None to skip them.
    frames_per_chunk : frames evaluated at once (default: about 1 M vertex-frames).
    progress : called as ``progress(frames_done, frames_total)`` after each chunk.

    Returns
    -------
    dict ``{"method", "frames": [...], "worst": {...}}``: each frame is a dict with
    ``time, volume_ratio, edge_ratio_min, edge_ratio_max, edges_outside_share,
    flipped_triangles, ring_ratio, bulge``; ``worst`` has ``volume_ratio_min,
    volume_ratio_max, edge_ratio_min, edge_ratio_max, edges_outside_share (the largest),
    flipped_triangles (the most), ring_ratio_min, bulge_max``. Metrics that do not apply
    (volume of open meshes, cylinder metrics elsewhere) are None. Python floats and ints
    only, ready for ``json.dumps``.
    """
    d = as_deformer(deformer)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    info = cylinder_info(rig) if isinstance(cylinder, str) and cylinder == "auto" else cylinder
    if isinstance(info, str):
        raise Skin2GltfError(f"cylinder: {cylinder!r} is not 'auto', None or a CylinderInfo")
    nodes = rig.skins[0].joints[list(info.joints)] if info is not None else None
    rig = flat_view(rig)
    data = [_MeshData(x.positions * s, x.faces, x.joints, x.weights)
            for x, s in zip(rig.meshes, bind_scales(rig), strict=True)]
    nv = max(1, sum(x.positions.shape[0] for x in rig.meshes))
    chunk = frames_per_chunk or max(1, (1 << 20) // nv)
    cols: dict[str, list] = {k: [] for k in FRAME_KEYS[1:]}
    for frames in evaluate(rig, animation, t, d, frames_per_chunk=chunk):
        posed = frames.positions
        assert posed is not None
        q, _, _ = deformers.rigid_parts(frames.skin)
        fm = _frame_metrics(data, posed, q)
        if info is not None:
            ring, bulge = _cylinder_metrics(info, posed[info.mesh],
                                            frames.world[:, nodes][..., :3, 3])
        else:
            ring, bulge = None, None
        fm["ring_ratio"], fm["bulge"] = ring, bulge
        for k in cols:
            cols[k].append(fm[k])
        if progress is not None:
            progress(frames.start + frames.times.size, t.size)
    merged = {k: (None if not v or v[0] is None else np.concatenate(v)) for k, v in cols.items()}
    return {"method": d.method, "frames": _frame_rows(t, merged), "worst": _worst(merged)}


def _frame_rows(t: F64, merged: dict[str, F64 | None]) -> list[dict[str, Any]]:
    """One dict of :data:`FRAME_KEYS` per time."""
    frames = []
    for i, ti in enumerate(t):
        row = {"time": float(ti)}
        for k in FRAME_KEYS[1:]:
            row[k] = None if merged[k] is None else _py(merged[k][i])
        frames.append(row)
    return frames


def _worst(merged: dict[str, F64 | None]) -> dict[str, Any]:
    """The worst of every metric over the frames (:data:`WORST_KEYS`)."""

    def agg(key: str, fn: Callable[[F64], Any]) -> Any:
        v = merged[key]
        return None if v is None or v.size == 0 else _py(fn(v))

    return {
        "volume_ratio_min": agg("volume_ratio", np.min),
        "volume_ratio_max": agg("volume_ratio", np.max),
        "edge_ratio_min": agg("edge_ratio_min", np.min),
        "edge_ratio_max": agg("edge_ratio_max", np.max),
        "edges_outside_share": agg("edges_outside_share", np.max),
        "flipped_triangles": agg("flipped_triangles", np.max),
        "ring_ratio_min": agg("ring_ratio", np.min),
        "bulge_max": agg("bulge", np.max),
    }
