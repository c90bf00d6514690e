"""Batched quaternion math.

Conventions
-----------
* Quaternions are stored ``x y z w`` (as in glTF) in the last axis, shape ``(..., 4)``.
* The product is Hamilton's: ``multiply(a, b)`` rotates by ``b`` first, then ``a``.
* Rotations act on column vectors: ``rotate(q, v) == matrix_from_quat(q) @ v``.
* float64 throughout; every function broadcasts over leading axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .dtypes import F64

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _as(q: ArrayLike) -> F64:
    return np.asarray(q, dtype=np.float64)


def multiply(a: ArrayLike, b: ArrayLike) -> F64:
    """Hamilton product ``a b`` of quaternions ``(..., 4)`` xyzw; broadcasts."""
    a, b = _as(a), _as(b)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> F64:
    """Conjugate ``(-x, -y, -z, w)`` of ``(..., 4)`` xyzw quaternions."""
    q = _as(q)
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def inverse(q: ArrayLike) -> F64:
    """Inverse ``conj(q) / |q|^2`` of ``(..., 4)`` xyzw quaternions (the conjugate if unit)."""
    q = _as(q)
    return conjugate(q) / np.sum(q * q, axis=-1, keepdims=True)


def normalize(q: ArrayLike) -> F64:
    """Unit quaternions ``(..., 4)``; raises ``ValueError`` on a zero quaternion."""
    q = _as(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("cannot normalise a zero quaternion")
    return q / n


def rotate(q: ArrayLike, v: ArrayLike) -> F64:
    """Rotate vectors ``(..., 3)`` by unit quaternions ``(..., 4)`` xyzw; broadcasts.

    Uses ``v' = v + 2 w (u x v) + 2 u x (u x v)`` with ``u = (x, y, z)``.
    """
    q, v = _as(q), _as(v)
    u = q[..., :3]
    w = q[..., 3:4]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> F64:
    """Quaternions ``(..., 4)`` xyzw for rotations by ``angle`` radians about ``axis`` (..., 3).

    The axis need not be unit length; it must not be zero.
    """
    axis = _as(axis)
    angle = _as(angle)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("rotation axis must not be zero")
    half = 0.5 * angle[..., None]
    return np.concatenate([axis / n * np.sin(half), np.cos(half)], axis=-1)


def _step(q: tuple, c: object, s: object, a: int) -> tuple:
    """``q (c + s e_a)``: ``q`` times a rotation about coordinate axis ``a`` (cos and sin of the
    half angle), on components ``(x, y, z, w)`` (scalars or arrays)."""
    x, y, z, w = q
    px, py, pz, pw = [(w, z, -y, -x), (-z, w, x, -y), (y, -x, w, -z)][a]
    return c * x + s * px, c * y + s * py, c * z + s * pz, c * w + s * pw


def from_axis_sequence(axes: ArrayLike, angles: ArrayLike) -> F64:
    """Products ``q_1 q_2 ... q_k`` of rotations about coordinate axes (intrinsic Euler angles).

    Parameters
    ----------
    axes : (J, k) int, 0/1/2 for x/y/z, -1 for no rotation; joint ``j`` turns about
        ``axes[j, 0]`` first in its own frame, then about ``axes[j, 1]`` of the turned frame ...
        (``R = R_1 R_2 ... R_k``, as BVH rotation channels and scipy's upper-case sequences).
    angles : (F, J, k) radians.

    Returns
    -------
    (F, J, 4) float64 xyzw. Joints are grouped by axis sequence. The product is multilinear in
    the half angles' cosines and sines, so each component is a signed sum of the monomials
    ``(c_1 | s_1)(c_2 | s_2)...``; the signs are found once per sequence by multiplying unit
    quaternions, and the monomials are then formed on whole arrays (a mocap clip has millions).
    """
    axes = np.asarray(axes, dtype=np.int64)
    angles = _as(angles)
    f, j, _ = angles.shape
    out = np.empty((f, j, 4))
    for row in np.unique(axes, axis=0):
        sel = np.flatnonzero(np.all(axes == row, axis=1))
        group = angles[:, sel] if sel.size < j else angles
        steps = [i for i, a in enumerate(row) if a >= 0]
        half = np.moveaxis(group[..., steps] * 0.5, -1, 0)  # (k, F, G), contiguous
        cs = (np.cos(half), np.sin(half))
        result = np.zeros((4,) + half.shape[1:])
        result[3] = 1.0 if not steps else 0.0
        monomials: list[tuple[tuple[int, ...], NDArray[np.float64]]] = [((), np.ones(1))]
        for i in range(len(steps)):
            monomials = [(pick + (b,), value * cs[b][i]) for pick, value in monomials
                         for b in (0, 1)]
        for pick, value in monomials if steps else []:
            q: tuple = (0.0, 0.0, 0.0, 1.0)
            for b, i in zip(pick, steps, strict=True):
                q = _step(q, 1.0 - b, float(b), int(row[i]))
            for k in range(4):
                if q[k]:
                    result[k] += q[k] * value
        out[:, sel] = np.moveaxis(result, 0, -1)
    return out


def matrix_from_quat(q: ArrayLike) -> F64:
    """3x3 rotation matrices ``(..., 3, 3)`` (acting on column vectors) from xyzw quaternions.

    The formula is the usual one for unit quaternions, applied as is (no normalisation), which
    is what glTF viewers such as three.js do with slightly non-unit keys.
    """
    q = _as(q)
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )  # fmt: skip
    return m.reshape(q.shape[:-1] + (3, 3))


def quat_from_matrix(m: ArrayLike) -> F64:
    """Unit xyzw quaternions ``(..., 4)`` from rotation matrices ``(..., 3, 3)``, ``w >= 0``.

    Shepperd's method: pick the largest of ``w, x, y, z`` as the pivot for stability.
    """
    m = _as(m)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    d = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], tr], axis=1)
    pivot = np.argmax(d, axis=1)
    q = np.empty((m.shape[0], 4))
    for k in range(4):
        sel = pivot == k
        if not np.any(sel):
            continue
        a = m[sel]
        if k == 3:
            s = 2.0 * np.sqrt(1.0 + tr[sel])
            q[sel] = np.stack(
                [(a[:, 2, 1] - a[:, 1, 2]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s,
                 (a[:, 1, 0] - a[:, 0, 1]) / s, 0.25 * s], axis=1)  # fmt: skip
        else:
            i, j, m3 = k, (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(np.maximum(1.0 + a[:, i, i] - a[:, j, j] - a[:, m3, m3], 0.0))
            out = np.empty((a.shape[0], 4))
            out[:, i] = 0.25 * s
            out[:, j] = (a[:, j, i] + a[:, i, j]) / s
            out[:, m3] = (a[:, m3, i] + a[:, i, m3]) / s
            out[:, 3] = (a[:, m3, j] - a[:, j, m3]) / s
            q[sel] = out
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(q[:, 3:4] < 0.0, -q, q)
    return q.reshape(shape + (4,))


def slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> F64:
    """Shortest-path spherical interpolation from ``q0`` to ``q1`` at fractions ``t``.

    Parameters
    ----------
    q0, q1 : (..., 4) xyzw quaternions, broadcastable.
    t : (...) fractions, usually in [0, 1]; broadcast against the quaternions' leading axes.

    Returns
    -------
    (..., 4) float64. ``t = 0`` gives ``q0``, ``t = 1`` gives ``q1``, equal keys give the key,
    all exactly. When the two
    are nearly equal (``sin^2`` of the half angle below machine epsilon) a normalised lerp is
    used. Inputs are not renormalised, so slightly non-unit keys interpolate exactly as in
    three.js and other glTF viewers.
    """
    q0, q1 = np.broadcast_arrays(_as(q0), _as(q1))
    t = np.broadcast_to(_as(t)[..., None], q0.shape[:-1] + (1,))
    cos = np.sum(q0 * q1, axis=-1, keepdims=True)
    sign = np.where(cos >= 0.0, 1.0, -1.0)
    sin2 = 1.0 - cos * cos
    tiny = sin2 <= np.finfo(np.float64).eps
    sin = np.sqrt(np.where(tiny, 1.0, sin2))
    angle = np.arctan2(sin, cos * sign)
    s0 = np.where(tiny, 1.0 - t, np.sin((1.0 - t) * angle) / sin)
    s1 = np.where(tiny, t, np.sin(t * angle) / sin)
    out = s0 * q0 + (s1 * sign) * q1
    norm = np.linalg.norm(out, axis=-1, keepdims=True)
    out = np.where(tiny, out / np.where(norm == 0.0, 1.0, norm), out)
    # Equal keys, t = 0 and t = 1 return a key exactly (as viewers do, even if not unit).
    same = np.all(q0 == q1, axis=-1, keepdims=True)
    out = np.where((t == 0.0) | same, q0, out)
    return np.where(t == 1.0, q1, out)


def make_continuous(q: ArrayLike, axis: int = 0) -> F64:
    """Flip signs along ``axis`` so that each quaternion is in the hemisphere of the one before.

    ``q`` and ``-q`` are the same rotation; keyframes written this way interpolate the short way
    in every viewer, whether or not it checks the sign itself. Vectorised: key ``k`` is flipped
    by the product of the signs of the dot products of all consecutive pairs up to ``k`` (a long
    mocap clip has tens of thousands of keys).
    """
    q = np.moveaxis(_as(q), axis, 0)
    if q.shape[0] < 2:
        return np.moveaxis(q.copy(), 0, axis)
    dots = np.sum(q[1:] * q[:-1], axis=-1, keepdims=True)
    signs = np.cumprod(np.where(dots < 0.0, -1.0, 1.0), axis=0)
    out = np.concatenate([q[:1], q[1:] * signs], axis=0)
    return np.moveaxis(out, 0, axis)
