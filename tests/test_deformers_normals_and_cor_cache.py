"""skin2gltf.deformers at its edges: stretched normals, zero and extreme normals,
the CoR cache's value types. Expected values are closed forms written here."""

import hashlib
from collections import OrderedDict

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf import deformers, evaluate
from skin2gltf.deformers import Deformer
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.rig import Mesh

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


def test_rigid_parts_of_integer_matrices_are_float64():
    m = np.tile(np.eye(4, dtype=np.int64), (1, 2, 1, 1))
    m[0, 1, :3, 3] = [1, 2, 3]
    q, t, s = deformers.rigid_parts(m)
    assert q.dtype == t.dtype == np.float64 and s is None
    assert np.array_equal(t, [[[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]])
    assert np.array_equal(q, np.tile([0.0, 0.0, 0.0, 1.0], (1, 2, 1)))
    m[0, 0, :3, :3] *= 2  # not rigid: the stretch of joint 0 is 2 I
    q, t, s = deformers.rigid_parts(m)
    assert t.dtype == np.float64 and np.allclose(s, [2 * np.eye(3), np.eye(3)], atol=1e-12)


@pytest.mark.parametrize("shape", [(0, 3, 4, 4), (2, 0, 4, 4)])
def test_rigid_parts_of_no_matrices(shape):
    q, t, s = deformers.rigid_parts(np.zeros(shape))
    assert q.shape == shape[:2] + (4,) and t.shape == shape[:2] + (3,) and s is None


def test_no_frames_give_no_positions():
    mats = np.zeros((0, 3, 4, 4))
    assert deformers.dqs(P, JOINTS, WEIGHTS, mats).shape == (0, 3, 3)
    out = deformers.cor(P, JOINTS, WEIGHTS, mats, P, np.ones(3, bool))
    assert out.shape == (0, 3, 3)


def test_a_pure_mirror_is_not_taken_for_a_rotation():
    # diag(-1, 1, 1) R is orthogonal (A^T A = I) but det -1: the reflection goes into S.
    r = ROT[0].as_matrix()
    m = np.eye(4)
    m[:3, :3] = np.diag([-1.0, 1.0, 1.0]) @ r
    m[:3, 3] = [0.5, -1.0, 2.0]
    q, t, s = deformers.rigid_parts(m[None, None])
    assert s is not None and np.isclose(np.linalg.det(s[0, 0]), -1.0)
    assert np.allclose(Rotation.from_quat(q[0, 0]).as_matrix() @ s[0, 0], m[:3, :3], atol=1e-12)
    # One influence gets exactly M p, DQS and CoR alike.
    want = P @ m[:3, :3].T + m[:3, 3]
    assert np.allclose(deformers.dqs(P, np.zeros((3, 1), int), np.ones((3, 1)), m[None, None]),
                       want[None], atol=1e-12)
    out = deformers.cor(P, np.zeros((3, 1), int), np.ones((3, 1)), m[None, None], P + 1.0,
                        np.ones(3, bool))
    assert np.allclose(out, want[None], atol=1e-12)


def test_rigid_tolerance_is_inclusive():
    # A shear by e: A^T A - I has e off the diagonal (exactly) and e^2 on it, det A = 1.
    m = np.eye(4)
    m[0, 1] = deformers.RIGID_TOLERANCE
    assert deformers.rigid_parts(m[None, None])[2] is None
    m[0, 1] = np.nextafter(deformers.RIGID_TOLERANCE, 1.0)
    q, t, s = deformers.rigid_parts(m[None, None])
    assert s is not None and np.allclose(Rotation.from_quat(q[0, 0]).as_matrix() @ s[0, 0],
                                         m[:3, :3], atol=1e-15)


def three_turns_about_z():
    """(1, 3, 4, 4) turns by 0, 200 and 100 degrees about z, and joints/weights for one vertex
    with the lightest influence first: the three quaternions are not in one hemisphere."""
    mats = np.tile(np.eye(4), (1, 3, 1, 1))
    angles = np.radians([0.0, 200.0, 100.0])
    mats[0, :, :3, :3] = Rotation.from_rotvec(np.outer(angles, [0, 0, 1])).as_matrix()
    return mats, np.array([[0, 1, 2]]), np.array([[0.2, 0.5, 0.3]])


def blend_towards_the_heaviest(mats, weights):
    """Hemisphere-aligned to the heaviest joint, normalised blend, by scipy quaternions."""
    q = Rotation.from_matrix(mats[0, :, :3, :3]).as_quat()
    heavy = q[int(np.argmax(weights[0]))]
    b = sum(w * (1.0 if qi @ heavy >= 0 else -1.0) * qi
            for w, qi in zip(weights[0], q, strict=True))
    return Rotation.from_quat(b / np.linalg.norm(b))


def test_the_heaviest_joint_not_the_first_slot_sets_the_hemisphere():
    mats, joints, weights = three_turns_about_z()
    want = blend_towards_the_heaviest(mats, weights)
    p = np.array([[1.0, 0.5, 0.25]])
    assert np.allclose(deformers.dqs(p, joints, weights, mats)[0], want.apply(p), atol=1e-12)
    q = Rotation.from_matrix(mats[0, :, :3, :3]).as_quat()
    got = deformers.blended_rotations(joints, weights, q[None])[0, 0]
    assert np.isclose(abs(got @ want.as_quat()), 1.0, atol=1e-12)


def test_no_influences_at_all():
    # K = 0: every vertex has no weight, and goes where LBS puts it, the origin (this raised
    # IndexError: there was no heaviest slot to take the hemisphere from).
    mats = shared_rotation_mats()
    none_j, none_w = np.zeros((3, 0), int), np.zeros((3, 0))
    assert np.array_equal(deformers.dqs(P, none_j, none_w, mats), np.zeros((2, 3, 3)))
    out = deformers.cor(P, none_j, none_w, mats, P, np.zeros(3, bool))
    assert np.array_equal(out, np.zeros((2, 3, 3)))
    q = deformers.rigid_parts(mats)[0]
    assert np.array_equal(deformers.blended_rotations(none_j, none_w, q),
                          np.tile([0.0, 0.0, 0.0, 1.0], (2, 3, 1)))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_quaternion_orthogonal_to_the_pivot_keeps_its_sign(sign):
    # Identity (heaviest) and a half turn about x: their dot product is exactly 0, so the
    # half turn is blended as given, turning about +x or -x.
    q = np.array([[[0.0, 0.0, 0.0, 1.0], [sign, 0.0, 0.0, 0.0]]])
    got = deformers.blended_rotations([[0, 1]], [[0.6, 0.4]], q)
    want = np.array([0.4 * sign, 0.0, 0.0, 0.6]) / np.hypot(0.4, 0.6)
    assert np.allclose(got, want[None, None], atol=1e-15)


# --------------------------------------------------------------------------- CoR cache


def tiny_mesh(shift: float = 0.0) -> Mesh:
    """Two triangles, three joints, the middle vertices shared by two joints."""
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float64)
    p[:, 2] += shift
    joints = np.array([[0, 1], [0, 1], [1, 2], [1, 2]])
    weights = np.array([[1.0, 0.0], [0.5, 0.5], [0.25, 0.75], [0.0, 1.0]])
    return Mesh("tiny", p, [[0, 1, 2], [1, 3, 2]], joints, weights)


