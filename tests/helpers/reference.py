"""Independent evaluations for tests: the rig's data in, positions out, with scipy and plain
numpy and no skin2gltf function on the way (so a bug there cannot hide in the expectation).

Covers what the glTF specification defines for LINEAR and STEP channels of translation,
rotation (shortest-path slerp, scipy's ``Slerp``) and scale; forward kinematics; linear blend
skinning; dual quaternion skinning (Kavan et al. 2008) and skinning with centres of rotation
(Le and Hodgins 2016) for rigid joint motions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

if TYPE_CHECKING:
    from skin2gltf.rig import Skeleton


def _sample(channel, t: np.ndarray) -> np.ndarray:
    times, values = np.asarray(channel.times), np.asarray(channel.values)
    t = np.clip(t, times[0], times[-1])
    if channel.interpolation == "STEP":
        return values[np.searchsorted(times, t, side="right") - 1]
    if channel.interpolation != "LINEAR":
        raise NotImplementedError(channel.interpolation)
    if times.size == 1:
        return np.repeat(values, t.size, axis=0)
    if channel.path == "rotation":
        return Slerp(times, Rotation.from_quat(values))(t).as_quat()
    return np.column_stack([np.interp(t, times, values[:, c]) for c in range(values.shape[1])])


def world_frames(skeleton, animation, times) -> np.ndarray:
    """(F, N, 4, 4) world frames of every node at ``times``."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    n = len(skeleton.names)
    trs = {"translation": np.repeat(np.asarray(skeleton.translations)[None], t.size, 0),
           "rotation": np.repeat(np.asarray(skeleton.rotations)[None], t.size, 0),
           "scale": np.repeat(np.asarray(skeleton.scales)[None], t.size, 0)}
    if animation is not None:
        for c in animation.channels:
            if c.path in trs:
                trs[c.path][:, c.node] = _sample(c, t)
    out = np.zeros((t.size, n, 4, 4))
    parents = np.asarray(skeleton.parents)
    for f in range(t.size):
        for j in range(n):
            local = np.eye(4)
            local[:3, :3] = Rotation.from_quat(trs["rotation"][f, j]).as_matrix() * \
                trs["scale"][f, j][None, :]
            local[:3, 3] = trs["translation"][f, j]
            out[f, j] = local if parents[j] < 0 else out[f, parents[j]] @ local
    return out


def skin_matrices(world: np.ndarray, joints, inverse_binds) -> np.ndarray:
    """(F, J, 4, 4) ``G_j B_j^-1`` for a skin's joint nodes."""
    return world[:, np.asarray(joints)] @ np.asarray(inverse_binds)


