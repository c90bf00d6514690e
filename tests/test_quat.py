"""Quaternion math against scipy's Rotation and Slerp (an independent formulation)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf import quat

RNG = np.random.default_rng(20261214)


def random_quats(n: int) -> np.ndarray:
    return Rotation.random(n, random_state=RNG.integers(1 << 31)).as_quat()  # xyzw


def same_rotation(a: np.ndarray, b: np.ndarray, atol: float = 1e-12) -> bool:
    """q and -q are the same rotation."""
    d = np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    return bool(np.all(d < atol))


def test_multiply_matches_scipy_composition():
    a, b = random_quats(200), random_quats(200)
    expected = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    assert same_rotation(quat.multiply(a, b), expected)


def test_multiply_broadcasts_over_leading_axes():
    a = random_quats(12).reshape(3, 4, 4)
    b = random_quats(4)
    out = quat.multiply(a, b)
    assert out.shape == (3, 4, 4)
    want = (Rotation.from_quat(a.reshape(-1, 4)) * Rotation.from_quat(np.tile(b, (3, 1)))).as_quat()
    assert all(same_rotation(o, w) for o, w in zip(out.reshape(-1, 4), want, strict=True))


def test_conjugate_and_inverse_undo_the_rotation():
    q = random_quats(50)
    assert np.allclose(quat.multiply(q, quat.conjugate(q)), [0, 0, 0, 1], atol=1e-12)
    s = 2.5 * q
    assert np.allclose(quat.multiply(s, quat.inverse(s)), [0, 0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("shape", [(), (6,), (2, 3)])
def test_inverse_of_scaled_quaternions_of_any_shape_is_scipys_inverse_over_the_squared_norm(
        shape):
    q = random_quats(int(np.prod(shape, dtype=int))).reshape(*shape, 4)
    scale = RNG.uniform(0.5, 3.0, size=(*shape, 1))
    got = quat.inverse(scale * q)
    want = Rotation.from_quat(q.reshape(-1, 4)).inv().as_quat().reshape(q.shape) / scale
    assert got.shape == q.shape
    d = np.minimum(np.linalg.norm(got - want, axis=-1), np.linalg.norm(got + want, axis=-1))
    assert np.all(d < 1e-12)


def test_rotate_and_matrix_match_scipy():
    q = random_quats(100)
    v = RNG.normal(size=(100, 3))
    r = Rotation.from_quat(q)
    assert np.allclose(quat.rotate(q, v), r.apply(v), atol=1e-12)
    assert np.allclose(quat.matrix_from_quat(q), r.as_matrix(), atol=1e-12)


def test_axis_angle_matches_scipy_rotvec():
    axis = RNG.normal(size=(100, 3))
    angle = RNG.uniform(-2 * np.pi, 2 * np.pi, size=100)
    unit = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    expected = Rotation.from_rotvec(unit * angle[:, None]).as_quat()
    assert same_rotation(quat.from_axis_angle(axis, angle), expected)
    with pytest.raises(ValueError, match="^rotation axis must not be zero$"):
        quat.from_axis_angle([0, 0, 0], 1.0)


def test_quat_from_matrix_roundtrip_all_pivots():
    q = random_quats(400)
    # Include rotations near 180 degrees about each axis, where the w pivot fails.
    q = np.concatenate([q, [[1, 0, 0, 1e-9], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = quat.quat_from_matrix(Rotation.from_quat(q).as_matrix())
    assert same_rotation(back, q, atol=1e-9)
    assert np.all(back[:, 3] >= 0)


def test_slerp_matches_scipy_and_takes_the_short_way():
    q0, q1 = random_quats(60), random_quats(60)
    t = RNG.uniform(0, 1, size=60)
    for i in range(60):
        expected = Slerp([0, 1], Rotation.from_quat([q0[i], q1[i]]))(t[i]).as_quat()
        # Flipping the sign of an end must not change the result: shortest path.
        got = quat.slerp(q0[i], -q1[i] if i % 2 else q1[i], t[i])
        assert same_rotation(got, expected, atol=1e-9)


def test_slerp_endpoints_and_unit_length():
    q0, q1 = random_quats(100), random_quats(100)
    assert np.array_equal(quat.slerp(q0, q1, 0.0), q0)
    assert np.array_equal(quat.slerp(q0, q1, 1.0), q1)
    t = np.linspace(0, 1, 100)
    assert np.allclose(np.linalg.norm(quat.slerp(q0, q1, t), axis=1), 1.0, atol=1e-12)


def test_slerp_of_nearly_equal_quaternions_is_a_normalised_lerp():
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    q1 = Rotation.from_rotvec([0, 0, 1e-9]).as_quat()
    out = quat.slerp(q0, q1, 0.5)
    assert np.all(np.isfinite(out))
    assert np.isclose(np.linalg.norm(out), 1.0)
    assert same_rotation(out, Rotation.from_rotvec([0, 0, 0.5e-9]).as_quat(), atol=1e-15)


def test_slerp_of_parallel_keys_of_other_lengths_is_normalised_as_three_js_does():
    """Keys on one axis but of lengths 1 and 1.002: their cosine is over 1, so the lerp is
    taken and normalised (three.js's slerpFlat does the same), giving the unit key."""
    out = quat.slerp([0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.002], 0.5)
    assert out.tolist() == [0.0, 0.0, 0.0, 1.0]


def test_make_continuous_keeps_each_key_in_the_last_ones_hemisphere():
    q = random_quats(30)
    q[RNG.uniform(size=30) < 0.5] *= -1
    c = quat.make_continuous(q)
    assert same_rotation(c, q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=1) >= 0)


def test_from_axis_sequence_is_scipys_intrinsic_euler():
    orders = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "ZXZ", "XYX"]
    axes = np.array([["XYZ".index(a) for a in o] for o in orders])
    angles = RNG.uniform(-np.pi, np.pi, (20, len(orders), 3))
    q = quat.from_axis_sequence(axes, angles)
    for j, o in enumerate(orders):
        ref = Rotation.from_euler(o, angles[:, j]).as_quat()
        assert same_rotation(q[:, j], ref, atol=1e-12)
    two = quat.from_axis_sequence([[2, 0, -1]], angles[:, :1])
    ref = Rotation.from_euler("ZX", angles[:, 0, :2]).as_quat()
    assert same_rotation(two[:, 0], ref, atol=1e-12)
    assert np.allclose(quat.from_axis_sequence([[-1, -1, -1]], angles[:, :1]), quat.IDENTITY)
