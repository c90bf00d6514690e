"""Mutation survivors of skin2gltf.deformers: stretched normals, zero and extreme normals,
the CoR cache's value types. Expected values are closed forms written here."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf import deformers
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder

# Two frames, three joints, three vertices (F != V != J, so a swapped axis shows).
ROT = Rotation.from_rotvec([[0.3, -0.5, 0.9], [-1.1, 0.2, 0.4]])  # one rotation per frame
STRETCH = np.array([
    [[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 0.5]],
    [[0.7, 0.0, 0.2], [0.0, 1.5, 0.0], [0.2, 0.0, 1.2]],
    [[1.0, -0.4, 0.0], [-0.4, 0.8, 0.0], [0.0, 0.0, 3.0]],
])  # symmetric, positive definite
SHIFT = np.array([[[0.5, -1.0, 2.0], [1.5, 0.0, -0.5], [-2.0, 1.0, 0.25]],
                  [[0.0, 0.3, -0.7], [1.0, 1.0, 1.0], [-0.2, 0.4, 2.0]]])
P = np.array([[0.2, -0.4, 1.0], [1.5, 0.5, -0.3], [-0.7, 2.0, 0.1]])
N = np.array([[0.0, 0.6, 0.8], [1.0, 0.0, 0.0], [0.48, 0.6, 0.64]])
JOINTS = np.array([[0, 1], [2, 0], [1, 2]])
WEIGHTS = np.array([[0.25, 0.75], [0.6, 0.4], [0.5, 0.5]])


def shared_rotation_mats() -> np.ndarray:
    """(2, 3, 4, 4): in each frame every joint has the same rotation R_f, its own stretch S_j
    and its own translation: M = [R_f S_j | t]."""
    m = np.tile(np.eye(4), (2, 3, 1, 1))
    for f in range(2):
        for j in range(3):
            m[f, j, :3, :3] = ROT[f].as_matrix() @ STRETCH[j]
            m[f, j, :3, 3] = SHIFT[f, j]
    return m


def expected_shared_rotation():
    """With one rotation R per frame, DQS blends to R and the translations' mean, CoR to the
    same (R S_b (v - c) + LBS(c) = R S_b v + sum w t); normals go by R S_b^-1 (S_b symmetric)."""
    pos = np.empty((2, 3, 3))
    nrm = np.empty((2, 3, 3))
    for f in range(2):
        r = ROT[f].as_matrix()
        for v in range(3):
            sb = sum(WEIGHTS[v, k] * STRETCH[JOINTS[v, k]] for k in range(2))
            t = sum(WEIGHTS[v, k] * SHIFT[f, JOINTS[v, k]] for k in range(2))
            pos[f, v] = r @ sb @ P[v] + t
            n = r @ np.linalg.inv(sb).T @ N[v]
            nrm[f, v] = n / np.sqrt(n @ n)
    return pos, nrm


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_stretched_blend_moves_points_and_normals_by_the_blended_stretch(method):
    mats = shared_rotation_mats()
    if method == "dqs":
        pos, nrm = deformers.dqs(P, JOINTS, WEIGHTS, mats, normals=N)
    else:
        centers = np.array([[1.0, 2.0, 3.0], [-0.5, 0.0, 0.5], [0.0, -1.0, 0.0]])
        pos, nrm = deformers.cor(P, JOINTS, WEIGHTS, mats, centers, np.ones(3, bool), normals=N)
    want_pos, want_nrm = expected_shared_rotation()
    assert pos.shape == nrm.shape == (2, 3, 3)
    assert np.allclose(pos, want_pos, atol=1e-12)
    assert np.allclose(nrm, want_nrm, atol=1e-12)


@pytest.mark.parametrize("method", ["dqs", "cor"])
@pytest.mark.parametrize("stretched", [False, True])
def test_a_zero_normal_stays_zero_and_the_others_are_unit(method, stretched):
    mats = shared_rotation_mats()
    if not stretched:
        mats[..., :3, :3] = ROT.as_matrix()[:, None]
    n = N.copy()
    n[1] = 0.0
    if method == "dqs":
        _, nrm = deformers.dqs(P, JOINTS, WEIGHTS, mats, normals=n)
    else:
        _, nrm = deformers.cor(P, JOINTS, WEIGHTS, mats, P, np.ones(3, bool), normals=n)
    assert np.all(np.isfinite(nrm))
    assert np.array_equal(nrm[:, 1], np.zeros((2, 3)))
    assert np.allclose(np.linalg.norm(nrm[:, [0, 2]], axis=-1), 1.0, atol=1e-12)


# det(1e200 R) overflows to inf: it only shows that the matrix is not a rotation.
@pytest.mark.filterwarnings("ignore:overflow encountered in det:RuntimeWarning")
@pytest.mark.parametrize("method", ["dqs", "cor"])
@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_normals_under_extreme_uniform_scales_come_out_unit(method, scale):
    # M = scale R: the stretch is scale I, so a normal becomes n / scale before it is
    # renormalised; squaring 1e200 overflows to inf and 1e-200 underflows to 0, so a plain
    # norm would turn the first into zero and leave the second unnormalised.
    mats = np.tile(np.eye(4), (2, 3, 1, 1))
    mats[..., :3, :3] = scale * ROT.as_matrix()[:, None]
    if method == "dqs":
        _, nrm = deformers.dqs(P, JOINTS, WEIGHTS, mats, normals=N)
    else:
        _, nrm = deformers.cor(P, JOINTS, WEIGHTS, mats, P, np.ones(3, bool), normals=N)
    want = np.stack([ROT[f].apply(N) for f in range(2)])  # N's rows are unit
    assert np.allclose(nrm, want, atol=1e-12)


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_dqs_renormalises_very_short_and_very_long_rest_normals(scale):
    mats = np.tile(np.eye(4), (2, 3, 1, 1))
    mats[..., :3, :3] = ROT.as_matrix()[:, None]
    _, nrm = deformers.dqs(P, JOINTS, WEIGHTS, mats, normals=N * scale)
    want = np.stack([ROT[f].apply(N) for f in range(2)])
    assert np.allclose(nrm, want, atol=1e-12)


def test_a_cached_float32_value_comes_back_as_float64():
    m = cylinder(rings=3, segments=5).meshes[0]
    v = m.positions.shape[0]
    key = deformers.cor_cache_key(m, 0.1)
    stored = np.column_stack([np.full((v, 3), 0.5), np.arange(v) % 2]).astype(np.float32)
    cache = {key: stored}
    centers, valid = deformers.mesh_cor_centers(m, 0.1, cache)
    assert centers.dtype == np.float64 and centers.shape == (v, 3)
    assert np.array_equal(centers, np.full((v, 3), 0.5))
    assert np.array_equal(valid, np.arange(v) % 2 == 1)


def test_dqs_renormalises_each_normal_on_its_own_scale():
    # Lengths 1, 1e-200 and 1e200 in one call, the first pointing into the negative octant,
    # the others with zero components; frame 0 does not move, frame 1 turns.
    unit = np.array([[-0.48, -0.6, -0.64], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    mats = np.tile(np.eye(4), (2, 3, 1, 1))
    mats[1, :, :3, :3] = ROT[1].as_matrix()
    _, nrm = deformers.dqs(P, JOINTS, WEIGHTS, mats, normals=unit * [[1.0], [1e-200], [1e200]])
    want = np.stack([unit, ROT[1].apply(unit)])
    assert np.allclose(nrm, want, atol=1e-12)


def test_check_method_accepts_any_case_and_spaces_and_names_the_choices():
    assert deformers.check_method("  DqS ") == "dqs"
    assert [deformers.check_method(m) for m in ("lbs", "dqs", "cor")] == ["lbs", "dqs", "cor"]
    with pytest.raises(Skin2GltfError) as e:
        deformers.check_method("lbx")
    assert str(e.value) == "--method: 'lbx' is not one of lbs, dqs, cor"


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_bad_skinning_input_is_refused_with_its_reason(method):
    def run(joints, weights, mats):
        if method == "dqs":
            return deformers.dqs(P[:1], joints, weights, mats)
        return deformers.cor(P[:1], joints, weights, mats, P[:1], [True])

    three = np.tile(np.eye(4), (1, 3, 1, 1))
    for mats, shape in ((np.eye(4), "(4, 4)"), (np.zeros((1, 3, 4, 3)), "(1, 3, 4, 3)"),
                        (np.zeros((1, 3, 3, 4)), "(1, 3, 3, 4)")):
        with pytest.raises(Skin2GltfError) as e:
            run([[0]], [[1.0]], mats)
        assert str(e.value) == f"skinning matrices must be (F, J, 4, 4), not {shape}"
    with pytest.raises(Skin2GltfError) as e:
        run([[0, 1]], [[1.0]], three)
    assert str(e.value) == "joints and weights differ in shape"
    for bad in (3, -1):
        with pytest.raises(Skin2GltfError) as e:
            run([[0, bad]], [[0.5, 0.5]], three)
        assert str(e.value) == "a joint index is out of range 0..2"
    # The first and the last joint are in range: joint 2 alone moves the point by its matrix.
    three[0, 2, :3, 3] = [1.0, 2.0, 3.0]
    assert np.allclose(run([[0, 2]], [[0.0, 1.0]], three), P[:1] + [1.0, 2.0, 3.0])


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_joints_and_weights_of_other_numeric_types(method):
    # Joint indices read as floats (np.loadtxt gives floats) and weights given as a boolean
    # mask (one joint each) are taken as int64 indices and float64 weights.
    mats = np.tile(np.eye(4), (2, 3, 1, 1))
    for j in range(3):
        mats[:, j, :3, :3] = ROT.as_matrix()
        mats[:, j, :3, 3] = SHIFT[:, j]
    joints = np.array([[0.0, 2.0], [1.0, 0.0], [2.0, 1.0]])
    weights = np.array([[False, True], [True, False], [True, False]])
    if method == "dqs":
        out = deformers.dqs(P, joints, weights, mats)
    else:
        out = deformers.cor(P, joints, weights, mats, P + 1.0, np.ones(3, bool))
    bone = [2, 1, 2]
    want = np.stack([ROT[f].apply(P) + SHIFT[f, bone] for f in range(2)])
    assert np.allclose(out, want, atol=1e-12)


@pytest.mark.skipif(np.finfo(np.longdouble).nmant <= 52, reason="long double is float64 here")
def test_long_double_positions_are_rounded_to_float64_on_input():
    # 1 + 2^-53 + 2^-60 rounds to the float64 1 + 2^-52; CoR at rest about c = 0.75 gives
    # (p - c) + c, which is that float64 exactly (1 + 2^-52 - 0.75 = 0.25 + 2^-52 is exact),
    # while subtracting before rounding would give 0.25 + 2^-53, and + 0.75 rounds to 1.
    one = np.longdouble(1)
    p = np.full((1, 3), one + one / 2**53 + one / 2**60, dtype=np.longdouble)
    out = deformers.cor(p, [[0, 1]], [[0.5, 0.5]], np.tile(np.eye(4), (1, 2, 1, 1)),
                        np.full((1, 3), 0.75), [True])
    assert out.dtype == np.float64
    assert np.array_equal(out, np.full((1, 1, 3), 1.0 + 2.0**-52))
