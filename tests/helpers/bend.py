"""Closed forms for the bent capped cylinder, written without skin2gltf's math.

The generated cylinder stands along +y with joint 0 at the origin, joint 1 at ``c = (0, L/2,
0)`` and joint 2 at ``(0, L, 0)``; with linear weights a vertex follows joint 1 with
``w = y / L`` and joint 0 (which stays put) with ``1 - w``. Bending joint 1 by ``theta``
about x:

* LBS moves a vertex to ``p + w (R - I)(p - c)`` (the blend of the identity and the rotation
  about ``c``);
* DQS blends the identity's and the rotation's dual quaternions, both about the same line
  through ``c``, so the result is a rotation about that line by
  ``alpha(w) = 2 atan2(w sin(theta/2), 1 - w + w cos(theta/2))``.

The metrics follow skin2gltf.quality's definitions (its module docstring): the volume by the
divergence theorem over the triangles, the ring ratio as the middle ring's mean distance to
joint 1 over ``r``, the bulge as the largest distance to the two posed bone segments over ``r``.
"""

from __future__ import annotations

import numpy as np


def rot_x(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _w(p: np.ndarray, length: float) -> np.ndarray:
    return np.clip(p[:, 1] / length, 0.0, 1.0)


def lbs(p: np.ndarray, length: float, theta: float) -> np.ndarray:
    c = np.array([0.0, 0.5 * length, 0.0])
    return p + _w(p, length)[:, None] * ((p - c) @ (rot_x(theta) - np.eye(3)).T)


def dqs(p: np.ndarray, length: float, theta: float) -> np.ndarray:
    c = np.array([0.0, 0.5 * length, 0.0])
    w = _w(p, length)
    alpha = 2.0 * np.arctan2(w * np.sin(theta / 2), 1.0 - w + w * np.cos(theta / 2))
    ca, sa = np.cos(alpha), np.sin(alpha)
    d = p - c
    return c + np.column_stack([d[:, 0], ca * d[:, 1] - sa * d[:, 2], sa * d[:, 1] + ca * d[:, 2]])


def volume(p: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    return float(np.sum(a * np.cross(b, c)) / 6.0)


def _segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((x - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


def joints(length: float, theta: float) -> np.ndarray:
    c = np.array([0.0, 0.5 * length, 0.0])
    return np.stack([np.zeros(3), c, c + rot_x(theta) @ c])


def ring_ratio(posed: np.ndarray, rest: np.ndarray, length: float, theta: float,
               radius: float) -> float:
    ring = (np.abs(rest[:, 1] - 0.5 * length) < 1e-9) & (
        np.abs(np.hypot(rest[:, 0], rest[:, 2]) - radius) < 1e-9)
    assert ring.any()
    return float(np.linalg.norm(posed[ring] - joints(length, theta)[1], axis=1).mean() / radius)


def bulge(posed: np.ndarray, length: float, theta: float, radius: float) -> float:
    j = joints(length, theta)
    return float(np.minimum(_segment(posed, j[0], j[1]), _segment(posed, j[1], j[2])).max()
                 / radius)