def lbs(positions, joints, weights, mats) -> np.ndarray:
    """(F, V, 3) linear blend skinning, vertex by vertex."""
    p = np.column_stack([positions, np.ones(len(positions))])
    m = np.einsum("vk,fvkij->fvij", np.asarray(weights), mats[:, np.asarray(joints)])
    return np.einsum("fvij,vj->fvi", m, p)[..., :3]


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions, written out."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def dqs(positions, joints, weights, mats) -> np.ndarray:
    """(F, V, 3) dual quaternion skinning of rigid skinning matrices ``mats``: blend the unit
    dual quaternions ``(q, 0.5 (t, 0) q)`` in the hemisphere of the heaviest joint's, divide by
    the real part's norm, and apply ``R p + 2 (dual conj(real))``."""
    joints, weights = np.asarray(joints), np.asarray(weights)
    f, nj = mats.shape[:2]
    q = Rotation.from_matrix(mats[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(f, nj, 4)
    t = mats[..., :3, 3]
    out = np.zeros((f, len(positions), 3))
    for fi in range(f):
        for v, p in enumerate(positions):
            js, ws = joints[v], weights[v]
            pivot = q[fi, js[np.argmax(ws)]]
            real, dual = np.zeros(4), np.zeros(4)
            for j, w in zip(js, ws, strict=True):
                if w == 0.0:
                    continue
                qr = q[fi, j] * (1.0 if q[fi, j] @ pivot >= 0 else -1.0)
                real += w * qr
                dual += w * 0.5 * _qmul(np.array([*t[fi, j], 0.0]), qr)
            norm = np.linalg.norm(real)
            real, dual = real / norm, dual / norm
            conj = real * [-1.0, -1.0, -1.0, 1.0]
            trans = 2.0 * _qmul(dual, conj)[:3]
            out[fi, v] = Rotation.from_quat(real).apply(p) + trans
    return out


def cor(positions, joints, weights, mats, centers, valid) -> np.ndarray:
    """(F, V, 3) skinning with centres of rotation (Le and Hodgins 2016) for rigid ``mats``:
    the joints' quaternions blended in the hemisphere of the heaviest joint's and normalised
    give ``R``; the vertex goes to ``R (p - c) + LBS(c)``. Vertices with ``valid`` False are
    skinned by :func:`lbs`. The centres ``c`` are data here (the tests check them against the
    paper's formula separately)."""
    joints, weights = np.asarray(joints), np.asarray(weights)
    centers, valid = np.asarray(centers, dtype=float), np.asarray(valid, dtype=bool)
    f, nj = mats.shape[:2]
    q = Rotation.from_matrix(mats[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(f, nj, 4)
    out = lbs(positions, joints, weights, mats)
    moved_c = lbs(centers, joints, weights, mats)
    for fi in range(f):
        for v, p in enumerate(positions):
            if not valid[v]:
                continue
            js, ws = joints[v], weights[v]
            pivot = q[fi, js[np.argmax(ws)]]
            blend = np.zeros(4)
            for j, w in zip(js, ws, strict=True):
                blend += w * q[fi, j] * (1.0 if q[fi, j] @ pivot >= 0 else -1.0)
            rot = Rotation.from_quat(blend / np.linalg.norm(blend))
            out[fi, v] = rot.apply(np.asarray(p) - centers[v]) + moved_c[fi, v]
    return out


def scipy_world(sk: Skeleton) -> np.ndarray:
    """(N, 4, 4) rest world frames by walking up to the root with scipy, independently."""
    out = np.zeros((len(sk), 4, 4))
    for j in range(len(sk)):
        r, t = Rotation.identity(), np.zeros(3)
        chain = []
        k = j
        while k >= 0:
            chain.append(k)
            k = sk.parents[k]
        for k in reversed(chain):
            t = r.apply(sk.translations[k]) + t
            r = r * Rotation.from_quat(sk.rotations[k])
        out[j, :3, :3], out[j, :3, 3], out[j, 3, 3] = r.as_matrix(), t, 1.0
    return out


def rigid_matrix(q, t):
    """4x4 frames built with scipy, independently of transforms.py."""
    m = np.zeros(np.shape(q)[:-1] + (4, 4))
    m[..., :3, :3] = Rotation.from_quat(np.reshape(q, (-1, 4))).as_matrix().reshape(
        np.shape(q)[:-1] + (3, 3))
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def dense_weights(v, joints, weights):
    j = int(joints.max()) + 1
    w = np.zeros((v, j))
    for k in range(joints.shape[1]):
        np.add.at(w, (np.arange(v), joints[:, k]), weights[:, k])
    return w


def formula_centers(p, w, area, cent, wt, sigma):
    """The paper's formula literally: every vertex (weights ``w``) against every surface
    sample (area, centroid, weights ``wt``)."""
    j = w.shape[1]
    centers = np.zeros_like(p)
    valid = np.zeros(p.shape[0], bool)
    for i in range(p.shape[0]):
        s = np.zeros(area.shape[0])
        for a in range(j):
            for b in range(j):
                if a != b:
                    x = w[i, a] * wt[:, b] - w[i, b] * wt[:, a]
                    s += w[i, a] * w[i, b] * wt[:, a] * wt[:, b] * np.exp(-(x * x) / sigma**2)
        den = np.sum(s * area)
        if den > 0:
            valid[i] = True
            centers[i] = np.sum((s * area)[:, None] * cent, axis=0) / den
        else:
            centers[i] = p[i]
    return centers, valid


def brute_force_centers(p, faces, joints, weights, sigma):
    """The formula over the triangles themselves."""
    w = dense_weights(p.shape[0], joints, weights)
    tri = p[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return formula_centers(p, w, area, tri.mean(axis=1), w[faces].mean(axis=1), sigma)


def subdivided_centers(p, faces, joints, weights, sigma, eps, cap):
    """The formula over a finer mesh: a triangle whose corners' weight vectors differ by more
    than ``eps`` along some edge is cut by an n x n grid (n = ceil(largest / eps), at most
    ``cap``), each small triangle built from its grid points, with their linearly
    interpolated weights."""
    w = dense_weights(p.shape[0], joints, weights)
    area, cent, wt = [], [], []
    for f in faces:
        x, y = p[f], w[f]
        worst = max(np.linalg.norm(y[a] - y[b]) for a, b in ((0, 1), (1, 2), (2, 0)))
        n = min(max(int(np.ceil(worst / eps)), 1), cap)

        def grid(i, j, c, n=n):
            return c[0] + i / n * (c[1] - c[0]) + j / n * (c[2] - c[0])

        small = [[(i, j), (i + 1, j), (i, j + 1)] for i in range(n) for j in range(n - i)]
        small += [[(i + 1, j), (i + 1, j + 1), (i, j + 1)]
                  for i in range(n) for j in range(n - i - 1)]
        for corners in small:
            q = np.array([grid(i, j, x) for i, j in corners])
            area.append(0.5 * np.linalg.norm(np.cross(q[1] - q[0], q[2] - q[0])))
            cent.append(q.mean(axis=0))
            wt.append(np.mean([grid(i, j, y) for i, j in corners], axis=0))
    return formula_centers(p, w, np.array(area), np.array(cent), np.array(wt), sigma)
