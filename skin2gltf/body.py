"""A generated body for a bare skeleton: one tapered capsule around each bone, smoothly skinned.

A BVH file is a skeleton and a clip with no mesh; this body is what lets any glTF viewer show
the motion. Pure numpy, no I/O, float64. Positions are in the skeleton's rest world space.

A bone runs from a joint (its *head*) to each child joint (its *tail*); bones shorter than a
millionth of the skeleton's size (a zero ``End Site``) get no capsule. Its capsule is a lathe
of a hemisphere of radius ``r0`` around the head, a cone frustum, and a hemisphere of radius
``r1 = taper * r0`` around the tail, so every vertex lies within ``max(r0, r1)`` of the bone.

Weights: a vertex at fraction ``s`` (clamped to [0, 1]) along its bone belongs to the head joint,
except near the ends: towards the tail it blends into the tail joint (half-half at the tail,
when the tail has bones of its own), towards the head into the head's parent (half-half at the
head). Adjacent capsules meet a joint with the same two weights, so the skin bends smoothly
across it. ``blend=0`` gives rigid weights (each capsule moves with its head joint alone).

A joint that the clip moves away from its parent (:func:`loose_joints`: e.g. hips with
position channels under a root that stays at the origin) is no bone's tail: no capsule joins
it to its parent and no weight blends across that link, so the body does not stretch along
the path the hips travel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .dtypes import F64, I64
from .errors import Skin2GltfError
from .geometry import vertex_normals
from .rig import Animation, Mesh, Rig, Skeleton, Skin
from .skinning import bind_inverses, rest_world, sample_channel

#: The bodies :func:`rig_with_body` makes: tapered capsules around the bones, or none.
BODIES = ("capsules", "none")


@dataclass
class Body:
    """The capsule mesh and the bones it was built around.

    Attributes
    ----------
    positions : (V, 3) rest positions; faces : (T, 3) int64, counter-clockwise from outside.
    joints : (V, 3) int64 skeleton node indices; weights : (V, 3), rows summing to 1.
    heads, tails : (B, 3) bone end points; radii : (B,) the largest radius of each capsule.
    owners : (B,) int64 head joint of each bone; vertex_bone : (V,) int64 bone of each vertex.
    """

    positions: F64
    faces: I64
    joints: I64
    weights: F64
    heads: F64
    tails: F64
    radii: F64
    owners: I64
    vertex_bone: I64


def skeleton_bones(world: ArrayLike, parents: ArrayLike) -> tuple[I64, I64]:
    """Head and tail joint of every bone longer than 1e-6 of the skeleton's size.

    ``world`` (N, 3) rest world positions, ``parents`` (N,) with -1 for roots. Returns
    ``(heads, tails)`` (B,) int64, in the order of the tail joints.
    """
    p = np.asarray(world, dtype=np.float64).reshape(-1, 3)
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0))) if p.size else 0.0
    tails = np.flatnonzero(par >= 0)
    length = np.linalg.norm(p[tails] - p[par[tails]], axis=1)
    tails = tails[length > 1e-6 * size]
    return par[tails], tails


def loose_joints(skeleton: Skeleton, animation: Animation | None,
                 tolerance: float = 0.25) -> NDArray[np.bool_]:
    """(N,) True for each non-root joint that ``animation`` moves away from its rest offset
    by more than ``tolerance`` of that offset's length (at least of 1 % of the skeleton's
    size): a joint translated freely, not the end of a bone. Position channels that hold the
    offset (files that give every joint six channels) keep their bones."""
    par = skeleton.parents
    loose = np.zeros(par.shape[0], dtype=bool)
    if animation is None:
        return loose
    p = rest_world(skeleton)[:, :3, 3]
    size = float(np.linalg.norm(np.ptp(p, axis=0))) if p.size else 0.0
    for c in animation.channels:
        if c.path != "translation" or par[c.node] < 0 or not c.times.size:
            continue
        rest = skeleton.translations[c.node]
        keys = sample_channel(c, c.times)
        moved = float(np.linalg.norm(keys - rest, axis=1).max())
        if moved > tolerance * max(float(np.linalg.norm(rest)), 0.01 * size):
            loose[c.node] = True
    return loose


def rig_with_body(name: str, skeleton: Skeleton, animation: Animation | None,
                  body: str = "capsules", notes: list[str] | None = None) -> Rig:
    """A rig of a bare skeleton and its clip: a skin over every node and, for ``body``
    ``'capsules'``, a :func:`capsule_body` mesh (``<name>_body``) around the bones, its loose
    joints (:func:`loose_joints`) not joined to their parents, with smooth (area-weighted)
    normals, so that viewers shade the capsules round rather than flat as glTF has them draw
    a mesh without normals; ``'none'`` gives no mesh."""
    meshes = []
    if body == "capsules":
        b = capsule_body(rest_world(skeleton)[:, :3, 3], skeleton.parents,
                         loose=loose_joints(skeleton, animation))
        meshes.append(Mesh(f"{name}_body", b.positions, b.faces, b.joints, b.weights,
                           normals=vertex_normals(b.positions, b.faces)))
    skin = Skin(np.arange(len(skeleton)), bind_inverses(skeleton), name=f"{name}_skin")
    return Rig(name, skeleton, skin, meshes, [] if animation is None else [animation],
               notes=list(notes or []))


def _smooth(x: F64) -> F64:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _basis(d: F64) -> tuple[F64, F64]:
    """Unit vectors ``u, v`` (B, 3) with ``u x v = d`` for unit directions ``d`` (B, 3)."""
    helper = np.where(np.abs(d[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(helper, d)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(d, u)


def _profile(cap_rings: int, side_rings: int) -> tuple[F64, F64, F64, F64]:
    """Profile of a unit capsule: per ring (head weight, tail weight) of radius and axial offset.

    A ring's radius is ``rho0 * r0 + rho1 * r1`` and its position along the bone
    ``s * L + z0 * r0 + z1 * r1``. Returns ``(rho0, rho1, s, z)``, with ``z`` the offset in
    units of the radius of the cap it belongs to (0 on the side).
    """
    th = np.linspace(0.0, 0.5 * np.pi, cap_rings + 1)[1:]  # head cap, pole excluded
    side = np.linspace(0.0, 1.0, side_rings + 2)[1:-1]
    ph = np.linspace(0.0, 0.5 * np.pi, cap_rings + 1)[:-1]  # tail cap, pole excluded
    n0, n1 = th.size, ph.size
    rho0 = np.concatenate([np.sin(th), 1.0 - side, np.zeros(n1)])
    rho1 = np.concatenate([np.zeros(n0), side, np.cos(ph)])
    s = np.concatenate([np.zeros(n0), side, np.ones(n1)])
    z = np.concatenate([-np.cos(th), np.zeros(side.size), np.sin(ph)])
    return rho0, rho1, s, z


def capsule_body(
    world: ArrayLike,
    parents: ArrayLike,
    *,
    segments: int = 10,
    cap_rings: int = 3,
    side_rings: int = 2,
    radius_ratio: float = 0.15,
    min_radius_ratio: float = 0.004,
    taper: float = 0.7,
    blend: float = 0.25,
    loose: ArrayLike | None = None,
) -> Body:
    """Tapered capsules around the bones of a skeleton at rest, with smooth weights.

    Parameters
    ----------
    world : (N, 3) rest world positions of the joints.
    parents : (N,) int, -1 for roots, parents before children.
    segments : points around each ring; cap_rings, side_rings : rings in each cap and between.
    radius_ratio : head radius as a fraction of the bone's length, but at least
        ``min_radius_ratio`` of the skeleton's size (so that short bones stay visible).
    taper : tail radius over head radius.
    blend : fraction of the bone, at each end, over which weights blend into the next joint
        (0 to 0.5; 0 gives rigid weights).
    loose : (N,) bool, joints taken as roots of the body (:func:`loose_joints`): no capsule
        to them from their parent, no weight across that link.

    Returns
    -------
    Body
    """
    p = np.asarray(world, dtype=np.float64).reshape(-1, 3)
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    if loose is not None:
        par = np.where(np.asarray(loose, dtype=bool).reshape(-1), -1, par)
    if not 0.0 <= blend <= 0.5:
        raise Skin2GltfError(f"body blend {blend} is not between 0 and 0.5")
    heads, tails = skeleton_bones(p, par)
    if heads.size == 0:
        raise Skin2GltfError("the skeleton has no bone to build a body around (use --body none)")
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    a, b = p[heads], p[tails]
    length = np.linalg.norm(b - a, axis=1)
    d = (b - a) / length[:, None]
    r0 = np.maximum(radius_ratio * length, min_radius_ratio * size)
    r1 = taper * r0
    n_rings = cap_rings + side_rings + cap_rings
    positions = _capsule_points(a, b, d, length, r0, r1, segments, cap_rings, side_rings)
    nb = heads.size
    per = n_rings * segments + 2
    faces = _capsule_faces(n_rings, segments)
    faces = (faces[None] + (per * np.arange(nb))[:, None, None]).reshape(-1, 3)
    vertex_bone = np.repeat(np.arange(nb), per)
    joints, weights = _weights(positions, vertex_bone, heads, tails, par, a, d, length, blend)
    return Body(positions, faces, joints, weights, a, b, np.maximum(r0, r1), heads, vertex_bone)


def _capsule_points(a: F64, b: F64, d: F64, length: F64, r0: F64, r1: F64, segments: int,
                    cap_rings: int, side_rings: int) -> F64:
    """The vertices (B * (R * S + 2), 3) of the capsules from heads ``a`` to tails ``b``
    (B, 3) along unit ``d`` (B, 3), head and tail radii ``r0`` and ``r1`` (B,): per capsule,
    R rings of S points (:func:`_profile`), then the head pole and the tail pole."""
    u, v = _basis(d)
    rho0, rho1, s, z = _profile(cap_rings, side_rings)
    ang = 2.0 * np.pi * np.arange(segments) / segments
    circle = np.cos(ang)[:, None, None] * u[None] + np.sin(ang)[:, None, None] * v[None]
    circle = np.moveaxis(circle, 1, 0)  # (B, S, 3)
    head_cap = z < 0
    offset = s[None] * length[:, None] + z[None] * np.where(head_cap, r0[:, None], r1[:, None])
    radius = rho0[None] * r0[:, None] + rho1[None] * r1[:, None]  # (B, R)
    rings = (a[:, None, None] + offset[:, :, None, None] * d[:, None, None]
             + radius[:, :, None, None] * circle[:, None])  # (B, R, S, 3)
    poles = np.stack([a - r0[:, None] * d, b + r1[:, None] * d], axis=1)  # (B, 2, 3)
    return np.concatenate([rings.reshape(a.shape[0], -1, 3), poles], axis=1).reshape(-1, 3)


def _capsule_faces(n_rings: int, segments: int) -> I64:
    """Faces of one capsule: quads between consecutive rings and a fan at each pole."""
    i = np.arange(segments)
    i1 = (i + 1) % segments
    lo = (np.arange(n_rings - 1) * segments)[:, None]
    hi = lo + segments
    quads = np.stack([lo + i, lo + i1, hi + i1, lo + i, hi + i1, hi + i], axis=-1)
    head_pole, tail_pole = n_rings * segments, n_rings * segments + 1
    last = (n_rings - 1) * segments
    fans = [np.column_stack([np.full(segments, head_pole), i1, i]),
            np.column_stack([np.full(segments, tail_pole), last + i, last + i1])]
    return np.concatenate([quads.reshape(-1, 3), *fans]).astype(np.int64)


def _weights(positions: F64, vertex_bone: I64, heads: I64, tails: I64, parents: I64, a: F64,
             d: F64, length: F64, blend: float) -> tuple[I64, F64]:
    """Head, tail and head's-parent weights of every vertex (see the module docstring)."""
    has_children = np.zeros(parents.shape[0], dtype=bool)
    has_children[parents[parents >= 0]] = True
    vb = vertex_bone
    s = np.clip(np.sum((positions - a[vb]) * d[vb], axis=1) / length[vb], 0.0, 1.0)
    head, tail = heads[vb], tails[vb]
    grand = parents[head]
    if blend > 0.0:
        w_tail = np.where(has_children[tail], 0.5 * _smooth((s - 1.0 + blend) / blend), 0.0)
        w_grand = np.where(grand >= 0, 0.5 * _smooth((blend - s) / blend), 0.0)
    else:
        w_tail = w_grand = np.zeros(s.shape)
    joints = np.column_stack([head, tail, np.maximum(grand, 0)])
    weights = np.column_stack([1.0 - w_tail - w_grand, w_tail, w_grand])
    # Unused slots point at the head joint with weight 0 (a joint listed once per vertex).
    joints = np.where(weights > 0.0, joints, head[:, None])
    return joints.astype(np.int64), weights
