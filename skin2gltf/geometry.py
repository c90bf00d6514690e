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
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = p[..., f[:, 0], :], p[..., f[:, 1], :], p[..., f[:, 2], :]
    fn = np.cross(b - a, c - a)  # length = twice the area: the weight we want
    n = np.zeros_like(p)
    for k in range(3):
        idx = f[:, k]
        if p.ndim == 2:
            np.add.at(n, idx, fn)
        else:
            np.add.at(n, (Ellipsis, idx, slice(None)), fn)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    up = np.zeros_like(n)
    up[..., 1] = 1.0
    return np.where(norm > 1e-300, n / np.where(norm == 0.0, 1.0, norm), up)


def bounds(points: ArrayLike) -> F64:
    """(2, 3) min and max corner of points (..., 3) over every leading axis."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.stack([p.min(axis=0), p.max(axis=0)])
