"""Automatic skinning weights by bone heat diffusion (Baran and Popovic, SIGGRAPH 2007).

For each joint ``j`` the weights solve ``(-Delta + H) w_j = H p_j`` on the surface, with
``Delta`` the cotangent Laplacian, ``H_ii = c / d_i^2`` (``d_i`` the distance from vertex
``i`` to its nearest visible bone, ``c = 1``) and ``p_ij = 1`` when that bone deforms with
joint ``j`` (shared equally between bones at the same distance). Multiplied by the lumped
vertex areas ``M`` the system is symmetric positive definite, ``(K + M H) w = M H p``, and is
factorised once (``scipy.sparse.linalg.splu``) for all joints. Since ``K 1 = 0``, the
weights of a vertex sum to 1 before any clipping.

Pure numpy and scipy, no I/O, float64.

Approximations (documented differences from the paper)
------------------------------------------------------
* Visibility: a bone is visible from a vertex when sample points along the segment from
  the vertex to the bone's nearest point lie inside the vertex's own piece (connected
  component after welding), judged against the nearest vertex of that piece and its
  (area-weighted) normal: ``x`` is inside when ``(x - v) . n <= tol``. This stands in for
  the paper's test that the segment does not cross the surface: it rejects bones seen
  through the outside (a leg's inner side facing the other leg, a root bone below the
  belly), and, unlike a ray test against the whole mesh, is not confused by overlapping
  closed pieces (a leg tube whose top sits inside the body). Very thin parts can fool it.
* A piece from which no bone is visible at all (an eye, a spike, a floating box) and a
  vertex in no triangle move rigidly with the bone nearest to any of the piece's vertices
  (weight 1); the paper leaves ``H = 0`` there, which makes such a piece's system singular.
* Coincident positions are welded before the solve (so that separately stored caps and
  seams diffuse into each other) and the weights are mapped back.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import transforms, words
from .errors import Skin2GltfError
from .geometry import closest_on_segments, segment_distances, vertex_normals, weld
from .rig import Rig
from .skinning import limit_influences

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Fractions along the vertex-to-bone segment tested for being inside the mesh.
VISIBILITY_SAMPLES = (0.15, 0.35, 0.55, 0.75, 0.95)


def rig_bones(rig: Rig, skin: int = 0) -> tuple[F64, F64, I64]:
    """The bones of a rig's skin in mesh space at bind time.

    A bone runs from a skin joint's bind position to a child's (both from the inverse bind
    matrices) and deforms with the parent joint, the one whose frame the bone lies in.
    Children that are not skin joints are skipped, as are joints without children (no
    bone). A skin of one joint gives a single point "bone" at that joint.

    Returns
    -------
    heads : (B, 3) start points; tails : (B, 3) end points; joint : (B,) int64 skin joint
    index of each bone.
    """
    pos = transforms.invert(rig.skins[skin].inverse_binds)[:, :3, 3]
    node_to_skin = {int(n): i for i, n in enumerate(rig.skins[skin].joints)}
    heads, tails, joint = [], [], []
    for i, n in enumerate(rig.skins[skin].joints):
        p = int(rig.skeleton.parents[n])
        # Walk up past nodes that are not in the skin to the nearest skin ancestor.
        while p >= 0 and p not in node_to_skin:
            p = int(rig.skeleton.parents[p])
        if p >= 0:
            heads.append(pos[node_to_skin[p]])
            tails.append(pos[i])
            joint.append(node_to_skin[p])
    if not joint:
        if pos.shape[0] == 0:
            raise Skin2GltfError(f"skin {rig.skins[skin].name!r} has no joints to weight the "
                                 "mesh to")
        return pos[:1].copy(), pos[:1].copy(), np.zeros(1, dtype=np.int64)
    return np.array(heads), np.array(tails), np.array(joint, dtype=np.int64)


def cotangent_laplacian(positions: ArrayLike, faces: ArrayLike):
    """Stiffness matrix ``K`` (V, V) (``-`` the cotangent Laplacian) and lumped areas (V,).

    ``K_ij = -(cot a_ij + cot b_ij) / 2`` for an edge ``ij`` with opposite angles ``a, b``,
    ``K_ii = -sum_j K_ij``, so ``K`` is symmetric and ``K 1 = 0``; the areas are a third of
    the incident triangles' areas. Degenerate triangles contribute nothing.

    Returns
    -------
    K : scipy.sparse.csr_matrix (V, V) float64; areas : (V,) float64.
    """
    from scipy import sparse

    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    v = p.shape[0]
    tri = p[f]
    twice = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    scale = float(np.abs(p).max(initial=0.0)) or 1.0
    ok = twice > 1e-14 * scale * scale
    rows, cols, vals = [], [], []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        u = tri[:, j] - tri[:, i]
        w = tri[:, k] - tri[:, i]
        cot = np.where(ok, np.sum(u * w, axis=1) / np.where(ok, twice, 1.0), 0.0)
        rows += [f[:, j], f[:, k]]
        cols += [f[:, k], f[:, j]]
        vals += [-0.5 * cot, -0.5 * cot]
    off = sparse.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(v, v)
    ).tocsr()
    k_mat = off - sparse.diags(np.asarray(off.sum(axis=1)).ravel())
    area = np.bincount(f.ravel(), weights=np.repeat(np.where(ok, twice / 6.0, 0.0), 3),
                       minlength=v)
    return k_mat.tocsr(), area


class _PieceTree:
    """Nearest-vertex queries restricted to the piece of the querying vertex."""

    def __init__(self, tree, lift: F64) -> None:
        self.tree, self.lift = tree, lift

    def query(self, x: F64, who: I64) -> I64:
        return self.tree.query(np.column_stack([x, self.lift[who]]))[1]


def _visible(who: I64, target: F64, tree: _PieceTree, verts: F64, normals: F64,
             tol: float) -> NDArray:
    """True where every sample of the segment from vertex ``who`` (V,) to ``target`` (V, 3)
    is inside the vertex's own piece of the mesh (or the segment is shorter than ``tol``).

    Each sample is tested only where all the samples before it were inside: the answer is
    the same, for a fraction of the nearest-vertex queries that are most of the work.
    """
    p = verts[who]
    step = target - p
    short = np.linalg.norm(step, axis=1) <= tol
    left = np.flatnonzero(~short)  # segments whose samples are all inside so far
    for s in VISIBILITY_SAMPLES:
        if not left.size:
            break
        x = p[left] + s * step[left]
        near = tree.query(x, who[left])
        left = left[np.sum((x - verts[near]) * normals[near], axis=1) <= tol]
    ok = short.copy()
    ok[left] = True
    return ok


def heat_weights(
    positions: ArrayLike,
    faces: ArrayLike,
    heads: ArrayLike,
    tails: ArrayLike,
    bone_joints: ArrayLike,
    max_influences: int = 4,
    c: float = 1.0,
    visibility: bool = True,
    min_weight: float = 1e-4,
    tie_tolerance: float = 1e-6,
    skip_outside_bones: bool = True,
) -> tuple[I64, F64]:
    """Bone heat weights of a triangle mesh.

    Parameters
    ----------
    positions : (V, 3) rest positions; faces : (T, 3) int, counter-clockwise from outside
        (the visibility test uses the outward normals).
    heads, tails : (B, 3) bone segments in the same space as ``positions``.
    bone_joints : (B,) int joint index each bone deforms with (see :func:`rig_bones`).
    max_influences : influences kept per vertex (the heaviest), renormalised.
    c : the heat constant, 1 as in the paper.
    visibility : test visibility (see the module docstring); False uses the nearest bone.
    min_weight : weights below this are dropped (after clipping negatives) before the
        influences are limited and renormalised.
    tie_tolerance : bones within ``d (1 + tie_tolerance)`` of the nearest share ``p``.
    skip_outside_bones : with ``visibility``, ignore bones whose midpoint lies outside every
        piece of the mesh (e.g. a root joint on the ground to the hips), unless that would
        leave none.

    Returns
    -------
    joints : (V, max_influences) int64, heaviest first, unused slots joint 0;
    weights : (V, max_influences) float64, non-negative, each row summing to 1.
    """
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse.linalg import splu
    from scipy.spatial import cKDTree

    p_in = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    f_in = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a = np.asarray(heads, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(tails, dtype=np.float64).reshape(-1, 3)
    bj = np.asarray(bone_joints, dtype=np.int64).reshape(-1)
    if a.shape != b.shape or a.shape[0] != bj.shape[0] or a.shape[0] == 0:
        raise Skin2GltfError("heat weights: need matching, non-empty bone heads, tails, joints")
    if max_influences < 1:
        raise Skin2GltfError(f"heat weights: max_influences {max_influences} is less than 1")
    nv = p_in.shape[0]
    if nv == 0:
        return (np.zeros((0, max_influences), dtype=np.int64), np.zeros((0, max_influences)))

    index, p = weld(p_in)
    f = index[f_in]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    n = p.shape[0]
    scale = float(np.linalg.norm(np.ptp(np.concatenate([p, a, b]), axis=0))) or 1.0
    tol = 1e-6 * scale

    edges = sparse.coo_matrix((np.ones(3 * f.shape[0]), (f.ravel(), f[:, [1, 2, 0]].ravel())),
                              shape=(n, n))
    _, comp = connected_components(edges, directed=False)
    dist = segment_distances(p, a, b)  # (n, B)
    test = visibility and f.size > 0
    if test:
        normals = vertex_normals(p, f)
        # A 4th coordinate far apart per piece: the nearest vertex is then one of the same
        # piece, so a point counts as inside when it is inside the vertex's own piece.
        lift = 4.0 * scale * comp.astype(np.float64)
        tree = _PieceTree(cKDTree(np.column_stack([p, lift])), lift)
        if skip_outside_bones:
            inside = _inside_any(0.5 * (a + b), tree, p, normals, comp, tol)
            if inside.any():
                # A bone whose middle is outside the surface (a root on the ground) carries
                # no heat and is never the fallback either.
                dist[:, ~inside] = np.inf
    candidates = int(np.isfinite(dist[0]).sum()) if n else 0
    order = np.argsort(dist, axis=1, kind="stable")
    nearest = order[:, 0]

    # Nearest visible bone, tried in order of distance.
    chosen = np.full(n, -1, dtype=np.int64)
    if test:
        todo = np.arange(n)
        for rank in range(candidates):
            if todo.size == 0:
                break
            bone = order[todo, rank]
            target = closest_on_segments(p[todo], a[bone], b[bone])
            vis = _visible(todo, target, tree, p, normals, tol)
            chosen[todo[vis]] = bone[vis]
            todo = todo[~vis]
    else:
        chosen[:] = nearest
    has = chosen >= 0
    d_min = np.where(has, dist[np.arange(n), np.maximum(chosen, 0)], np.inf)

    # p: the joints of all visible bones at (about) the nearest visible distance.
    limit = d_min * (1.0 + tie_tolerance) + tol
    tied = (dist <= limit[:, None]) & has[:, None]
    tied[np.arange(n)[has], chosen[has]] = True
    if test:
        extra = np.argwhere(tied)
        extra = extra[extra[:, 1] != chosen[extra[:, 0]]]
        if extra.size:
            target = closest_on_segments(p[extra[:, 0]], a[extra[:, 1]], b[extra[:, 1]])
            vis = _visible(extra[:, 0], target, tree, p, normals, tol)
            tied[extra[~vis, 0], extra[~vis, 1]] = False
    used = np.unique(bj)
    col = np.searchsorted(used, bj)  # bone -> column of the right-hand side
    share = tied / np.maximum(tied.sum(axis=1, keepdims=True), 1)
    rhs_p = np.zeros((n, used.size))
    for bone in range(a.shape[0]):
        rhs_p[:, col[bone]] += share[:, bone]

    k_mat, area = cotangent_laplacian(p, f)
    heat = np.where(has, c / np.maximum(d_min, 1e-4 * scale) ** 2, 0.0)
    mh = area * heat

    # Pieces without any heat source (and vertices in no triangle) cannot be solved for.
    source = np.bincount(comp, weights=mh, minlength=comp.max() + 1) > 0.0
    solve = source[comp] & (area > 0.0)
    w = np.zeros((n, used.size))
    idx = np.flatnonzero(solve)
    if idx.size:
        sys = (k_mat[idx][:, idx] + sparse.diags(mh[idx])).tocsc()
        lu = splu(sys)
        w[idx] = lu.solve(mh[idx, None] * rhs_p[idx])
    # A piece without a source moves rigidly with the bone nearest to any of its vertices
    # (a lone vertex: its nearest bone).
    fallback = np.flatnonzero(~solve)
    if fallback.size:
        d_near = dist[fallback, nearest[fallback]]
        piece = comp[fallback]
        best = np.lexsort((d_near, piece))  # by piece, then distance: first is the closest
        first = best[np.r_[True, piece[best][1:] != piece[best][:-1]]]
        bone_of_piece = np.full(comp.max() + 1, -1, dtype=np.int64)
        bone_of_piece[piece[first]] = nearest[fallback[first]]
        w[fallback] = 0.0
        w[fallback, col[bone_of_piece[piece]]] = 1.0

    w = np.where(w < min_weight, 0.0, w)
    total = w.sum(axis=1, keepdims=True)
    lost = total[:, 0] <= 0.0  # every weight clipped away (cannot happen in exact arithmetic)
    w[lost] = 0.0
    w[lost, col[nearest[lost]]] = 1.0
    jj, ww = limit_influences(np.broadcast_to(used, w.shape), w, max_influences)
    return jj[index], ww[index]


def _inside_any(x: F64, tree: _PieceTree, verts: F64, normals: F64, comp: I64,
                tol: float) -> NDArray:
    """True where points (M, 3) are inside at least one piece (same test as visibility)."""
    out = np.zeros(x.shape[0], dtype=bool)
    first = np.unique(comp, return_index=True)[1]  # one vertex of each piece
    for v in first:
        near = tree.query(x, np.full(x.shape[0], v))
        out |= np.sum((x - verts[near]) * normals[near], axis=1) <= tol
    return out


def rig_heat_weights(rig: Rig, max_influences: int = 4, **options) -> Rig:
    """The rig with every mesh's joints and weights replaced by :func:`heat_weights`.

    Bones come from :func:`rig_bones`; ``options`` go to :func:`heat_weights`. Positions,
    faces, normals and uvs are unchanged; the rig's notes get a line saying so.
    """
    bones = {}
    meshes = []
    for m in rig.meshes:
        if m.skin is None:
            meshes.append(m)
            continue
        if m.skin not in bones:
            bones[m.skin] = rig_bones(rig, m.skin)
        heads, tails, joint = bones[m.skin]
        j, w = heat_weights(m.positions, m.faces, heads, tails, joint, max_influences, **options)
        meshes.append(replace(m, joints=j, weights=w))
    if not bones:
        return rig
    notes = [*rig.notes, "weights computed by bone heat diffusion "
             f"({words.count(heads.shape[0], 'bone')}, at most "
             f"{words.count(max_influences, 'influence')})"]
    return replace(rig, meshes=meshes, notes=notes)