def test_cache_key_defaults_and_parameters():
    m = tiny_mesh()
    key = deformers.cor_cache_key(m)
    assert key == deformers.cor_cache_key(m, 0.1, 0.1, 4)
    others = [deformers.cor_cache_key(m, *args)
              for args in ((0.2, 0.1, 4), (0.1, 0.2, 4), (0.1, 0.1, 3))]
    assert len({key, *others}) == 4


def test_cache_key_follows_the_values_not_their_types():
    m = tiny_mesh()
    key = deformers.cor_cache_key(m)
    other = tiny_mesh()  # the same values held as other types (assigned after construction)
    other.positions = m.positions.astype(">f4")
    other.faces = m.faces.astype(np.int32)
    other.joints = m.joints.astype(np.uint8)
    other.weights = m.weights.astype(np.float32)  # 0.25, 0.5, 0.75: exact in float32
    assert deformers.cor_cache_key(other) == key
    for name in ("positions", "weights"):
        nudged = tiny_mesh()
        a = getattr(nudged, name)
        a[1, 1] = np.nextafter(a[1, 1], 2.0)  # the last bit of one value
        assert deformers.cor_cache_key(nudged) != key, name


def test_cache_key_is_the_documented_digest():
    # The key names stored centres (on disk too): its recipe, written out independently.
    m = tiny_mesh()
    h = hashlib.sha256(deformers.COR_VERSION.encode())
    for a, dt in ((m.positions, "<f8"), (m.faces, "<i8"), (m.joints, "<i8"), (m.weights, "<f8")):
        h.update(str(a.shape).encode())
        h.update(np.asarray(a, dtype=dt).tobytes())
    h.update(b"(0.25, 0.5, 3)")
    assert deformers.cor_cache_key(m, 0.25, 0.5, 3) == h.hexdigest()


