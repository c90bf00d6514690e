"""Rigs and rig parts built in code for the tests: a star of random joints, random rigid joint
frames and random weights."""

import numpy as np
from scipy.spatial.transform import Rotation

from skin2gltf import quat, transforms
from skin2gltf.playback import clip_from_keys
from skin2gltf.rig import Mesh, Rig, Skeleton, Skin
from skin2gltf.skinning import bind_inverses


def star_rig(joints: int, influences: int, vertices: int = 500, seed: int = 0) -> Rig:
    """A root with ``joints - 1`` children, random bind pose, random weights, a short clip."""
    rng = np.random.default_rng(seed)
    sk = Skeleton([f"bone {j}" for j in range(joints)], [-1] + [0] * (joints - 1),
                  rng.normal(size=(joints, 3)),
                  Rotation.random(joints, random_state=seed).as_quat())
    j = np.stack([rng.choice(joints, influences, replace=False) for _ in range(vertices)])
    w = rng.uniform(0.05, 1, size=(vertices, influences))
    w /= w.sum(axis=1, keepdims=True)
    pos = rng.normal(size=(vertices, 3))
    faces = rng.integers(0, vertices, size=(vertices, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    kq = Rotation.random(3 * joints, random_state=seed + 1).as_quat().reshape(3, joints, 4)
    kt = np.repeat(sk.translations[None], 3, axis=0)
    clip = clip_from_keys(sk, kt, kq, name="wiggle", playback="loop")
    return Rig("star", sk, Skin(np.arange(joints), bind_inverses(sk)),
               [Mesh("blob", pos, faces, j, w)], [clip])


def rigid(rot: Rotation, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot.as_matrix()
    m[:3, 3] = t
    return m


def random_rigid(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rots = Rotation.random(n, random_state=seed)
    return np.stack([rigid(rots[i], rng.normal(size=3)) for i in range(n)])


def random_weights(v: int, j: int, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    joints = np.stack([rng.choice(j, size=k, replace=False) for _ in range(v)])
    w = rng.random((v, k)) + 0.05
    return joints, w / w.sum(axis=1, keepdims=True)


def random_rig(rng, vertices, influences, joints, frames, scale=1.0, offset=0.0):
    """Rest points, normals, joints, weights (some slots unused) and affine skinning matrices."""
    p = offset + scale * rng.normal(size=(vertices, 3))
    n = rng.normal(size=(vertices, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    j = rng.integers(0, joints, size=(vertices, influences))
    w = rng.random((vertices, influences)) ** 2
    if influences > 1:
        w[rng.random((vertices, influences)) < 0.2] = 0.0  # unused slots
        w[:, 0] += 1e-3
    w /= w.sum(axis=1, keepdims=True)
    j = np.where(w > 0, j, 0)
    q = quat.normalize(rng.normal(size=(frames, joints, 4)))
    t = offset + scale * rng.normal(size=(frames, joints, 3))
    s = rng.uniform(0.5, 2.0, size=(frames, joints, 3))  # non-uniform scale: LBS is linear
    mats = transforms.matrix_from_trs(t, q, s)
    return p, n, j, w, mats


def hard_rig(seed: int, vertices: int, frames: int, joints: int = 9, scaled: bool = False):
    """A rig for DQS and CoR at their edges: four influence slots with unused (zero) ones,
    weight sums from 0.6 to 1.4 (not normalised), joints turned far enough that many of a
    vertex's quaternions lie in the other hemisphere from its heaviest one's, the last vertex
    with no weight at all; rigid matrices, or with ``scaled`` non-uniform positive scales.

    Returns rest points, unit normals, joints, weights, skinning matrices (F, J, 4, 4), and CoR
    centres (V, 3) with their validity (V,) (about one vertex in five without a centre)."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(vertices, 3))
    n = rng.normal(size=(vertices, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    j = rng.integers(0, joints, size=(vertices, 4))
    w = rng.random((vertices, 4)) + 0.05
    w[rng.random((vertices, 4)) < 0.2] = 0.0
    w[:, 0] += 0.05
    w *= rng.uniform(0.6, 1.4, size=(vertices, 1)) / w.sum(axis=1, keepdims=True)
    w[-1] = 0.0
    rot = Rotation.random(frames * joints, random_state=seed).as_matrix()
    mats = np.tile(np.eye(4), (frames, joints, 1, 1))
    mats[..., :3, :3] = rot.reshape(frames, joints, 3, 3)
    if scaled:
        scale = rng.uniform(0.5, 2.0, size=(frames, joints, 1, 3))
        mats[..., :3, :3] *= scale
    mats[..., :3, 3] = rng.normal(size=(frames, joints, 3))
    centres = p + 0.3 * rng.normal(size=p.shape)
    valid = rng.random(vertices) > 0.2
    return p, n, j, w, mats, centres, valid
