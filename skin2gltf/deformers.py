"""Skinning methods beyond LBS: dual quaternion skinning and optimized centres of rotation.

Pure numpy (scipy for the sparse bookkeeping of the CoR precomputation), no I/O, float64,
batched over frames. Conventions as in :mod:`skin2gltf.skinning`: skinning matrices
``S_j = G_j B_j^-1`` (F, J, 4, 4) act on column vectors, quaternions are ``x y z w``.

Methods (:data:`DEFORMERS`, by name: :data:`METHODS`)
-----------------------------------------------------
``lbs``
    Linear blend skinning, :func:`skin2gltf.skinning.linear_blend`.
``dqs``
    Dual quaternion skinning (Kavan, Collins, Zara, O'Sullivan, "Geometric skinning with
    approximate dual quaternion blending", ACM TOG 2008): each vertex blends its joints' unit
    dual quaternions, after bringing them into the hemisphere of its heaviest joint's
    quaternion, normalises the blend and applies the rigid motion it stands for.
``cor``
    Skinning with optimized centres of rotation (Le and Hodgins, "Real-time skeletal
    skinning with optimized centers of rotation", ACM TOG 2016): each vertex has a centre
    ``c`` precomputed from the weight similarity of the surface around it
    (:func:`cor_centers`); per frame the vertex is rotated by its normalised blended
    quaternion ``R`` about ``c`` and ``c`` itself is moved by LBS:
    ``v' = R (v - c) + LBS(c)``. Vertices without a centre (no similar surface, e.g. a
    single influence) use LBS.

Non-rigid skinning matrices
---------------------------
Both DQS and CoR need rigid joint motions. Every skinning matrix is split by polar
decomposition into ``M = [R t] [S 0]`` (``R`` a rotation, ``S`` a symmetric stretch, 4x4
with ``[0 0 0 1]`` rows): as in Kavan et al. section 4.2 the stretches are blended linearly
first, ``p_s = (sum_k w_k S_k) p``, and the rigid parts then act on ``p_s`` (DQS) or on
``p_s - S_b c`` (CoR). A vertex bound to one joint therefore still gets exactly ``M p``,
and when every joint has the same ``M`` both methods give ``M p`` (= LBS). When every
matrix is a rotation (to 1e-6), the stretch step is skipped. A mirroring matrix (negative
determinant) puts the reflection into ``S``.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable, MutableMapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quat
from .dtypes import F64, I64
from .errors import Skin2GltfError
from .rig import Mesh, Rig
from .skinning import linear_blend, morphed

RIGID_TOLERANCE = 1e-6
"""Largest ``|A^T A - I|`` entry (and ``|det A - 1|``) for which a matrix counts as rigid."""

#: Gathered quaternion entries per vertex block, bounding temporaries to roughly 50 MB.
BLOCK_ENTRIES = 1 << 20

COR_VERSION = "cor-1"
"""Bumped whenever :func:`cor_centers` changes its result; part of :func:`cor_cache_key`."""


# --------------------------------------------------------------------------- rigid parts


def rigid_parts(skin_mats: ArrayLike) -> tuple[F64, F64, F64 | None]:
    """Split skinning matrices into rotations, translations and (if needed) stretches.

    Parameters
    ----------
    skin_mats : (F, J, 4, 4) skinning matrices (last row ``0 0 0 1``).

    Returns
    -------
    q : (F, J, 4) unit xyzw quaternions of the rotations ``R`` (``w >= 0``).
    t : (F, J, 3) translations ``M[:3, 3]``.
    stretch : (F, J, 3, 3) symmetric ``S`` with ``M[:3, :3] = R S``, or None when every
        matrix is rigid to :data:`RIGID_TOLERANCE` (then ``S = I`` for all).
    """
    m = np.asarray(skin_mats, dtype=np.float64)
    a = m[..., :3, :3]
    t = m[..., :3, 3].copy()
    gram = np.einsum("...ki,...kj->...ij", a, a)
    off = np.abs(gram - np.eye(3)).max(initial=0.0)
    det = np.linalg.det(a) if a.size else np.ones(a.shape[:-2])
    if off <= RIGID_TOLERANCE and np.all(np.abs(det - 1.0) <= RIGID_TOLERANCE):
        return quat.quat_from_matrix(a), t, None
    u, s, vt = np.linalg.svd(a)
    flip = np.linalg.det(u @ vt) < 0.0
    u[..., :, 2] = np.where(flip[..., None], -u[..., :, 2], u[..., :, 2])
    s[..., 2] = np.where(flip, -s[..., 2], s[..., 2])
    r = u @ vt
    stretch = np.einsum("...ki,...k,...kj->...ij", vt, s, vt)
    return quat.quat_from_matrix(r), t, stretch


def dual_parts(q: F64, t: F64) -> F64:
    """Dual parts ``0.5 (t, 0) q`` (..., 4) of rigid motions ``(q, t)``."""
    tq = np.concatenate([t, np.zeros(t.shape[:-1] + (1,))], axis=-1)
    return 0.5 * quat.multiply(tq, q)


def pivots(weights: F64) -> I64:
    """Slot (V,) of each vertex's heaviest influence (the first of equals)."""
    return np.argmax(weights, axis=1) if weights.shape[1] else np.zeros(weights.shape[0], int)