def test_cache_key_tells_shapes_apart():
    # Both meshes are 18 zeros of 8 bytes (positions, faces, joints, weights: 9+3+3+3 and
    # 6+0+6+6): only the shapes differ.
    a = Mesh("a", np.zeros((3, 3)), [[0, 0, 0]], np.zeros((3, 1), int), np.zeros((3, 1)))
    b = Mesh("b", np.zeros((2, 3)), np.zeros((0, 3), int), np.zeros((2, 3), int),
             np.zeros((2, 3)))
    assert deformers.cor_cache_key(a) != deformers.cor_cache_key(b)


def test_mesh_cor_centers_stores_under_the_key_of_its_parameters():
    m = tiny_mesh()
    cache: dict = {}
    deformers.mesh_cor_centers(m, cache=cache)
    assert list(cache) == [deformers.cor_cache_key(m, 0.1, 0.1, 4)]
    cache = {}
    deformers.mesh_cor_centers(m, 0.3, cache, weight_epsilon=0.2, max_subdivision=2)
    assert list(cache) == [deformers.cor_cache_key(m, 0.3, 0.2, 2)]
    assert cache[list(cache)[0]].dtype == np.float64


def test_a_stored_validity_of_one_half_is_not_valid():
    m = tiny_mesh()
    stored = np.column_stack([m.positions, [0.5, 0.51, 1.0, 0.0]])
    cache = {deformers.cor_cache_key(m): stored}
    _, valid = deformers.mesh_cor_centers(m, cache=cache)
    assert valid.tolist() == [False, True, True, False]


def test_mesh_cor_centers_passes_its_parameters_to_the_formula():
    # weight_epsilon 0.5 with max_subdivision 1: no subdivision, so the paper's formula on
    # the triangles themselves (test_deformers.brute_force_centers) is the answer.
    from helpers.reference import brute_force_centers
    from helpers.rigs import random_weights

    rig = cylinder(segments=5, rings=3)
    p = rig.meshes[0].positions
    faces = rig.meshes[0].faces
    joints, w = random_weights(p.shape[0], 4, 3, 21)
    w[::2] = [1.0, 0.0, 0.0]  # one-hot neighbours on different joints: edges of sqrt(2)
    m = Mesh("m", p, faces, joints, w)
    got_c, got_v = deformers.mesh_cor_centers(m, 0.2, {}, weight_epsilon=0.5, max_subdivision=1)
    ref_c, ref_v = brute_force_centers(p, faces, joints, w, 0.2)
    assert np.array_equal(got_v, ref_v)
    assert np.allclose(got_c, ref_c, atol=1e-12)


def test_the_memory_keeps_the_last_eight_results_least_recently_used_out(monkeypatch):
    monkeypatch.setattr(deformers, "_MEMORY", OrderedDict())
    meshes = [tiny_mesh(float(k)) for k in range(9)]
    keys = [deformers.cor_cache_key(m) for m in meshes]
    first = [deformers.mesh_cor_centers(m) for m in meshes[:8]]
    assert list(deformers._MEMORY) == keys[:8]
    again = deformers.mesh_cor_centers(meshes[0])  # a hit: now the most recently used
    assert np.array_equal(again[0], first[0][0]) and np.array_equal(again[1], first[0][1])
    deformers.mesh_cor_centers(meshes[8])
    assert list(deformers._MEMORY) == keys[2:8] + [keys[0], keys[8]]
    # The centres of the tiny mesh: vertex 1 (joints 0, 1) and 2 (joints 1, 2) have one.
    assert first[3][1].tolist() == [False, True, True, False]


