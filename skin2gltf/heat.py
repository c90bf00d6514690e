"""Automatic skinning weights by bone heat diffusion (Baran and Popovic, SIGGRAPH 2007).

For each joint ``j`` the weights solve ``(-Delta + H) w_j = H p_j`` on the surface, with
``Delta`` the cotangent Laplacian, ``H_ii = c / d_i^2`` (``d_i`` the distance from vertex
``i`` to its nearest visible bone, ``c`` = :data:`HEAT_C`) and ``p_ij = 1`` when that bone
deforms with joint ``j`` (shared equally between bones at the same distance). Multiplied by
the lumped vertex areas ``M`` the system is symmetric positive definite,
``(K + M H) w = M H p``, and is factorised once (``scipy.sparse.linalg.splu``) for all joints.
Since ``K 1 = 0``, the weights of a vertex sum to 1 before any clipping.

Numpy and scipy, and trimesh with Embree for the visibility rays; no I/O, float64.

Visibility
----------
A bone is visible from a vertex when the segment from the vertex to the bone's nearest point
does not cross the surface (the paper's test), where "the surface" is the vertex's own piece:
its connected component after welding. The monster, like most hand-built characters, is a
union of closed pieces that overlap (a leg tube whose top sits inside the body, eyes and
teeth set into the head); against the whole mesh, a segment from a leg vertex to its own bone
would cross the body's skin inside the leg, and one from the body to the hips would cross the
leg tube's buried top, so both would be hidden. Within its own piece a vertex is judged as on
a single closed mesh, which is what the paper assumes.

The segment is cast as a ray (trimesh's intersector over Embree, one per piece) from the
vertex moved :data:`RAY_OFFSET` times the rig's size inward along its normal, so that the
triangles around the vertex itself are not hit at distance zero and a segment that leaves
the piece straight away (a bone seen through the outside) is hidden by the first triangle it
meets; hits within the same distance of the bone point do not count (a joint on the surface,
such as a cylinder's cap centre), and hits beyond it never do. Embree finds which triangle a
ray meets in float32 (each piece scaled to about 100 units first; the distance is then
float64, from the triangle's plane): segments that pass within about the offset of the
surface, grazing a ridge or through an edge, may go either way. On the monster, 4 of its
13,224 welded vertices take their heat from a bone that a float64 test from the vertex itself
calls hidden by a ridge they clear by less than the offset (``tests/test_heat.py``).

Approximations (documented differences from the paper)
------------------------------------------------------
* Bones whose midpoint lies outside every piece (a root joint on the ground to the hips) are
  left out (``skip_outside_bones``). Inside is judged against the nearest vertex of each piece
  and its (area-weighted) normal, ``(x - v) . n <= tol``, which also works on open pieces.
* A piece from which no bone is visible at all (an eye, a spike, a floating box) and a
  vertex in no triangle move rigidly with the bone nearest to any of the piece's vertices
  (weight 1); the paper leaves ``H = 0`` there, which makes such a piece's system singular.
* Coincident positions are welded before the solve (so that separately stored caps and
  seams diffuse into each other) and the weights are mapped back.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import transforms, words
from .dtypes import F64, I64
from .errors import Skin2GltfError
from .geometry import closest_on_segments, segment_distances, vertex_normals, weld
from .rig import Rig
from .skinning import limit_influences

#: The heat constant ``c`` of ``H_ii = c / d_i^2``. The paper uses 1; 1.5 is the stiffest walk
#: of the bundled monster: the longest edge of its walk (posed over rest length) is, for c =
#: 0.75, 1, 1.1, 1.25, 1.5, 2, 3, 1.69, 1.54, 1.49, 1.44, **1.37**, 1.40, 1.49 with six
#: influences and 2.09, 1.89, 1.85, 1.81, 1.74, 1.67, 1.55 with four. From 1.1 on, every vertex
#: that sees a bone also has as its heaviest joint one with a bone it sees; at 1, one vertex by
#: a hind leg does not (hips 0.487 against the upper leg's 0.485, seeing only the lower leg's
#: bone). Larger c draws the weights towards the nearest visible bone, smaller c diffuses them.
HEAT_C = 1.5

#: How far (times the size of the mesh and its bones) a visibility ray starts inside the
#: surface, along the vertex normal; a hit this close to the bone point is no obstacle.
RAY_OFFSET = 1e-5


def rig_bones(rig: Rig, skin: int = 0) -> tuple[F64, F64, I64]:
    """The bones of a rig's skin in mesh space at bind time.

    A bone runs from a skin joint's bind position to a child's (both from the inverse bind
    matrices) and deforms with the parent joint, the one whose frame the bone lies in.
    Children that are not skin joints are skipped. A skin of one joint gives a single point
    "bone" at that joint.

    A leaf joint (one with a skin parent and no skin children) gets a bone of its own, as
    every bone has a tail in Blender: glTF carries no tails, so it is derived. It runs from
    the joint on along its parent-to-joint direction to where that ray leaves the piece of
    the skin's meshes that contains the joint (the farthest exit if several do; a piece is a
    connected component after welding, "contains" judged as in the visibility test), at
    most as long as the parent's bone. A leaf joint inside no piece, or whose ray leaves at
    once (under a thousandth of the parent bone: a joint on the surface, like a cylinder's
    cap centre), gets none. Without this a leaf joint (a jaw, a toe) takes no weight at all.
    Leaf bones come after the others, in joint order.

    Returns
    -------
    heads : (B, 3) start points; tails : (B, 3) end points; joint : (B,) int64 skin joint
    index of each bone.
    """
    pos = transforms.invert(rig.skins[skin].inverse_binds)[:, :3, 3]
    node_to_skin = {int(n): i for i, n in enumerate(rig.skins[skin].joints)}
    heads, tails, joint = [], [], []
    parent_of = np.full(pos.shape[0], -1, dtype=np.int64)
    for i, n in enumerate(rig.skins[skin].joints):
        p = int(rig.skeleton.parents[n])
        # Walk up past nodes that are not in the skin to the nearest skin ancestor.
        while p >= 0 and p not in node_to_skin:
            p = int(rig.skeleton.parents[p])
        if p >= 0:
            heads.append(pos[node_to_skin[p]])
            tails.append(pos[i])
            joint.append(node_to_skin[p])
            parent_of[i] = node_to_skin[p]
    if not joint:
        if pos.shape[0] == 0:
            raise Skin2GltfError(f"skin {rig.skins[skin].name!r} has no joints to weight the "
                                 "mesh to")
        return pos[:1].copy(), pos[:1].copy(), np.zeros(1, dtype=np.int64)
    leaves = np.flatnonzero((parent_of >= 0) & ~np.isin(np.arange(pos.shape[0]), joint))
    meshes = [m for m in rig.meshes if m.skin == skin and m.faces.size]
    if leaves.size and meshes:
        offsets = np.cumsum([0] + [m.positions.shape[0] for m in meshes])
        along = pos[leaves] - pos[parent_of[leaves]]
        cap = np.linalg.norm(along, axis=1)
        faces = [m.faces + o for m, o in zip(meshes, offsets, strict=False)]
        length = _exit_lengths(np.concatenate([m.positions for m in meshes]),
                               np.concatenate(faces), pos[leaves],
                               along / np.maximum(cap, 1e-300)[:, None])
        length = np.minimum(length, cap)
        for k in np.flatnonzero(length > 1e-3 * cap):
            heads.append(pos[leaves[k]])
            tails.append(pos[leaves[k]] + length[k] / cap[k] * along[k])
            joint.append(int(leaves[k]))
    return np.array(heads), np.array(tails), np.array(joint, dtype=np.int64)


def _exit_lengths(positions: F64, faces: I64, starts: F64, directions: F64) -> F64:
    """Distance (L,) along unit ``directions`` (L, 3) from ``starts`` (L, 3) to where each ray
    leaves a welded piece containing its start (the farthest such exit), 0 where no piece
    contains it."""
    import trimesh

    s = _surface(np.asarray(positions, dtype=np.float64), np.asarray(faces, dtype=np.int64),
                 starts, starts)
    out = np.zeros(starts.shape[0])
    if s.f.size == 0:
        return out
    normals = vertex_normals(s.p, s.f)
    tree = _piece_tree(s)
    inside = np.zeros((starts.shape[0], s.comp.max() + 1), dtype=bool)
    for v in np.unique(s.comp, return_index=True)[1]:  # one vertex of each piece
        near = tree.query(starts, np.full(starts.shape[0], v))
        inside[:, s.comp[v]] = (np.sum((starts - s.p[near]) * normals[near], axis=1)
                                <= 1e-6 * s.scale)
    mesh = trimesh.Trimesh(s.p, s.f, process=False)
    loc, ray, tri = mesh.ray.intersects_location(starts, directions, multiple_hits=True)
    dist = np.sum((loc - starts[ray]) * directions[ray], axis=1)
    piece = s.comp[s.f[tri, 0]]
    for k in range(starts.shape[0]):
        for c in np.flatnonzero(inside[k]):
            hits = dist[(ray == k) & (piece == c)]
            if hits.size:
                out[k] = max(out[k], float(hits.min()))
    return out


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


def _piece_tree(s: _Surface) -> _PieceTree:
    from scipy.spatial import cKDTree

    # A 4th coordinate far apart per piece: the nearest vertex is then one of the same
    # piece, so a point counts as inside when it is inside that piece.
    lift = 4.0 * s.scale * s.comp.astype(np.float64)
    return _PieceTree(cKDTree(np.column_stack([s.p, lift])), lift)


class _PieceRays:
    """First hits of rays with the piece (connected component) of each ray's vertex.

    One trimesh ray intersector per piece, over Embree (``embreex``): a ray meets only the
    triangles of its own piece, however the pieces overlap.
    """

    def __init__(self, verts: F64, faces: I64, comp: I64) -> None:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        self.comp = comp
        face_piece = comp[faces[:, 0]]
        self.rays = {}
        for c in np.unique(face_piece):
            used, local = np.unique(faces[face_piece == c], return_inverse=True)
            mesh = trimesh.Trimesh(verts[used], local.reshape(-1, 3), process=False)
            self.rays[int(c)] = RayMeshIntersector(mesh)

    def first_hit(self, who: I64, origin: F64, direction: F64) -> F64:
        """Distance (R,) along unit ``direction`` (R, 3) from ``origin`` (R, 3) to the
        first triangle of the piece of vertex ``who`` (R,) that the ray meets; inf for none."""
        out = np.full(who.size, np.inf)
        piece = self.comp[who]
        order = np.argsort(piece, kind="stable")
        for group in np.split(order, np.flatnonzero(np.diff(piece[order])) + 1):
            rays = self.rays.get(int(piece[group[0]])) if group.size else None
            if rays is None:  # no rays, or a piece without triangles
                continue
            loc, ray, _ = rays.intersects_location(origin[group], direction[group],
                                                   multiple_hits=False)
            hit = group[ray]
            out[hit] = np.sum((loc - origin[hit]) * direction[hit], axis=1)
        return out


def _visible(who: I64, target: F64, rays: _PieceRays, verts: F64, normals: F64,
             offset: float) -> NDArray:
    """True where the segment from vertex ``who`` (R,), moved ``offset`` inward along its
    normal, to ``target`` (R, 3) meets no triangle of the vertex's own piece before it is
    within ``offset`` of the target."""
    origin = verts[who] - offset * normals[who]
    ray = target - origin
    length = np.linalg.norm(ray, axis=1)
    ok = length <= 2.0 * offset  # the bone touches the vertex
    far = np.flatnonzero(~ok)
    hit = rays.first_hit(who[far], origin[far], ray[far] / length[far, None])
    ok[far] = hit >= length[far] - offset
    return ok


@dataclass
class _Surface:
    """The welded mesh heat is solved on: ``index`` (V,) maps the input vertices to the
    welded ``p`` (n, 3); ``f`` (T, 3) the non-degenerate welded triangles; ``comp`` (n,)
    the piece of each welded vertex; ``scale`` the size of the mesh and its bones."""

    index: I64
    p: F64
    f: I64
    comp: I64
    scale: float


def _surface(positions: F64, faces: I64, heads: F64, tails: F64) -> _Surface:
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    index, p = weld(positions)
    f = index[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    n = p.shape[0]
    scale = float(np.linalg.norm(np.ptp(np.concatenate([p, heads, tails]), axis=0))) or 1.0
    edges = sparse.coo_matrix((np.ones(3 * f.shape[0]), (f.ravel(), f[:, [1, 2, 0]].ravel())),
                              shape=(n, n))
    _, comp = connected_components(edges, directed=False)
    return _Surface(index, p, f, comp, scale)


def _sources(s: _Surface, a: F64, b: F64, visibility: bool, skip_outside_bones: bool,
             tie_tolerance: float) -> tuple[I64, NDArray, F64]:
    """The heat sources of the welded vertices.

    Returns
    -------
    chosen : (n,) nearest visible bone of each vertex, -1 where none is visible;
    tied : (n, B) bool, the visible bones within ``tie_tolerance`` of the chosen one's
        distance (they share ``p``); dist : (n, B) vertex-to-bone distances, inf for bones
        skipped as outside.
    """
    p, n, tol = s.p, s.p.shape[0], 1e-6 * s.scale
    dist = segment_distances(p, a, b)  # (n, B)
    test = visibility and s.f.size > 0
    if test:
        normals = vertex_normals(p, s.f)
        rays = _PieceRays(p, s.f, s.comp)
        offset = RAY_OFFSET * s.scale
        if skip_outside_bones:
            tree = _piece_tree(s)
            inside = _inside_any(0.5 * (a + b), tree, p, normals, s.comp, tol)
            if inside.any():
                # A bone whose middle is outside the surface (a root on the ground) carries
                # no heat and is never the fallback either.
                dist[:, ~inside] = np.inf
    candidates = int(np.isfinite(dist[0]).sum()) if n else 0
    order = np.argsort(dist, axis=1, kind="stable")

    # Nearest visible bone, tried in order of distance.
    chosen = np.full(n, -1, dtype=np.int64)
    if test:
        todo = np.arange(n)
        for rank in range(candidates):
            if todo.size == 0:
                break
            bone = order[todo, rank]
            target = closest_on_segments(p[todo], a[bone], b[bone])
            vis = _visible(todo, target, rays, p, normals, offset)
            chosen[todo[vis]] = bone[vis]
            todo = todo[~vis]
    elif n:
        chosen[:] = order[:, 0]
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
            vis = _visible(extra[:, 0], target, rays, p, normals, offset)
            tied[extra[~vis, 0], extra[~vis, 1]] = False
    return chosen, tied, dist


def _bones(heads: ArrayLike, tails: ArrayLike) -> tuple[F64, F64]:
    a = np.asarray(heads, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(tails, dtype=np.float64).reshape(-1, 3)
    if a.shape != b.shape or a.shape[0] == 0:
        raise Skin2GltfError("heat weights: need matching, non-empty bone heads, tails, joints")
    return a, b


def visible_bones(positions: ArrayLike, faces: ArrayLike, heads: ArrayLike, tails: ArrayLike,
                  skip_outside_bones: bool = True) -> I64:
    """The bone each vertex takes its heat from: the nearest one it can see.

    Parameters are those of :func:`heat_weights`; visibility is the module docstring's.

    Returns
    -------
    (V,) int64 index into ``heads``/``tails`` of each vertex's nearest visible bone (the
    first of bones at the same distance), -1 where none is visible; a mesh without
    triangles has nothing to hide a bone, so there it is the nearest bone.
    """
    a, b = _bones(heads, tails)
    p_in = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if p_in.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    s = _surface(p_in, np.asarray(faces, dtype=np.int64).reshape(-1, 3), a, b)
    chosen, _, _ = _sources(s, a, b, True, skip_outside_bones, 0.0)
    return chosen[s.index]


def heat_weights(

    positions: ArrayLike,
    faces: ArrayLike,
    heads: ArrayLike,
    tails: ArrayLike,
    bone_joints: ArrayLike,
    max_influences: int = 4,
    c: float = HEAT_C,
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
    c : the heat constant (:data:`HEAT_C`; the paper's is 1).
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
    p_in = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    f_in = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a, b = _bones(heads, tails)
    bj = np.asarray(bone_joints, dtype=np.int64).reshape(-1)
    if a.shape[0] != bj.shape[0]:
        raise Skin2GltfError("heat weights: need matching, non-empty bone heads, tails, joints")
    if max_influences < 1:
        raise Skin2GltfError(f"heat weights: max_influences {max_influences} is less than 1")
    if p_in.shape[0] == 0:
        return (np.zeros((0, max_influences), dtype=np.int64), np.zeros((0, max_influences)))

    s = _surface(p_in, f_in, a, b)
    chosen, tied, dist = _sources(s, a, b, visibility, skip_outside_bones, tie_tolerance)
    used = np.unique(bj)
    col = np.searchsorted(used, bj)  # bone -> column of the right-hand side
    w = _solve(s, chosen, tied, dist, col, used.size, c)
    w = np.where(w < min_weight, 0.0, w)
    total = w.sum(axis=1, keepdims=True)
    lost = total[:, 0] <= 0.0  # every weight clipped away (cannot happen in exact arithmetic)
    w[lost] = 0.0
    w[lost, col[np.argmin(dist[lost], axis=1)]] = 1.0
    jj, ww = limit_influences(np.broadcast_to(used, w.shape), w, max_influences)
    return jj[s.index], ww[s.index]


def _solve(s: _Surface, chosen: I64, tied: NDArray, dist: F64, col: I64, joints: int,
           c: float) -> F64:
    """Weights (n, joints) of the welded vertices: the heat equation on every piece with a
    source, the rigid fallback elsewhere."""
    from scipy import sparse
    from scipy.sparse.linalg import splu

    n, comp = s.p.shape[0], s.comp
    has = chosen >= 0
    d_min = np.where(has, dist[np.arange(n), np.maximum(chosen, 0)], np.inf)
    share = tied / np.maximum(tied.sum(axis=1, keepdims=True), 1)
    rhs_p = np.zeros((n, joints))
    for bone in range(col.size):
        rhs_p[:, col[bone]] += share[:, bone]

    k_mat, area = cotangent_laplacian(s.p, s.f)
    heat = np.where(has, c / np.maximum(d_min, 1e-4 * s.scale) ** 2, 0.0)
    mh = area * heat

    # Pieces without any heat source (and vertices in no triangle) cannot be solved for.
    source = np.bincount(comp, weights=mh, minlength=comp.max() + 1) > 0.0
    solve = source[comp] & (area > 0.0)
    w = np.zeros((n, joints))
    idx = np.flatnonzero(solve)
    if idx.size:
        lu = splu((k_mat[idx][:, idx] + sparse.diags(mh[idx])).tocsc())
        w[idx] = lu.solve(mh[idx, None] * rhs_p[idx])
    # A piece without a source moves rigidly with the bone nearest to any of its vertices
    # (a lone vertex: its nearest bone).
    fallback = np.flatnonzero(~solve)
    if fallback.size:
        nearest = np.argmin(dist[fallback], axis=1)
        d_near = dist[fallback, nearest]
        piece = comp[fallback]
        best = np.lexsort((d_near, piece))  # by piece, then distance: first is the closest
        first = best[np.r_[True, piece[best][1:] != piece[best][:-1]]]
        bone_of_piece = np.full(comp.max() + 1, -1, dtype=np.int64)
        bone_of_piece[piece[first]] = nearest[first]
        w[fallback] = 0.0
        w[fallback, col[bone_of_piece[piece]]] = 1.0
    return w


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