def _block(frames: int, k: int) -> int:
    return max(64, BLOCK_ENTRIES // max(1, frames * max(k, 1)))


def _aligned_weights(qk: F64, w: F64, piv: I64) -> F64:
    """Weights (F, v, K) with the sign that brings each quaternion (F, v, K, 4) to the pivot's
    hemisphere (a dot product of exactly 0 keeps the sign)."""
    if qk.shape[2] == 0:  # no influence slots: no pivot to take
        return np.zeros(qk.shape[:3])
    qp = np.take_along_axis(qk, piv[None, :, None, None], axis=2)
    dot = np.sum(qk * qp, axis=-1)
    return np.where(dot < 0.0, -w[None], w[None])


def _blend_stretch(stretch: F64, idx: I64, w: F64, p: F64) -> F64:
    """``(sum_k w_k S_(j_k)) p``: (F, v, 3) from stretches (F, J, 3, 3) and points (v, 3)."""
    sb = np.einsum("vk,fvkij->fvij", w, stretch[:, idx])
    return np.einsum("fvij,vj->fvi", sb, p)


def _blended_stretch(stretch: F64, idx: I64, w: F64) -> F64:
    return np.einsum("vk,fvkij->fvij", w, stretch[:, idx])


def _normalised(n: F64) -> F64:
    """Unit vectors along ``n`` (..., 3); a zero vector stays zero."""
    # Divided by the largest component first: the squares of a vector shorter than 1e-154
    # underflow (its norm would read 0) and those of one longer than 1e154 overflow.
    big = np.max(np.abs(n), axis=-1, keepdims=True)
    n = n / np.where(big == 0.0, 1.0, big)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.where(norm == 0.0, 1.0, norm)


def _stretch_normals(sb: F64, n0: F64) -> F64:
    """Normals (F, v, 3) under blended stretches (F, v, 3, 3): ``S^-T n`` (S is symmetric),
    as ``sign(det S) adj(S) n``, the same direction, defined for a singular ``S`` too (a
    weightless vertex, a blend of a matrix and its mirror), where it may be zero; the caller
    normalises (a zero normal stays zero, as the fused kernel gives it)."""
    big = np.max(np.abs(sb), axis=(-2, -1), keepdims=True)  # scaled first: no under/overflow
    a = sb / np.where(big == 0.0, 1.0, big)
    cof = np.stack([
        np.cross(a[..., 1, :], a[..., 2, :]),
        np.cross(a[..., 2, :], a[..., 0, :]),
        np.cross(a[..., 0, :], a[..., 1, :]),
    ], axis=-2)  # cof(S): its rows are the cross products of S's other rows; S^-T = cof / det
    det = np.einsum("...i,...i->...", a[..., 0, :], cof[..., 0, :])
    return np.sign(det)[..., None] * np.einsum("...ij,...j->...i", cof, n0[None])


def _stretched(stretch: F64 | None, idx: I64, w: F64, p: F64) -> F64:
    """Points (v, 3) under the blended stretches: (F, v, 3), or (1, v, 3) when rigid."""
    return p[None] if stretch is None else _blend_stretch(stretch, idx, w, p)


def _turned(rot: F64, stretch: F64 | None, idx: I64, w: F64, n0: F64) -> F64:
    """Rest normals (v, 3) under the blended stretches, then turned by rotations (F, v, 4)
    (not renormalised)."""
    if stretch is None:
        return quat.rotate(rot, n0[None])
    return quat.rotate(rot, _stretch_normals(_blended_stretch(stretch, idx, w), n0))


def _check(positions: ArrayLike, joints: ArrayLike, weights: ArrayLike, skin_mats: ArrayLike):
    p0 = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    idx = np.asarray(joints, dtype=np.int64).reshape(p0.shape[0], -1)
    w = np.asarray(weights, dtype=np.float64).reshape(p0.shape[0], -1)
    s = np.asarray(skin_mats, dtype=np.float64)
    if s.ndim != 4 or s.shape[-2:] != (4, 4):
        raise Skin2GltfError(f"skinning matrices must be (F, J, 4, 4), not {s.shape}")
    if idx.shape != w.shape:
        raise Skin2GltfError("joints and weights differ in shape")
    if idx.size and (idx.min() < 0 or idx.max() >= s.shape[1]):
        raise Skin2GltfError(f"a joint index is out of range 0..{s.shape[1] - 1}")
    return p0, idx, w, s


# --------------------------------------------------------------------------- DQS


def dqs(
    positions: ArrayLike,
    joints: ArrayLike,
    weights: ArrayLike,
    skin_mats: ArrayLike,
    normals: ArrayLike | None = None,
) -> F64 | tuple[F64, F64]:
    """Dual quaternion skinning of all vertices and frames.

    Parameters
    ----------
    positions : (V, 3) rest positions.
    joints : (V, K) int skin joint indices; weights : (V, K), rows summing to 1.
    skin_mats : (F, J, 4, 4) skinning matrices; non-rigid ones are handled as described in
        the module docstring (stretch blended linearly, then DQS).
    normals : optional (V, 3) rest normals, turned by the blended rotation (and the inverse
        transposed blended stretch) and renormalised.

    Returns
    -------
    (F, V, 3) float64 positions, or ``(positions, normals)`` when normals are given.
    Each vertex's quaternions are brought into the hemisphere of its heaviest joint's
    quaternion before blending. A vertex whose weights are all zero gets what LBS gives
    (the origin).
    """
    p0, idx, w, s = _check(positions, joints, weights, skin_mats)
    n0 = None if normals is None else np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    q, t, stretch = rigid_parts(s)
    qe = dual_parts(q, t)
    f, v = s.shape[0], p0.shape[0]
    out = np.empty((f, v, 3))
    nout = None if n0 is None else np.empty((f, v, 3))
    piv = pivots(w)
    step = _block(f, w.shape[1])
    for a in range(0, v, step):
        b = min(a + step, v)
        ws = _aligned_weights(q[:, idx[a:b]], w[a:b], piv[a:b])
        b0 = np.einsum("fvk,fvkc->fvc", ws, q[:, idx[a:b]])
        be = np.einsum("fvk,fvkc->fvc", ws, qe[:, idx[a:b]])
        norm = np.linalg.norm(b0, axis=-1, keepdims=True)
        dead = norm[..., 0] == 0.0
        norm = np.where(norm == 0.0, 1.0, norm)
        c0, ce = b0 / norm, be / norm
        # The translation 2 vec(ce conj(c0)) ignores the part of ce along c0, which is what
        # makes the normalised (not unit-dual) blend a rigid motion, as in Kavan et al.
        tr = 2.0 * quat.multiply(ce, quat.conjugate(c0))[..., :3]
        out[:, a:b] = quat.rotate(c0, _stretched(stretch, idx[a:b], w[a:b], p0[a:b])) + tr
        if n0 is not None:
            nout[:, a:b] = _normalised(_turned(c0, stretch, idx[a:b], w[a:b], n0[a:b]))
        if np.any(dead):
            out[:, a:b][dead] = 0.0
    return out if n0 is None else (out, nout)


# --------------------------------------------------------------------------- CoR runtime


def blended_rotations(joints: ArrayLike, weights: ArrayLike, q: ArrayLike) -> F64:
    """Normalised, hemisphere-aligned blend of joint rotations for every vertex and frame.

    Parameters
    ----------
    joints : (V, K) int; weights : (V, K).
    q : (F, J, 4) unit xyzw joint quaternions (e.g. from :func:`rigid_parts`).

    Returns
    -------
    (F, V, 4) unit xyzw quaternions; identity where the weights are all zero.
    """
    idx = np.asarray(joints, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    f, v = q.shape[0], idx.shape[0]
    out = np.empty((f, v, 4))
    piv = pivots(w)
    step = _block(f, w.shape[1])
    for a in range(0, v, step):
        b = min(a + step, v)
        qk = q[:, idx[a:b]]
        ws = _aligned_weights(qk, w[a:b], piv[a:b])
        b0 = np.einsum("fvk,fvkc->fvc", ws, qk)
        norm = np.linalg.norm(b0, axis=-1, keepdims=True)
        out[:, a:b] = np.where(norm == 0.0, quat.IDENTITY, b0 / np.where(norm == 0.0, 1.0, norm))
    return out


def cor(positions: ArrayLike, joints: ArrayLike, weights: ArrayLike, skin_mats: ArrayLike,
        centers: ArrayLike, valid: ArrayLike, normals: ArrayLike | None = None
        ) -> F64 | tuple[F64, F64]:
    """Skinning with optimized centres of rotation, for all vertices and frames.

    Parameters
    ----------
    positions, joints, weights, skin_mats : as for :func:`dqs`.
    centers : (V, 3) rest centres of rotation from :func:`cor_centers`.
    valid : (V,) bool, False where a vertex has no centre: it is skinned by LBS.
    normals : optional (V, 3) rest normals, turned by the blended rotation.

    Returns
    -------
    (F, V, 3) float64 positions ``R (S_b (v - c)) + LBS(c)`` with ``R`` the normalised
    blend of the joints' quaternions (hemisphere-aligned to the heaviest) and ``S_b`` the
    blended stretch (identity for rigid matrices); or ``(positions, normals)``.
    """
    p0, idx, w, s = _check(positions, joints, weights, skin_mats)
    c = np.asarray(centers, dtype=np.float64).reshape(p0.shape)
    ok = np.asarray(valid, dtype=bool).reshape(p0.shape[0])
    n0 = None if normals is None else np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    q, _, stretch = rigid_parts(s)
    f, v = s.shape[0], p0.shape[0]
    out = np.empty((f, v, 3))
    nout = None if n0 is None else np.empty((f, v, 3))
    good = np.flatnonzero(ok)
    step = _block(f, w.shape[1])
    for a in range(0, good.size, step):
        sel = good[a:a + step]
        rq = blended_rotations(idx[sel], w[sel], q)
        moved_c = linear_blend(c[sel], idx[sel], w[sel], s)
        d = p0[sel] - c[sel]
        out[:, sel] = quat.rotate(rq, _stretched(stretch, idx[sel], w[sel], d)) + moved_c
        if n0 is not None:
            turned = _turned(rq, stretch, idx[sel], w[sel], n0[sel])
            nout[:, sel] = turned if stretch is None else _normalised(turned)
    rest = np.flatnonzero(~ok)
    if rest.size:
        res = linear_blend(p0[rest], idx[rest], w[rest], s, normals=None if n0 is None
                           else n0[rest])
        if n0 is None:
            out[:, rest] = res
        else:
            out[:, rest], nout[:, rest] = res
    return out if n0 is None else (out, nout)


# --------------------------------------------------------------------------- CoR centres


def padded_rows(w_csr: Any) -> tuple[I64, F64]:
    """Rows of a CSR matrix as padded (R, K) column indices and values (sorted by column;
    padding is column -1, value 0)."""
    counts = np.diff(w_csr.indptr)
    k = int(counts.max(initial=0))
    rows = np.repeat(np.arange(counts.size), counts)
    slot = np.arange(w_csr.indices.size) - np.repeat(w_csr.indptr[:-1], counts)
    cols = np.full((counts.size, k), -1, dtype=np.int64)
    vals = np.zeros((counts.size, k))
    cols[rows, slot] = w_csr.indices
    vals[rows, slot] = w_csr.data
    return cols, vals


def weight_matrix(joints: ArrayLike, weights: ArrayLike, joint_count: int | None = None):
    """Sparse (V, J) CSR weight matrix, duplicates summed, zeros dropped, columns sorted.

    ``joint_count`` defaults to ``max(joints) + 1``.
    """
    from scipy import sparse

    idx = np.asarray(joints, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    v = idx.shape[0]
    j = int(idx.max(initial=-1)) + 1 if joint_count is None else int(joint_count)
    rows = np.repeat(np.arange(v), idx.shape[1])
    m = sparse.csr_matrix((w.ravel(), (rows, idx.ravel())), shape=(v, max(j, 1)))
    m.sum_duplicates()
    m.data[m.data < 0.0] = 0.0  # negative weights have no similarity meaning
    m.eliminate_zeros()
    m.sort_indices()
    return m


def _sub_barycentrics(n: int) -> F64:
    """Barycentric coordinates (n^2, 3) of the centroids of the n x n sub-triangles."""
    cents = []
    for i in range(n):
        for j in range(n - i):
            up = np.array([[i, j], [i + 1, j], [i, j + 1]], dtype=np.float64)
            cents.append(up.mean(axis=0))
            if i + j <= n - 2:
                down = np.array([[i + 1, j], [i + 1, j + 1], [i, j + 1]], dtype=np.float64)
                cents.append(down.mean(axis=0))
    ij = np.array(cents) / n
    return np.column_stack([1.0 - ij.sum(axis=1), ij])


def _surface_samples(
    positions: F64, faces: I64, w_csr: Any, weight_epsilon: float, max_subdivision: int
) -> tuple[F64, F64, Any]:
    """Triangle (or sub-triangle) samples: areas (S,), centroids (S, 3), weights CSR (S, J).

    A triangle whose corners' weights differ by more than ``weight_epsilon`` (Euclidean norm,
    along any edge) is cut into ``n x n`` similar sub-triangles, ``n = ceil(diff / eps)``
    capped at ``max_subdivision``; weights are interpolated linearly, so a sub-triangle's
    weight is the average of its corners' (the paper's discretisation on a finer mesh).
    """
    from scipy import sparse

    tri = positions[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    level = np.ones(faces.shape[0], dtype=np.int64)
    if weight_epsilon > 0 and max_subdivision > 1 and faces.size:
        worst = np.zeros(faces.shape[0])
        for a, b in ((0, 1), (1, 2), (2, 0)):
            diff = w_csr[faces[:, a]] - w_csr[faces[:, b]]
            worst = np.maximum(worst, np.sqrt(np.asarray(diff.multiply(diff).sum(axis=1)).ravel()))
        level = np.clip(np.ceil(worst / weight_epsilon - 1e-9).astype(np.int64), 1,
                        max_subdivision)
    rows, cols, vals, areas = [], [], [], []
    start = 0
    for n in np.unique(level):
        sel = np.flatnonzero(level == n)
        bary = _sub_barycentrics(int(n))  # (n^2, 3)
        cnt = sel.size * bary.shape[0]
        rows.append(np.repeat(np.arange(start, start + cnt), 3))
        cols.append(np.repeat(faces[sel], bary.shape[0], axis=0).ravel())
        vals.append(np.tile(bary, (sel.size, 1)).ravel())
        areas.append(np.repeat(area[sel] / (n * n), bary.shape[0]))
        start += cnt
    if start == 0:
        return np.zeros(0), np.zeros((0, 3)), sparse.csr_matrix((0, w_csr.shape[1]))
    interp = sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(start, positions.shape[0]),
    )
    wt = (interp @ w_csr).tocsr()
    wt.sum_duplicates()
    wt.eliminate_zeros()
    wt.sort_indices()
    return np.concatenate(areas), interp @ positions, wt


def _pairs(cols: I64, vals: F64, joint_count: int) -> tuple[I64, I64, F64, F64]:
    """All joint pairs ``j < k`` carried by each row: (key, row, w_j, w_k), sorted by key."""
    keys, rows, wj, wk = [], [], [], []
    r = np.arange(cols.shape[0])
    for a in range(cols.shape[1]):
        for b in range(a + 1, cols.shape[1]):
            m = (cols[:, b] >= 0) & (vals[:, a] > 0.0) & (vals[:, b] > 0.0)
            keys.append(cols[m, a] * joint_count + cols[m, b])
            rows.append(r[m])
            wj.append(vals[m, a])
            wk.append(vals[m, b])
    if not keys:
        e = np.zeros(0)
        return e.astype(np.int64), e.astype(np.int64), e, e
    key = np.concatenate(keys)
    order = np.argsort(key, kind="stable")
    return (key[order], np.concatenate(rows)[order], np.concatenate(wj)[order],
            np.concatenate(wk)[order])


def _pair_sums(ab: F64, tc: F64, td: F64, rhs: F64, inv_sigma: float, block: int) -> F64:
    """For one joint pair: ``sum_t s(w_p, w_t) rhs_t`` (P, 4) for the distinct vertex weights
    ``ab`` (P, 2) against the triangles' weights ``tc``, ``td`` (T,), ``block`` kernel entries
    at a time."""
    # x = (w_pj w_tk - w_pk w_tj) / sigma as one (P, 2) @ (2, T) product.
    dc = np.stack([td, -tc]) * inv_sigma
    acc = np.empty((ab.shape[0], 4))
    step = max(1, block // dc.shape[1])
    for r0 in range(0, ab.shape[0], step):
        x = ab[r0:r0 + step] @ dc
        np.square(x, out=x)
        np.negative(x, out=x)
        np.exp(x, out=x)
        acc[r0:r0 + step] = x @ rhs
    # Both orders (j, k) and (k, j) give the same term: the factor 2.
    acc *= (2.0 * ab[:, 0] * ab[:, 1])[:, None]
    return acc


def cor_centers(
    positions: ArrayLike,
    faces: ArrayLike,
    joints: ArrayLike,
    weights: ArrayLike,
    sigma: float = 0.1,
    weight_epsilon: float = 0.1,
    max_subdivision: int = 4,
    block: int = 1 << 16,
) -> tuple[F64, NDArray[np.bool_]]:
    """Optimized centres of rotation of every vertex (Le and Hodgins 2016, section 4).

    ``c_i = sum_t s(w_i, w_t) a_t x_t / sum_t s(w_i, w_t) a_t`` over the triangles ``t`` of
    the surface (area ``a_t``, centroid ``x_t``, weights ``w_t`` the average of its corners'),
    with the paper's similarity

    ``s(w_p, w_v) = sum_{j != k} w_pj w_pk w_vj w_vk exp(-(w_pj w_vk - w_pk w_vj)^2 / sigma^2)``.

    Parameters
    ----------
    positions : (V, 3) rest positions; faces : (T, 3) int vertex indices.
    joints : (V, K) int joint indices; weights : (V, K) (duplicates are summed).
    sigma : width of the similarity kernel (the paper's 0.1).
    weight_epsilon : the paper refines the mesh until the weights of an edge's ends differ
        by at most this (0.1); here a triangle whose edges differ by more is integrated over
        ``n x n`` sub-triangles instead (``n <= max_subdivision``). 0 turns this off.
    max_subdivision : the largest ``n``.
    block : largest number of kernel entries evaluated at once (memory: 8 bytes each, x3).

    Returns
    -------
    centers : (V, 3) float64 rest centres (the vertex itself where there is none).
    valid : (V,) bool, False where the similarity to the whole surface is 0, e.g. vertices
        with a single influence: these are skinned by LBS.

    Notes
    -----
    A term needs two different joints that both the vertex and the triangle depend on, so
    the sum runs per joint pair ``(j, k)`` over the vertices and triangles that both carry it;
    vertices with equal ``(w_j, w_k)`` are evaluated once. The cost is
    ``sum over pairs of (distinct vertex weight pairs) x (triangles)``, about 10^8 kernel
    evaluations (a few seconds) on the bundled monster.
    """
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    v = p.shape[0]
    idx = np.asarray(joints, dtype=np.int64).reshape(v, -1)
    jc = int(idx.max(initial=-1)) + 1
    wv = weight_matrix(idx, np.asarray(weights, dtype=np.float64).reshape(v, -1), jc)
    area, cent, wt = _surface_samples(p, f, wv, float(weight_epsilon), int(max_subdivision))
    vkey, vrow, va, vb = _pairs(*padded_rows(wv), jc)
    tkey, trow, tc, td = _pairs(*padded_rows(wt), jc)
    if vkey.size == 0:  # no vertex has two joints: every one is skinned by LBS
        return p.copy(), np.zeros(v, dtype=bool)
    num, den = _similarity_sums((vkey, vrow, va, vb), (tkey, trow, tc, td), area, cent, v,
                                1.0 / float(sigma), block)
    valid = (den > 0.0) & np.all(np.isfinite(num), axis=1)
    centers = p.copy()
    centers[valid] = num[valid] / den[valid, None]
    return centers, valid


def _similarity_sums(vertex_pairs: tuple, triangle_pairs: tuple, area: F64, cent: F64, v: int,
                     inv_sigma: float, block: int) -> tuple[F64, F64]:
    """``sum_t s(w_i, w_t) a_t x_t`` (V, 3) and ``sum_t s(w_i, w_t) a_t`` (V,) of every vertex,
    joint pair by joint pair (the pairs of :func:`_pairs` of the vertices and the samples)."""
    vkey, vrow, va, vb = vertex_pairs
    tkey, trow, tc, td = triangle_pairs
    num = np.zeros((v, 3))
    den = np.zeros(v)
    v_bounds = np.flatnonzero(np.diff(vkey)) + 1
    v_starts = np.concatenate([[0], v_bounds])
    v_ends = np.concatenate([v_bounds, [vkey.size]])
    t_lo = np.searchsorted(tkey, vkey[v_starts], side="left")
    t_hi = np.searchsorted(tkey, vkey[v_starts], side="right")
    for a0, a1, b0, b1 in zip(v_starts, v_ends, t_lo, t_hi, strict=True):
        if b1 <= b0:
            continue
        ab, inverse = np.unique(np.column_stack([va[a0:a1], vb[a0:a1]]), axis=0,
                                return_inverse=True)
        inverse = inverse.reshape(-1)
        mass = area[trow[b0:b1]] * tc[b0:b1] * td[b0:b1]
        rhs = np.column_stack([mass, mass[:, None] * cent[trow[b0:b1]]])  # (T, 4)
        acc = _pair_sums(ab, tc[b0:b1], td[b0:b1], rhs, inv_sigma, block)
        rows = vrow[a0:a1]
        den += np.bincount(rows, weights=acc[inverse, 0], minlength=v)
        for e in range(3):
            num[:, e] += np.bincount(rows, weights=acc[inverse, 1 + e], minlength=v)
    return num, den


# --------------------------------------------------------------------------- caching


def cor_cache_key(
    mesh: Mesh, sigma: float = 0.1, weight_epsilon: float = 0.1, max_subdivision: int = 4
) -> str:
    """Hex SHA-256 naming the CoR centres of ``mesh`` with these parameters.

    It hashes the rest positions, faces, joints and weights (as little-endian float64 and
    int64 bytes), the parameters and :data:`COR_VERSION`; anything else about the rig
    (animation, names, normals, uvs) does not change the centres.
    """
    h = hashlib.sha256()
    h.update(COR_VERSION.encode())
    for arr, dt in ((mesh.positions, "<f8"), (mesh.faces, "<i8"), (mesh.joints, "<i8"),
                    (mesh.weights, "<f8")):
        a = np.ascontiguousarray(arr, dtype=dt)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    h.update(repr((float(sigma), float(weight_epsilon), int(max_subdivision))).encode())
    return h.hexdigest()


_MEMORY: OrderedDict[str, F64] = OrderedDict()
_MEMORY_SIZE = 8


def mesh_cor_centers(
    mesh: Mesh,
    sigma: float = 0.1,
    cache: MutableMapping[str, Any] | None = None,
    weight_epsilon: float = 0.1,
    max_subdivision: int = 4,
) -> tuple[F64, NDArray[np.bool_]]:
    """:func:`cor_centers` of a mesh, looked up in and stored to ``cache``.

    Parameters
    ----------
    mesh : the skinned mesh.
    sigma, weight_epsilon, max_subdivision : as for :func:`cor_centers`.
    cache : anything with ``get(key)`` (None when missing) and ``cache[key] = array``, e.g.
        a dict or an on-disk store. The key is :func:`cor_cache_key`; the value is one
        (V, 4) float64 array: the centre in columns 0-2 and 1.0/0.0 for ``valid`` in
        column 3. A stored value of the wrong shape is ignored and replaced. Without a
        cache, the last few results are kept in memory for this process.

    Returns
    -------
    centers (V, 3) float64 and valid (V,) bool.
    """
    key = cor_cache_key(mesh, sigma, weight_epsilon, max_subdivision)
    v = mesh.positions.shape[0]
    store: MutableMapping[str, Any] = _MEMORY if cache is None else cache
    got = store.get(key)
    if got is not None:
        got = np.asarray(got, dtype=np.float64)
        if got.shape == (v, 4) and np.all(np.isfinite(got)):
            if cache is None:
                _MEMORY.move_to_end(key)
            return got[:, :3].copy(), got[:, 3] > 0.5
    centers, valid = cor_centers(mesh.positions, mesh.faces, mesh.joints, mesh.weights, sigma,
                                 weight_epsilon, max_subdivision)
    store[key] = np.column_stack([centers, valid.astype(np.float64)])
    if cache is None:
        while len(_MEMORY) > _MEMORY_SIZE:
            _MEMORY.popitem(last=False)
    return centers, valid


# --------------------------------------------------------------------------- the table


def _lbs(positions: F64, joints: I64, weights: F64, skin_mats: F64, normals: F64 | None,
         centres: tuple[F64, NDArray[np.bool_]] | None) -> F64 | tuple[F64, F64]:
    return linear_blend(positions, joints, weights, skin_mats, normals=normals)


def _dqs(positions: F64, joints: I64, weights: F64, skin_mats: F64, normals: F64 | None,
         centres: tuple[F64, NDArray[np.bool_]] | None) -> F64 | tuple[F64, F64]:
    return dqs(positions, joints, weights, skin_mats, normals=normals)


def _cor(positions: F64, joints: I64, weights: F64, skin_mats: F64, normals: F64 | None,
         centres: tuple[F64, NDArray[np.bool_]] | None) -> F64 | tuple[F64, F64]:
    assert centres is not None  # Method.needs_centres
    return cor(positions, joints, weights, skin_mats, *centres, normals=normals)


@dataclass(frozen=True)
class Method:
    """One row of :data:`DEFORMERS`: a skinning method by name.

    Attributes
    ----------
    name : what ``--method`` takes.
    help : one line for the command line's help.
    skin : ``skin(positions, joints, weights, skin_mats, normals, centres)``: positions
        (V, 3), joints and weights (V, K), skinning matrices (F, J, 4, 4), rest normals (V, 3)
        or None, and the mesh's CoR centres (or None); returns (F, V, 3), or
        ``(positions, normals)`` when normals are given.
    needs_centres : the method takes the CoR centres of the rest mesh (:func:`mesh_cor_centers`).
    fused : a bake of meshes without morph targets may run on a fused float32 kernel
        instead (it computes this method's result): :mod:`skin2gltf.fastskin`'s for LBS,
        :mod:`skin2gltf.fastrigid`'s for DQS and CoR.
    """

    name: str
    help: str
    skin: Callable[..., Any]
    needs_centres: bool = False
    fused: bool = False


DEFORMERS: dict[str, Method] = {m.name: m for m in (
    Method("lbs", "linear blend skinning", _lbs, fused=True),
    Method("dqs", "dual quaternion skinning (Kavan et al. 2008)", _dqs, fused=True),
    Method("cor", "optimized centres of rotation (Le and Hodgins 2016)", _cor,
           needs_centres=True, fused=True),
)}
"""Every skinning method by name; add a row to add a deformer."""

METHODS = tuple(DEFORMERS)
"""Names accepted by :class:`Deformer` (and ``--method``)."""


def check_method(method: str) -> str:
    """``method`` lower-cased if it is one of :data:`METHODS`; raises Skin2GltfError."""
    m = str(method).strip().lower()
    if m not in DEFORMERS:
        raise Skin2GltfError(f"{method!r} is not one of {', '.join(METHODS)}", option="method")
    return m


@dataclass(frozen=True)
class Deformer:
    """A deformer to evaluate with: the method (a name of :data:`METHODS`, any case), and for
    CoR the centre store ``cache`` (see :func:`mesh_cor_centers`; None: this process's memory)
    and the similarity width ``sigma``.

    It skins meshes of a flat view (:func:`skin2gltf.skinning.flat_view`) by skinning matrices
    (F, J, 4, 4) from :func:`skin2gltf.skinning.skinning_matrices`; morph targets are applied
    first, then the skinning (glTF's order).
    """

    method: str = "lbs"
    cache: MutableMapping[str, Any] | None = field(default=None, compare=False)
    sigma: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", check_method(self.method))

    @property
    def row(self) -> Method:
        """The method's row of :data:`DEFORMERS`."""
        return DEFORMERS[self.method]

    def mesh(self, mesh: Mesh, skin_mats: ArrayLike, *, normals: bool = False,
             morph: ArrayLike | None = None) -> F64 | tuple[F64, F64 | None]:
        """One mesh skinned: (F, V, 3), or ``(positions, normals)`` with ``normals=True``
        (normals None if the mesh has none).

        ``morph`` (F, T) are the mesh's morph weights at each frame; CoR keeps the centres of
        the rest mesh (its own positions), so a morph costs no new centres.
        """
        row = self.row
        centres = mesh_cor_centers(mesh, self.sigma, self.cache) if row.needs_centres else None

        def skin(p: F64, n: F64 | None, s: F64) -> F64 | tuple[F64, F64]:
            return row.skin(p, mesh.joints, mesh.weights, s, n, centres)

        if morph is None or not mesh.targets:
            n0 = mesh.normals if normals else None
            res = skin(mesh.positions, n0, skin_mats)
            return (res, None) if normals and n0 is None else res
        s = np.asarray(skin_mats, dtype=np.float64)
        p, n = morphed(mesh, morph)
        if not normals or n is None:
            pos = np.concatenate([skin(p[f], None, s[f:f + 1]) for f in range(s.shape[0])])
            return (pos, None) if normals else pos
        frames = [skin(p[f], n[f], s[f:f + 1]) for f in range(s.shape[0])]
        return np.concatenate([f[0] for f in frames]), np.concatenate([f[1] for f in frames])

    def deform(self, rig: Rig, skin_mats: ArrayLike, *, normals: bool = False,
               morph: list[F64 | None] | None = None) -> list:
        """Every mesh of the flat view ``rig`` skinned: a list, per mesh, of (F, V, 3) float64
        positions, or of ``(positions, normals)`` with ``normals=True``.

        ``morph`` : per mesh, (F, T) morph weights or None (from
        :func:`skin2gltf.skinning.morph_weights`); None: every mesh at its rest weights.
        """
        if morph is None:
            f = np.asarray(skin_mats).shape[0]
            morph = [None if not m.targets else np.repeat(m.morph_weights[None], f, axis=0)
                     for m in rig.meshes]
        return [self.mesh(m, skin_mats, normals=normals, morph=w)
                for m, w in zip(rig.meshes, morph, strict=True)]
