"""Mesh utilities on plain arrays: normals, bounds. Pure numpy."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]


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


def bounds(points: ArrayLike) -> F64:
    """(2, 3) min and max corner of points (..., 3) over every leading axis."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.stack([p.min(axis=0), p.max(axis=0)])
