"""Rigid frames and matrices against scipy and plain matrix algebra."""

import warnings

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


def test_trs_from_matrix_of_float32_and_integer_matrices_is_float64():
    """glTF node matrices arrive as float32; the parts come out float64 (exact widenings)."""
    m = np.array([[0, -2, 0, 1.5], [2, 0, 0, -2.25], [0, 0, 2, 3], [0, 0, 0, 1]])
    for dt in (np.float32, np.int64):
        t, q, s = transforms.trs_from_matrix(m.astype(dt) if dt is np.float32
                                             else np.rint(m).astype(dt))
        assert t.dtype == q.dtype == s.dtype == np.float64
    t, q, s = transforms.trs_from_matrix(m.astype(np.float32))
    assert t.tolist() == [1.5, -2.25, 3.0] and s.tolist() == [2.0, 2.0, 2.0]
    r = Rotation.from_quat(q)
    assert np.allclose(r.as_matrix(), m[:3, :3] / 2, atol=1e-15)


def test_trs_from_matrix_of_an_infinite_scale_warns_of_nothing():
    """An infinite column has no direction: its rotation is NaN, said by the values alone,
    not by a numpy warning on the user's terminal."""
    m = np.eye(4)
    m[0, 0] = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t, q, s = transforms.trs_from_matrix(m)
    assert s.tolist() == [np.inf, 1.0, 1.0] and np.isnan(q).all()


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
