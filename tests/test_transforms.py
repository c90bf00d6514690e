"""Rigid frames and matrices against scipy and plain matrix algebra."""

import warnings

import numpy as np
from helpers.reference import rigid_matrix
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


def test_points_and_vectors_of_float32_and_integer_input_are_moved_in_float64():
    """float32 and integer input is widened first, long double rounded: the products are
    float64 (in float32, 1/3 * 3 + 2**-30 would round the small term away)."""
    m = np.eye(4)
    m[:3, :3] = np.diag([1 / 3, 3.0, 1.0])
    m[:3, 3] = [0.0, 0.0, 2**-30]
    m32 = m.astype(np.float32)
    p32 = np.array([[3.0, 2**-30, 1.0]], dtype=np.float32)
    want_p = m32.astype(np.float64)[:3, :3] @ p32[0].astype(np.float64) \
        + m32.astype(np.float64)[:3, 3]
    want_v = m32.astype(np.float64)[:3, :3] @ p32[0].astype(np.float64)
    for mm, pp in ((m32, p32), (m32, p32.astype(np.float64)), (m, p32)):
        got_p = transforms.transform_points(mm, pp)
        got_v = transforms.transform_vectors(mm, pp)
        assert got_p.dtype == got_v.dtype == np.float64
        if mm is m32:
            assert got_p[0].tolist() == want_p.tolist() and got_v[0].tolist() == want_v.tolist()
    # long double input is rounded to float64 first, each operand on its own
    for mm, pp in ((m.astype(np.longdouble), p32), (m, p32.astype(np.longdouble))):
        assert transforms.transform_points(mm, pp).dtype == np.float64
        assert transforms.transform_vectors(mm, pp).dtype == np.float64
    ints = transforms.transform_points(np.eye(4, dtype=np.int64), [[1, 2, 3]])
    assert ints.dtype == np.float64 and ints.tolist() == [[1.0, 2.0, 3.0]]
    assert transforms.transform_vectors(np.eye(4, dtype=np.int64), [[1, 2, 3]]).dtype == \
        np.float64


def test_invert_of_float32_is_computed_in_float64():
    """The inverse of diag(3, 3, 3) is exactly the float64 1/3 (float32 would give
    0.3333333432674408), and the translation follows."""
    m = np.diag([3.0, 3.0, 3.0, 1.0]).astype(np.float32)
    m[:3, 3] = [1.0, 2.0, 3.0]
    inv = transforms.invert(m)
    assert inv.dtype == np.float64
    assert np.diag(inv).tolist() == [1 / 3, 1 / 3, 1 / 3, 1.0]
    assert inv[:3, 3].tolist() == [-1 / 3, -2 / 3, -1.0]


def test_matrix_from_trs_broadcasts_translations_and_scales_over_one_rotation():
    """Five translations (or five scales) with one rotation give five matrices, each
    T R S with R from scipy."""
    q = Rotation.from_rotvec([0.3, -0.2, 0.5])
    t = RNG.normal(size=(5, 3))
    s = RNG.uniform(0.5, 2.0, size=(5, 3))
    for tt, ss in ((t, None), (t[0], s), (np.zeros(3), s)):
        m = transforms.matrix_from_trs(tt, q.as_quat(), ss)
        assert m.shape == (5, 4, 4)
        scale = np.ones((5, 3)) if ss is None else ss
        want = np.zeros((5, 4, 4))
        want[:, :3, :3] = q.as_matrix()[None] * scale[:, None, :]
        want[:, :3, 3] = tt
        want[:, 3, 3] = 1.0
        assert np.allclose(m, want, atol=1e-12)


def test_matrix_from_trs_rounds_long_double_scales_first():
    """A long double scale is rounded to float64 before it scales the rotation, as all input
    is (metamorphic: the same matrix as from the rounded scale, to the bit)."""
    q = [0.1865168763949313, -0.19597346002732666, 0.950047103190218, 0.15561606441711276]
    s = np.full(3, np.longdouble(1) + np.longdouble(2) ** -53 * 1.4375, dtype=np.longdouble)
    assert np.longdouble(s[0].astype(np.float64)) != s[0]  # a scale float64 cannot hold
    m = transforms.matrix_from_trs(np.zeros(3), q, s)
    assert m.dtype == np.float64
    assert m.tobytes() == transforms.matrix_from_trs(np.zeros(3), q, s.astype(np.float64)).tobytes()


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
