"""Mesh utilities on plain arrays: normals, welding, edges, closedness, volumes, segments.

No I/O; numpy, and scipy for welding (imported where used).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .dtypes import F64, I64


def vertex_normals(positions: ArrayLike, faces: ArrayLike) -> F64:
    """Area-weighted unit vertex normals (..., V, 3) of triangles ``faces`` (T, 3).

    ``positions`` may carry leading frame axes (..., V, 3). A vertex touched by no
    (non-degenerate) triangle gets +y.
    """
    p = np.asarray(positions, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if p.ndim > 2:
        flat = p.reshape(-1, *p.shape[-2:])
        return np.stack([vertex_normals(x, f) for x in flat]).reshape(p.shape)
    v = p.shape[0]
    tri = p[f]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # twice the area: the weight
    idx = f.reshape(-1)
    n = np.empty((v, 3))
    for k in range(3):
        n[:, k] = np.bincount(idx, weights=np.repeat(fn[:, k], 3), minlength=v)
    length = np.linalg.norm(n, axis=1)
    ok = length > 1e-30
    n[ok] /= length[ok, None]
    n[~ok] = (0.0, 1.0, 0.0)
    return n


def weld(positions: ArrayLike, tolerance: float | None = None) -> tuple[I64, F64]:
    """Merge positions closer than ``tolerance`` (transitively).

    Parameters
    ----------
    positions : (V, 3).
    tolerance : distance; default ``1e-6`` times the bounding-box diagonal (at least 1e-12).

    Returns
    -------
    index : (V,) int64 welded vertex of each vertex, numbered in order of first appearance.
    welded : (W, 3) the first original position of each welded vertex.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    v = p.shape[0]
    if v == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    if tolerance is None:
        diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
        tolerance = max(1e-6 * diag, 1e-12)
    pairs = cKDTree(p).query_pairs(float(tolerance), output_type="ndarray")
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(v, v))
    _, label = connected_components(graph, directed=False)
    # Renumber by first appearance so that the result does not depend on scipy's labelling.
    _, first = np.unique(label, return_index=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    index = rank[label].astype(np.int64)
    return index, p[np.sort(first)]


def unique_edges(faces: ArrayLike) -> I64:
    """(E, 2) int64 undirected edges ``(a, b)``, ``a < b``, of triangles (T, 3), sorted."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e0 = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    e1 = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    lo, hi = np.minimum(e0, e1), np.maximum(e0, e1)
    keep = lo != hi
    lo, hi = lo[keep], hi[keep]
    if not lo.size:
        return np.zeros((0, 2), dtype=np.int64)
    n = int(hi.max()) + 1
    if n > 2**31:  # the pair code below would overflow int64
        return np.unique(np.column_stack([lo, hi]), axis=0)
    # One int64 per edge (as trimesh hashes them): a 1-D unique, several times faster than
    # np.unique(axis=0), same result.
    code = np.unique(lo * n + hi)
    return np.column_stack([code // n, code % n])


def is_closed(positions: ArrayLike, faces: ArrayLike, tolerance: float | None = None) -> bool:
    """True when the welded triangles (T, 3) use every edge exactly twice, once each way."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if f.shape[0] == 0:
        return False
    index, _ = weld(positions, tolerance)
    wf = index[f]
    if np.any((wf[:, 0] == wf[:, 1]) | (wf[:, 1] == wf[:, 2]) | (wf[:, 2] == wf[:, 0])):
        return False
    directed = np.concatenate([wf[:, [0, 1]], wf[:, [1, 2]], wf[:, [2, 0]]])
    n = int(index.max()) + 1
    code = directed[:, 0] * n + directed[:, 1]
    back = directed[:, 1] * n + directed[:, 0]
    code_sorted = np.sort(code)
    if np.any(code_sorted[1:] == code_sorted[:-1]):
        return False  # an edge used twice in the same direction (or by more than 2)
    pos = np.searchsorted(code_sorted, back)
    pos = np.minimum(pos, code_sorted.size - 1)
    return bool(np.all(code_sorted[pos] == back))


def signed_volume(positions: ArrayLike, faces: ArrayLike) -> F64:
    """Signed volumes (...) enclosed by triangles (T, 3) at positions (..., V, 3)."""
    p = np.asarray(positions, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a, b, c = p[..., f[:, 0], :], p[..., f[:, 1], :], p[..., f[:, 2], :]
    return np.einsum("...ti,...ti->...", a, np.cross(b, c)) / 6.0


def closest_on_segments(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> F64:
    """Closest points (..., 3) on segments ``a``-``b`` (..., 3) to points ``p`` (..., 3),
    broadcast against each other (a zero-length segment's closest point is ``a``)."""
    p = np.asarray(p, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    ab = np.asarray(b, dtype=np.float64) - a
    ll = np.sum(ab * ab, axis=-1)
    u = np.clip(np.sum((p - a) * ab, axis=-1) / np.where(ll == 0.0, 1.0, ll), 0.0, 1.0)
    return a + u[..., None] * ab


def segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> F64:
    """Distances (..., V) of points (..., V, 3) to segments ``a``-``b`` (..., 3)."""
    p = np.asarray(p, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)[..., None, :]
    b = np.asarray(b, dtype=np.float64)[..., None, :]
    return np.linalg.norm(p - closest_on_segments(p, a, b), axis=-1)


def segment_distances(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> F64:
    """Distances (V, S) from every point (V, 3) to every segment ``a``-``b`` (S, 3)."""
    p = np.asarray(p, dtype=np.float64)
    return np.linalg.norm(p[:, None, :] - closest_on_segments(p[:, None, :], a, b), axis=-1)