# --------------------------------------------------------------------------- blocks, rows


def test_many_blocks_give_what_one_gives(monkeypatch):
    # BLOCK_ENTRIES 1: blocks of 64 vertices (the least), so 150 vertices take three.
    monkeypatch.setattr(deformers, "BLOCK_ENTRIES", 1)
    v = 150
    rng = np.random.default_rng(5)
    p = rng.normal(size=(v, 3))
    joints = np.tile([0, 1], (v, 1))
    weights = np.column_stack([np.ones(v), np.zeros(v)])
    weights[::3] = [0.0, 1.0]
    mats = np.tile(np.eye(4), (2, 2, 1, 1))
    mats[:, 1, :3, :3] = ROT.as_matrix()
    mats[:, 1, :3, 3] = SHIFT[:, 0]
    bone = np.where(weights[:, 1] == 1.0, 1, 0)
    want = np.stack([np.where(bone[:, None] == 1, ROT[f].apply(p) + SHIFT[f, 0], p)
                     for f in range(2)])
    assert np.allclose(deformers.dqs(p, joints, weights, mats), want, atol=1e-12)
    out = deformers.cor(p, joints, weights, mats, p + 1.0, np.ones(v, bool))
    assert np.allclose(out, want, atol=1e-12)
    q = deformers.rigid_parts(mats)[0]
    got = deformers.blended_rotations(joints, weights, q)
    want_q = np.where(bone[None, :, None] == 1, q[:, None, 1], [0.0, 0.0, 0.0, 1.0])
    assert np.allclose(np.abs(np.sum(got * want_q, axis=-1)), 1.0, atol=1e-12)


@pytest.mark.filterwarnings("error")  # and without dividing 0 by 0 on the way
def test_blended_rotation_of_all_zero_weights_is_the_identity():
    q = Rotation.from_rotvec([[0.3, 0.0, 0.0], [0.0, 0.0, 1.0]]).as_quat()[None]
    got = deformers.blended_rotations([[0, 1], [0, 1]], [[0.0, 0.0], [0.5, 0.5]], q)
    assert np.array_equal(got[0, 0], [0.0, 0.0, 0.0, 1.0])
    b = q[0, 0] + q[0, 1]
    assert np.allclose(got[0, 1], b / np.linalg.norm(b), atol=1e-15)


