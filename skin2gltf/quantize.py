"""Key values as glTF's normalized integers: what a rotation key costs, and int16 rotations.

Pure numpy; no I/O. glTF 2.0 lets an animation sampler's rotation and morph-weight outputs be
normalized signed or unsigned bytes or shorts (the "Animations" table of the specification),
decoded as ``max(c / m, -1)`` with ``m`` the type's largest value (127, 255, 32767, 65535);
translations, scales and key times stay float32.

* :func:`normalized_ints` finds the smallest such type that holds given float64 values
  *exactly*; the glTF writer stores a rotation or weights output that way whenever one exists
  (writing it loses nothing, where float32 would round), and :func:`output_bytes` counts it so.
* :func:`snorm16_rotations` puts unit quaternions on the int16 lattice (``c / 32767``), choosing
  among the 16 lattice points around each one the point whose rotation is closest both as
  stored (viewers such as three.js build the matrix from the key as it is) and normalised
  (Babylon.js and Blender normalise keys): 8 bytes a key instead of 16, and under 8e-5 rad.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .dtypes import F64

#: The normalized integer types an animation output may use, smallest first.
NORMALIZED_TYPES = (np.dtype("i1"), np.dtype("u1"), np.dtype("<i2"), np.dtype("<u2"))
#: Paths whose outputs may be normalized integers.
NORMALIZED_PATHS = ("rotation", "weights")
SNORM16 = 32767.0

_CORNERS = np.array(list(itertools.product((0.0, 1.0), repeat=4)))  # (16, 4)
_CHUNK = 8192  # quaternions at a time (16 candidates each)


def normalized_ints(values: ArrayLike) -> NDArray | None:
    """The smallest normalized integer array that decodes to exactly ``values``, or None.

    Parameters
    ----------
    values : float64 array of any shape.

    Returns
    -------
    An array of one of :data:`NORMALIZED_TYPES` with the shape of ``values`` whose glTF
    decoding ``max(c / m, -1)`` (computed in float64) gives back every value bit for bit, or
    None when no type does (or ``values`` is empty or not finite).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0 or not np.all(np.isfinite(v)):
        return None
    lo, hi = float(v.min()), float(v.max())
    for dt in NORMALIZED_TYPES:
        info = np.iinfo(dt)
        m = float(info.max)
        if hi > 1.0 or lo < (-1.0 if info.min < 0 else 0.0):
            continue
        c = np.rint(v * m)
        if np.array_equal(c / m, v):
            return c.astype(dt)
    return None


def output_bytes(path: str, values: ArrayLike) -> int:
    """Bytes of a sampler output as the glTF writer stores it: the normalized integers of
    :func:`normalized_ints` for rotation and weights outputs that have them, else float32."""
    v = np.asarray(values, dtype=np.float64)
    if path in NORMALIZED_PATHS:
        ints = normalized_ints(v)
        if ints is not None:
            return int(ints.nbytes)
    return 4 * int(v.size)


def snorm16_rotations(q_xyzw: ArrayLike) -> F64:
    """Unit quaternions ``(..., 4)`` moved onto the int16 lattice: values ``c / 32767``.

    Of the 16 lattice points whose components are the floor or the ceiling of ``32767 q``, the
    one whose rotation is closest to ``q`` for both kinds of viewer is taken: the larger of the
    angle between the normalised point and ``q`` (what Babylon.js and Blender show, normalising
    keys) and ``|M(c) - R(q)|_F / sqrt(2)``, with ``M(c)`` the unit-quaternion formula applied to
    the point as it is (what three.js shows; for a small rotation error that norm is sqrt(2)
    times its angle). Rounding each component instead leaves up to 1.0e-4 for three.js (the
    point's length is off 1 by up to 3e-5); this, under 8e-5 for either (means 3.3e-5 and
    4.2e-5, measured on 20,000 random rotations).

    Returns
    -------
    (..., 4) float64 on the lattice, so that :func:`normalized_ints` writes them as SHORT; ``q``
    and ``-q`` give opposite points.
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    shape = q.shape
    q = q.reshape(-1, 4)
    out = np.empty_like(q)
    for a in range(0, q.shape[0], _CHUNK):
        b = min(q.shape[0], a + _CHUNK)
        out[a:b] = _nearest(q[a:b])
    return out.reshape(shape)


def _nearest(q: F64) -> F64:
    """:func:`snorm16_rotations` of (n, 4) quaternions, components first: (4, n, 16)."""
    qc = q.T[:, :, None]  # (4, n, 1)
    p = np.clip(np.floor(qc * SNORM16) + _CORNERS.T[:, None, :], -SNORM16, SNORM16) / SNORM16
    x, y, z, w = p
    qx, qy, qz, qw = qc
    vv = x * x + y * y + z * z
    length = np.sqrt(vv + w * w)
    # Normalised point against q: the chord between them (same hemisphere) and its angle.
    cos = np.abs(x * qx + y * qy + z * qz + w * qw) / np.where(length == 0.0, 1.0, length)
    chord = np.sqrt(np.maximum(2.0 - 2.0 * cos, 0.0))
    angle = 4.0 * np.arcsin(np.minimum(chord / 2.0, 1.0))
    # The unit-quaternion formula on the point as it is, against q's rotation:
    # |M(p) - M(q)|_F^2 / 8 = (|v_p|^2 - |v_q|^2)^2 + |v_p x v_q|^2 + |w_p v_p - w_q v_q|^2,
    # a form without the cancellation of the matrices' difference; / sqrt(2) is its angle.
    norms = vv - (qx * qx + qy * qy + qz * qz)
    cx, cy, cz = y * qz - z * qy, z * qx - x * qz, x * qy - y * qx
    mx, my, mz = w * x - qw * qx, w * y - qw * qy, w * z - qw * qz
    formula = 2.0 * np.sqrt(norms * norms + cx * cx + cy * cy + cz * cz
                            + mx * mx + my * my + mz * mz)
    best = np.argmin(np.maximum(angle, formula), axis=1)
    return p[:, np.arange(q.shape[0]), best].T
