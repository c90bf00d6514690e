"""Rigid frames and matrices against scipy and plain matrix algebra."""

import numpy as np
from scipy.spatial.transform import Rotation

from skin2gltf import transforms

RNG = np.random.default_rng(7)


def frames(n):
    q = Rotation.random(n, random_state=int(RNG.integers(1 << 31))).as_quat()
    t = RNG.normal(size=(n, 3))
    return q, t


def test_matrix_from_trs_is_translate_rotate_scale():
    q, t = frames(20)
    s = RNG.uniform(0.5, 2, size=(20, 3))
    m = transforms.matrix_from_trs(t, q, s)
    r = Rotation.from_quat(q).as_matrix()
    expected = np.zeros((20, 4, 4))
    expected[:, :3, :3] = r @ np.stack([np.diag(x) for x in s])
    expected[:, :3, 3] = t
    expected[:, 3, 3] = 1
    assert np.allclose(m, expected, atol=1e-12)


def rigid_matrix(q, t):
    """4x4 frames built with scipy, independently of transforms.py."""
    m = np.zeros(np.shape(q)[:-1] + (4, 4))
    m[..., :3, :3] = Rotation.from_quat(np.reshape(q, (-1, 4))).as_matrix().reshape(
        np.shape(q)[:-1] + (3, 3))
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def test_compose_rigid_matches_matrix_product():
    q1, t1 = frames(50)
    q2, t2 = frames(50)
    q, t = transforms.compose_rigid(q1, t1, q2, t2)
    expected = rigid_matrix(q1, t1) @ rigid_matrix(q2, t2)
    assert np.allclose(rigid_matrix(q, t), expected, atol=1e-12)


def test_trs_from_matrix_roundtrip_with_scale_and_mirror():
    q, t = frames(30)
    s = RNG.uniform(0.3, 3, size=(30, 3))
    s[::3, 0] *= -1
    m = transforms.matrix_from_trs(t, q, s)
    t2, q2, s2 = transforms.trs_from_matrix(m)
    assert np.allclose(transforms.matrix_from_trs(t2, q2, s2), m, atol=1e-9)


def test_invert_general_affine():
    q, t = frames(10)
    s = RNG.uniform(0.3, 3, size=(10, 3))
    m = transforms.matrix_from_trs(t, q, s)
    assert np.allclose(transforms.invert(m) @ m, np.eye(4), atol=1e-12)


def test_y_up_from_z_up_stands_z_upright():
    m = transforms.y_up_from_z_up()
    assert np.allclose(transforms.transform_points(m, [0, 0, 1]), [0, 1, 0])
    assert np.allclose(transforms.transform_points(m, [0, 1, 0]), [0, 0, -1])
    assert np.isclose(np.linalg.det(m[:3, :3]), 1.0)
