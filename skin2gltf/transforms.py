"""Rigid frames and 4x4 homogeneous matrices.

Conventions
-----------
* A rigid frame is a pair ``(q, t)``: unit xyzw quaternion ``(..., 4)`` and translation
  ``(..., 3)``; it maps ``p -> rotate(q, p) + t``.
* Matrices are ``(..., 4, 4)``, act on column vectors (``p' = M @ p``), translation in
  ``M[..., :3, 3]``. Frames are named by what they map: ``world_from_joint``.
* float64 throughout; every function broadcasts over leading axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import quat
from .dtypes import F64


def compose_rigid(q1: ArrayLike, t1: ArrayLike, q2: ArrayLike, t2: ArrayLike) -> tuple[F64, F64]:
    """Composition ``F1 F2`` of rigid frames: ``q12 = q1 q2``, ``t12 = q1 t2 + t1``."""
    return quat.multiply(q1, q2), quat.rotate(q1, t2) + np.asarray(t1, dtype=np.float64)


def matrix_from_trs(t: ArrayLike, q: ArrayLike, s: ArrayLike | None = None) -> F64:
    """4x4 matrices ``T R S`` from translations (..., 3), xyzw rotations (..., 4), scales (..., 3).

    This is the glTF node transform: scale first, then rotate, then translate.
    """
    t = np.asarray(t, dtype=np.float64)
    r = quat.matrix_from_quat(q)
    shape = np.broadcast_shapes(t.shape[:-1], r.shape[:-2])
    if s is not None:
        s = np.asarray(s, dtype=np.float64)
        shape = np.broadcast_shapes(shape, s.shape[:-1])
        r = r * s[..., None, :]
    m = np.zeros(shape + (4, 4))
    m[..., :3, :3] = r
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def trs_from_matrix(m: ArrayLike) -> tuple[F64, F64, F64]:
    """Decompose affine matrices ``(..., 4, 4)`` into translation, xyzw rotation and scale.

    Assumes no shear (as glTF requires of node matrices). A negative determinant is carried by
    a negative x scale.
    """
    m = np.asarray(m, dtype=np.float64)
    t = m[..., :3, 3].copy()
    a = m[..., :3, :3]
    s = np.linalg.norm(a, axis=-2)
    det = np.linalg.det(a)
    s[..., 0] = np.where(det < 0.0, -s[..., 0], s[..., 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a / np.where(s == 0.0, 1.0, s)[..., None, :]
    return t, quat.quat_from_matrix(r), s


def invert(m: ArrayLike) -> F64:
    """Inverse of affine matrices ``(..., 4, 4)`` (last row ``0 0 0 1``)."""
    m = np.asarray(m, dtype=np.float64)
    a_inv = np.linalg.inv(m[..., :3, :3])
    out = np.zeros(m.shape)
    out[..., :3, :3] = a_inv
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", a_inv, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(m: ArrayLike, p: ArrayLike) -> F64:
    """Apply affine matrices ``(..., 4, 4)`` to points ``(..., 3)``; broadcasts."""
    m = np.asarray(m, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    return np.einsum("...ij,...j->...i", m[..., :3, :3], p) + m[..., :3, 3]


def transform_vectors(m: ArrayLike, v: ArrayLike) -> F64:
    """Apply the linear part of matrices ``(..., 4, 4)`` to directions ``(..., 3)``."""
    m = np.asarray(m, dtype=np.float64)
    return np.einsum("...ij,...j->...i", m[..., :3, :3], np.asarray(v, dtype=np.float64))


def y_up_from_z_up() -> F64:
    """The 4x4 rotation by -90 degrees about x that turns a Z-up source upright in Y-up glTF.

    It maps ``(x, y, z) -> (x, z, -y)``: +z becomes +y and +y becomes -z.
    """
    m = np.eye(4)
    m[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
    return m