def test_padded_rows_pads_with_column_minus_one_and_weight_zero():
    from scipy import sparse

    m = sparse.csr_matrix(np.array([[0.0, 0.5, 0.5], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    cols, vals = deformers.padded_rows(m)
    assert cols.dtype == np.int64
    assert cols.tolist() == [[1, 2], [0, -1], [-1, -1]]
    assert vals.tolist() == [[0.5, 0.5], [1.0, 0.0], [0.0, 0.0]]
    cols, vals = deformers.padded_rows(sparse.csr_matrix((0, 3)))
    assert cols.shape == vals.shape == (0, 0)


def test_blended_rotations_of_float_joints_boolean_weights_and_long_double_quaternions():
    q = Rotation.from_rotvec([[0.3, 0.0, 0.0], [0.0, 0.0, 1.0]]).as_quat()[None]
    got = deformers.blended_rotations(np.array([[0.0, 1.0]]), np.array([[False, True]]), q)
    assert np.allclose(got[0, 0], q[0, 1], atol=1e-15)
    # One influence of weight 1: the quaternion normalised, after rounding it to float64.
    rng = np.random.default_rng(8)
    q_ld = rng.normal(size=(1, 200, 4)).astype(np.longdouble) * (1 + np.longdouble(2.0**-60))
    q64 = q_ld.astype(np.float64)
    got = deformers.blended_rotations(np.arange(200)[:, None], np.ones((200, 1)), q_ld)
    assert np.array_equal(got, q64 / np.linalg.norm(q64, axis=-1, keepdims=True))


# --------------------------------------------------------------------------- CoR inputs


def test_cor_takes_validity_and_normals_of_other_types():
    # valid as 0/1 integers (vertex 1 by LBS, which for a shared rotation is the same motion),
    # normals as float16 (the axes, exact), under stretched matrices.
    mats = shared_rotation_mats()
    axes = np.eye(3)
    pos, nrm = deformers.cor(P, JOINTS, WEIGHTS, mats, P + 0.5, np.array([1, 0, 1]),
                             normals=axes.astype(np.float16))
    want_pos, _ = expected_shared_rotation()
    assert np.allclose(pos, want_pos, atol=1e-12)
    for f in range(2):
        for v in (0, 2):  # the CoR vertices: R S_b^-1 n, normalised
            sb = sum(WEIGHTS[v, k] * STRETCH[JOINTS[v, k]] for k in range(2))
            n = ROT[f].as_matrix() @ np.linalg.solve(sb, axes[v])
            assert np.allclose(nrm[f, v], n / np.linalg.norm(n), atol=1e-12)


def test_weight_matrix_drops_negative_weights():
    m = deformers.weight_matrix([[0, 1], [1, 2]], [[1.5, -0.5], [0.25, 0.75]])
    assert np.array_equal(m.toarray(), [[1.5, 0.0, 0.0], [0.0, 0.25, 0.75]])
    assert m.nnz == 3


def test_cor_centers_of_float_faces_and_of_smooth_weights_with_subdivision_allowed():
    # Neighbouring weights differ by less than weight_epsilon: no triangle is subdivided, even
    # with max_subdivision 4, so the paper's formula on the triangles is the answer.
    from helpers.reference import brute_force_centers

    rig = cylinder(segments=5, rings=3)
    p, faces = rig.meshes[0].positions, rig.meshes[0].faces
    rng = np.random.default_rng(4)
    w1 = rng.uniform(0.4, 0.6, size=p.shape[0])
    joints, w = np.tile([0, 1], (p.shape[0], 1)), np.column_stack([w1, 1.0 - w1])
    got_c, got_v = deformers.cor_centers(p, faces.astype(np.float64), joints, w, sigma=0.2,
                                         weight_epsilon=0.5, max_subdivision=4)
    ref_c, ref_v = brute_force_centers(p, faces, joints, w, 0.2)
    assert np.array_equal(got_v, ref_v) and got_v.all()
    assert np.allclose(got_c, ref_c, atol=1e-12)


def test_deform_and_pose_use_the_given_cache_and_sigma():
    from skin2gltf import skinning

    rig = cylinder(rings=3, segments=5)
    s = skinning.skinning_matrices(rig, skinning.world_matrices(rig.skeleton, None, [0.0]))
    cache: dict = {}
    Deformer("cor", cache, sigma=0.3).deform(rig, s)
    assert list(cache) == [deformers.cor_cache_key(rig.meshes[0], 0.3)]
    cache = {}
    evaluate.pose(rig, rig.animations[0], [0.0], Deformer("cor", cache))
    assert list(cache) == [deformers.cor_cache_key(rig.meshes[0], 0.1)]


@pytest.mark.parametrize("method", ["lbs", "dqs", "cor"])
def test_deform_a_morphed_mesh_at_its_rest_weights_with_normals(method):
    from dataclasses import replace

    rig = cylinder(rings=3, segments=5)
    m = rig.meshes[0]
    v = m.positions.shape[0]
    normals = np.tile([1.0, 0.0, 0.0], (v, 1))
    turned = np.tile([-1.0, 1.0, 0.0], (v, 1))  # x + delta = (0, 1, 0)
    mesh = replace(m, normals=normals, targets=[{"POSITION": np.tile([0.0, 0.0, 1.0], (v, 1)),
                                                 "NORMAL": turned}], morph_weights=[1.0])
    rig = replace(rig, meshes=[mesh])
    s = np.tile(np.eye(4), (2, len(rig.skins[0].joints), 1, 1))
    (pos, nrm), = Deformer(method).deform(rig, s, normals=True)
    assert np.allclose(pos, (m.positions + [0.0, 0.0, 1.0])[None].repeat(2, 0), atol=1e-12)
    assert np.allclose(nrm, np.tile([0.0, 1.0, 0.0], (2, v, 1)), atol=1e-12)


@pytest.mark.parametrize("faces", [[[0, 1, 2]], np.zeros((0, 3), dtype=np.int64)])
def test_cor_centres_of_rigid_weights_are_the_vertices_with_a_boolean_mask(faces):
    """No vertex has two joints (on a triangle, or with no surface at all): no vertex has a
    centre, the mask is boolean (it indexes arrays) and the centres are the vertices."""
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    c, ok = deformers.cor_centers(p, faces, [[0], [1], [1]], [[1.0], [1.0], [1.0]])
    assert ok.dtype == np.bool_ and ok.tolist() == [False] * 3
    assert c.tolist() == p.tolist() and c is not p


def test_cor_centres_without_a_surface_are_the_vertices():
    """Two joints a vertex but no triangle to integrate over: no centre anywhere."""
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    c, ok = deformers.cor_centers(p, np.zeros((0, 3), dtype=np.int64), [[0, 1], [0, 1]],
                                  [[0.5, 0.5], [0.25, 0.75]])
    assert ok.dtype == np.bool_ and ok.tolist() == [False, False]
    assert c.tolist() == p.tolist()


@pytest.mark.parametrize("method", ["lbs", "dqs", "cor"])
def test_a_morphed_mesh_over_more_frames_than_joints_keeps_the_rest_centres(method):
    """Four frames of random rigid joints, three joints, a target that shifts and stretches
    the cylinder, at its rest weight 0.7: the mesh is morphed first (written out here), then
    skinned as the references skin it; CoR's centres are those of the rest mesh, by the
    paper's formula at sigma 0.3 (the morphed mesh's centres, or sigma 0.1, move them)."""
    from dataclasses import replace

    from helpers import reference
    from helpers.reference import subdivided_centers
    from helpers.rigs import random_rigid

    rig = cylinder(rings=5, segments=5)
    m = rig.meshes[0]
    bulge = [0.3, 0.0, 0.0] + 0.1 * m.positions**2 * [0.0, 1.0, 0.0]
    mesh = replace(m, targets=[{"POSITION": bulge}], morph_weights=[0.7])
    rig = replace(rig, meshes=[mesh])
    joints = len(rig.skins[0].joints)
    mats = random_rigid(4 * joints, 21).reshape(4, joints, 4, 4)
    got, = Deformer(method, sigma=0.3).deform(rig, mats)
    p = m.positions + 0.7 * bulge
    if method == "lbs":
        want = reference.lbs(p, m.joints, m.weights, mats)
    elif method == "dqs":
        want = reference.dqs(p, m.joints, m.weights, mats)
    else:
        centres = subdivided_centers(m.positions, m.faces, m.joints, m.weights, 0.3, 0.1, 4)
        want = reference.cor(p, m.joints, m.weights, mats, *centres)
    assert got.shape == (4, p.shape[0], 3)
    assert np.allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("method", ["lbs", "dqs", "cor"])
def test_normals_asked_of_a_morphed_mesh_without_normals_are_none(method):
    """As for an unmorphed mesh: ``(positions, None)``, the positions morphed (by 1 in z)."""
    from dataclasses import replace

    m = cylinder(rings=3, segments=5).meshes[0]
    v = m.positions.shape[0]
    mesh = replace(m, normals=None, targets=[{"POSITION": np.tile([0.0, 0.0, 1.0], (v, 1))}],
                   morph_weights=[1.0])
    s = np.tile(np.eye(4), (2, 3, 1, 1))
    got = Deformer(method).mesh(mesh, s, normals=True, morph=np.ones((2, 1)))
    assert isinstance(got, tuple) and got[1] is None
    assert np.allclose(got[0], (m.positions + [0.0, 0.0, 1.0])[None].repeat(2, 0), atol=1e-12)
