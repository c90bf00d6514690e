"""DQS and CoR skinning against independent math, LBS and the cylinder targets."""

import numpy as np
import pytest
from helpers import bend as closed
from helpers import reference
from helpers.reference import (
    brute_force_centers,
    subdivided_centers,
)
from helpers.rigs import random_rigid, random_weights, rigid
from scipy.spatial.transform import Rotation

from skin2gltf import deformers, evaluate, skinning, transforms
from skin2gltf.deformers import Deformer
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.monster import monster
from skin2gltf.quality import quality_report


def qmul(a, b):
    """Hamilton product written from the matrix form, independent of skin2gltf.quat."""
    x, y, z, w = a
    left = np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])
    return left @ np.asarray(b)


# --------------------------------------------------------------------------- DQS


def test_dqs_single_influence_is_the_rigid_transform():
    f, j, v = 3, 5, 40
    rng = np.random.default_rng(1)
    mats = random_rigid(f * j, 2).reshape(f, j, 4, 4)
    p = rng.normal(size=(v, 3))
    n = rng.normal(size=(v, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    joints = rng.integers(0, j, size=(v, 1))
    out, nout = deformers.dqs(p, joints, np.ones((v, 1)), mats, normals=n)
    for fi in range(f):
        for i in range(v):
            m = mats[fi, joints[i, 0]]
            rot = Rotation.from_matrix(m[:3, :3])
            assert np.allclose(out[fi, i], rot.apply(p[i]) + m[:3, 3], atol=1e-12)
            assert np.allclose(nout[fi, i], rot.apply(n[i]), atol=1e-12)


def test_dqs_against_an_independent_dual_quaternion_blend():
    # Two joints, arbitrary weights: blend (q, 0.5 t q) with scipy's quaternions and an
    # independently written product, then rebuild the rigid motion.
    f, v = 4, 30
    rng = np.random.default_rng(3)
    mats = random_rigid(2 * f, 4).reshape(f, 2, 4, 4)
    p = rng.normal(size=(v, 3))
    w1 = rng.random(v)
    joints = np.tile([0, 1], (v, 1))
    weights = np.column_stack([1 - w1, w1])
    out = deformers.dqs(p, joints, weights, mats)
    for fi in range(f):
        q = [Rotation.from_matrix(mats[fi, k, :3, :3]).as_quat() for k in range(2)]
        d = [0.5 * qmul(np.append(mats[fi, k, :3, 3], 0.0), q[k]) for k in range(2)]
        for i in range(v):
            heavy = int(np.argmax(weights[i]))
            sgn = [1.0 if np.dot(q[k], q[heavy]) >= 0 else -1.0 for k in range(2)]
            b0 = sum(weights[i, k] * sgn[k] * q[k] for k in range(2))
            be = sum(weights[i, k] * sgn[k] * d[k] for k in range(2))
            nrm = np.linalg.norm(b0)
            b0, be = b0 / nrm, be / nrm
            conj = b0 * [-1, -1, -1, 1]
            t = 2.0 * qmul(be, conj)[:3]
            ref = Rotation.from_quat(b0).apply(p[i]) + t
            assert np.allclose(out[fi, i], ref, atol=1e-12)


def test_dqs_two_rotations_about_one_axis_blend_the_angle():
    # Joint 1 turns by theta about an axis through c; DQS turns a 50/50 vertex by theta/2
    # about the same axis (nlerp of two quaternions about one axis halves the angle exactly).
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    c = np.array([1.0, 2.0, -0.5])
    theta = 2.4
    r = Rotation.from_rotvec(theta * axis)
    m1 = rigid(r, c - r.apply(c))
    mats = np.stack([np.eye(4), m1])[None]
    p = np.array([[0.2, 0.1, 0.7], [3.0, -1.0, 2.0]])
    out = deformers.dqs(p, np.tile([0, 1], (2, 1)), np.full((2, 2), 0.5), mats)
    half = Rotation.from_rotvec(0.5 * theta * axis)
    assert np.allclose(out[0], half.apply(p - c) + c, atol=1e-12)


def test_dqs_takes_the_short_way_between_opposite_hemispheres():
    # +170 and -170 degrees about z: the short blend is 180 degrees, not the identity.
    a = rigid(Rotation.from_euler("z", 170, degrees=True), [0, 0, 0])
    b = rigid(Rotation.from_euler("z", -170, degrees=True), [0, 0, 0])
    out = deformers.dqs([[1.0, 0.0, 0.0]], [[0, 1]], [[0.5, 0.5]], np.stack([a, b])[None])
    assert np.allclose(out[0, 0], [-1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("scaled", [False, True])
def test_common_motion_is_that_motion_for_every_method(scaled):
    f, j, v = 3, 6, 50
    rng = np.random.default_rng(5)
    common = random_rigid(f, 6)
    if scaled:
        common = common @ transforms.matrix_from_trs([0, 0, 0], [0, 0, 0, 1], [1.5, 0.7, 1.2])
    mats = np.repeat(common[:, None], j, axis=1)
    p = rng.normal(size=(v, 3))
    joints, w = random_weights(v, j, 3, 7)
    # Every joint moves alike, so every method must give M p (plain numpy, not our LBS).
    want = np.einsum("fij,vj->fvi", common[:, :3, :3], p) + common[:, None, :3, 3]
    assert np.allclose(skinning.linear_blend(p, joints, w, mats), want, atol=1e-11)
    assert np.allclose(deformers.dqs(p, joints, w, mats), want, atol=1e-11)
    centers = rng.normal(size=(v, 3))
    valid = rng.random(v) < 0.7
    assert np.allclose(deformers.cor(p, joints, w, mats, centers, valid), want, atol=1e-11)


def test_scaled_single_influence_is_exact_for_dqs_and_cor():
    f, j, v = 2, 3, 20
    rng = np.random.default_rng(8)
    sc = transforms.matrix_from_trs([0.1, 0, 0], Rotation.random(random_state=1).as_quat(),
                                    [2.0, 0.5, 1.0])
    mats = random_rigid(f * j, 9).reshape(f, j, 4, 4) @ sc
    p = rng.normal(size=(v, 3))
    joints = rng.integers(0, j, size=(v, 1))
    m = mats[:, joints[:, 0]]  # (f, v, 4, 4): each vertex's one matrix
    ref = np.einsum("fvij,vj->fvi", m[..., :3, :3], p) + m[..., :3, 3]
    assert np.allclose(deformers.dqs(p, joints, np.ones((v, 1)), mats), ref, atol=1e-11)
    got = deformers.cor(p, joints, np.ones((v, 1)), mats, rng.normal(size=(v, 3)),
                        np.ones(v, bool))
    assert np.allclose(got, ref, atol=1e-11)


def test_rigid_parts_polar_decomposition_and_mirror():
    m = random_rigid(4, 10) @ transforms.matrix_from_trs([0, 0, 0], [0, 0, 0, 1], [-1, 2, 3])
    q, t, s = deformers.rigid_parts(m[None])
    assert s is not None
    r = Rotation.from_quat(q[0]).as_matrix()
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r @ s[0], m[:, :3, :3], atol=1e-12)
    assert np.allclose(s, np.swapaxes(s, -1, -2))
    assert np.allclose(t[0], m[:, :3, 3])
    q2, _, s2 = deformers.rigid_parts(random_rigid(3, 11)[None])
    assert s2 is None and np.allclose(np.linalg.norm(q2, axis=-1), 1)


# --------------------------------------------------------------------------- CoR


def test_cor_single_influence_is_the_rigid_transform_whatever_the_centre():
    f, j, v = 3, 4, 30
    rng = np.random.default_rng(12)
    mats = random_rigid(f * j, 13).reshape(f, j, 4, 4)
    p = rng.normal(size=(v, 3))
    joints = rng.integers(0, j, size=(v, 1))
    # Each vertex's one joint, applied with scipy (not the LBS that CoR calls).
    ref = np.stack([[Rotation.from_matrix(mats[fi, joints[i, 0], :3, :3]).apply(p[i])
                     + mats[fi, joints[i, 0], :3, 3] for i in range(v)] for fi in range(f)])
    for valid in (np.ones(v, bool), np.zeros(v, bool)):
        got = deformers.cor(p, joints, np.ones((v, 1)), mats, rng.normal(size=(v, 3)), valid)
        assert np.allclose(got, ref, atol=1e-12)


def test_cor_centers_match_the_formula_on_a_random_mesh():
    rng = np.random.default_rng(14)
    rig = cylinder(segments=7, rings=6, caps=True)
    m = rig.meshes[0]
    v = m.positions.shape[0]
    p = m.positions + 0.05 * rng.normal(size=(v, 3))
    joints, w = random_weights(v, 5, 3, 15)
    w[:5] = [1.0, 0.0, 0.0]  # a few single-influence vertices: no centre
    got_c, got_v = deformers.cor_centers(p, m.faces, joints, w, sigma=0.2, weight_epsilon=0)
    ref_c, ref_v = brute_force_centers(p, m.faces, joints, w, 0.2)
    assert np.array_equal(got_v, ref_v) and not got_v[:5].any() and got_v[5:].all()
    assert np.allclose(got_c, ref_c, atol=1e-12)


@pytest.mark.parametrize(("eps", "cap"), [(0.5, 2), (0.3, 3), (0.2, 4)])
def test_cor_centers_match_the_formula_on_a_subdivided_mesh(eps, cap):
    """Triangles across a steep weight change are integrated over n x n sub-triangles (built
    here from grid points, not from barycentric centroids). Each setting gives levels of
    more than one size, up to the cap, and on some triangles only the edge from the third
    corner back to the first asks for the level they get."""
    rng = np.random.default_rng(3)
    rig = cylinder(segments=6, rings=3, caps=False)
    m = rig.meshes[0]
    v = m.positions.shape[0]
    p = m.positions + 0.03 * rng.normal(size=(v, 3))
    s = np.clip(m.positions[:, 1] / 4.0, 0.0, 1.0) ** 0.7  # steep: strong subdivision
    third = 0.3 * rng.random(v)
    joints = np.tile([0, 1, 2], (v, 1))
    w = np.column_stack([(1 - s) * (1 - third), s * (1 - third), third])
    edge = {e: np.linalg.norm(w[m.faces[:, e[0]]] - w[m.faces[:, e[1]]], axis=1)
            for e in ((0, 1), (1, 2), (2, 0))}
    level = {e: np.clip(np.ceil(d / eps), 1, cap) for e, d in edge.items()}
    assert np.any(level[2, 0] > np.maximum(level[0, 1], level[1, 2]))
    every = np.maximum.reduce(list(level.values()))
    assert np.unique(every).size > 1 and every.max() == cap
    got_c, got_v = deformers.cor_centers(p, m.faces, joints, w, sigma=0.3,
                                         weight_epsilon=eps, max_subdivision=cap)
    ref_c, ref_v = subdivided_centers(p, m.faces, joints, w, 0.3, eps, cap)
    assert np.array_equal(got_v, ref_v) and got_v.all()
    assert np.allclose(got_c, ref_c, atol=1e-12)
    flat_c, _ = brute_force_centers(p, m.faces, joints, w, 0.3)
    assert not np.allclose(got_c, flat_c, atol=1e-6)  # the subdivision mattered


def test_subdivision_samples_cover_the_triangle():
    for n in (1, 2, 3, 5):
        b = deformers._sub_barycentrics(n)
        assert b.shape == (n * n, 3)
        assert np.allclose(b.sum(axis=1), 1) and np.all(b > 0)
        assert np.allclose(b.mean(axis=0), 1 / 3)  # equal areas, centroid preserved


def test_cylinder_centres_lie_on_the_axis():
    m = cylinder().meshes[0]
    c, ok = deformers.cor_centers(m.positions, m.faces, m.joints, m.weights)
    y = m.positions[:, 1]
    side = (np.abs(np.hypot(m.positions[:, 0], m.positions[:, 2]) - 0.5) < 1e-9)
    # The end rings and caps carry one joint: no centre there; every inner ring has one.
    assert np.array_equal(ok, side & (y > 1e-9) & (y < 4 - 1e-9))
    assert np.allclose(c[ok][:, [0, 2]], 0, atol=1e-12)
    mid = ok & np.isclose(y, 2.0)
    assert np.allclose(c[mid], [0, 2, 0], atol=1e-12)


def test_cache_key_and_cache():
    rig = cylinder(rings=5, segments=6)
    m = rig.meshes[0]
    k = deformers.cor_cache_key(m, 0.1)
    assert k == deformers.cor_cache_key(m, 0.1) and len(k) == 64
    assert k != deformers.cor_cache_key(m, 0.2)
    m2 = cylinder(rings=5, segments=6, weights="rigid").meshes[0]
    assert k != deformers.cor_cache_key(m2, 0.1)
    cache: dict = {}
    c1, v1 = deformers.mesh_cor_centers(m, 0.1, cache)
    assert list(cache) == [k] and cache[k].shape == (m.positions.shape[0], 4)
    cache[k] = cache[k].copy()
    cache[k][:, :3] += 1.0  # a stored value is used as is
    c2, v2 = deformers.mesh_cor_centers(m, 0.1, cache)
    assert np.allclose(c2, c1 + 1.0) and np.array_equal(v1, v2)
    cache[k] = np.zeros((3, 4))  # wrong shape: recomputed
    c3, _ = deformers.mesh_cor_centers(m, 0.1, cache)
    assert np.allclose(c3, c1)


def test_dispatcher_and_errors():
    rig = cylinder(angles_deg=(0, 45))
    s = skinning.skinning_matrices(rig, skinning.world_matrices(rig.skeleton, rig.animations[0],
                                                                [0.0, 0.5, 1.0]))
    lbs = evaluate.pose(rig, rig.animations[0], [0.0, 0.5, 1.0])
    assert np.allclose(Deformer("lbs").deform(rig, s)[0], lbs[0])
    mesh, joints = rig.meshes[0], np.asarray(rig.skins[0].joints)
    rest = reference.world_frames(rig.skeleton, None, [0.0])[0]
    mats = reference.skin_matrices(
        reference.world_frames(rig.skeleton, rig.animations[0], [0.0, 0.5, 1.0]), joints,
        np.linalg.inv(rest[joints]))
    args = (mesh.positions, mesh.joints, mesh.weights, mats)
    want = {"lbs": reference.lbs(*args), "dqs": reference.dqs(*args),
            "cor": reference.cor(*args, *deformers.mesh_cor_centers(mesh))}
    for m in deformers.METHODS:
        pos, nrm = Deformer(m).deform(rig, s, normals=True)[0]
        assert pos.shape == nrm.shape == (3, rig.meshes[0].positions.shape[0], 3)
        assert np.allclose(np.linalg.norm(nrm, axis=-1), 1)
        assert np.allclose(pos, want[m], atol=1e-12), m
        got = evaluate.pose(rig, rig.animations[0], [0.0, 0.5, 1.0], m)[0]
        assert np.allclose(got, pos)
    with pytest.raises(Skin2GltfError, match="--method: 'lbx' is not one of lbs, dqs, cor"):
        Deformer("lbx").deform(rig, s)
    with pytest.raises(Skin2GltfError, match="skinning matrices"):
        deformers.dqs(np.zeros((1, 3)), [[0]], [[1.0]], np.eye(4))


# --------------------------------------------------------------------------- targets


@pytest.fixture(scope="module")
def bend():
    rig = cylinder(radius=0.5, length=4.0, caps=True, weights="linear", angles_deg=(0, 90))
    out = {m: quality_report(rig, rig.animations[0], [1.0], m)["worst"]
           for m in deformers.METHODS}
    out["mesh"] = (rig.meshes[0].positions, rig.meshes[0].faces)
    return out


@pytest.fixture(scope="module")
def twist():
    rig = cylinder(radius=0.5, length=4.0, caps=True, weights="linear", angles_deg=(0, 180),
                   pose="twist")
    return {m: quality_report(rig, rig.animations[0], [1.0], m)["worst"]
            for m in deformers.METHODS}


def lbs_bend_volume_ratio(r: float, length: float, theta: float, n: int = 24) -> float:
    """V/V0 of the continuous capped cylinder under LBS with W1 = z/L, bent by ``theta``
    about x through joint 1: the integral of det(Jacobian) of
    ``f(p) = p + w(z) (R - I)(p - c)`` by Gauss-Legendre quadrature (exact for this
    polynomial integrand), over the rest volume."""
    rot = np.array([[1, 0, 0], [0, np.cos(theta), -np.sin(theta)],
                    [0, np.sin(theta), np.cos(theta)]])
    c = np.array([0.0, 0.0, length / 2])
    g, gw = np.polynomial.legendre.leggauss(n)
    total = 0.0
    for rho, w_rho in zip((g + 1) / 2 * r, gw * r / 2, strict=True):
        for phi, w_phi in zip((g + 1) * np.pi, gw * np.pi, strict=True):
            for z, w_z in zip((g + 1) / 2 * length, gw * length / 2, strict=True):
                p = np.array([rho * np.cos(phi), rho * np.sin(phi), z])
                jac = (np.eye(3) + z / length * (rot - np.eye(3))
                       + np.outer((rot - np.eye(3)) @ (p - c), [0.0, 0.0, 1.0 / length]))
                total += np.linalg.det(jac) * rho * w_rho * w_phi * w_z
    return total / (np.pi * r * r * length)


def test_lbs_baseline_at_the_90_degree_bend(bend):
    # The middle ring (w = 1/2) is mapped by (I + R) / 2 about joint 1: a point at angle phi
    # keeps sqrt(cos^2 phi + sin^2 phi (1 + cos theta) / 2) of its distance.
    phi = 2 * np.pi * np.arange(24) / 24
    ring = np.mean(np.sqrt(np.cos(phi) ** 2 + np.sin(phi) ** 2 * (1 + np.cos(np.pi / 2)) / 2))
    assert bend["lbs"]["ring_ratio_min"] == pytest.approx(ring, abs=1e-9)
    # The polyhedral mesh (24 x 17) follows the continuous solid to a few thousandths...
    volume = lbs_bend_volume_ratio(0.5, 4.0, np.pi / 2)
    assert volume == pytest.approx(5 / 6, abs=1e-9)
    assert bend["lbs"]["volume_ratio_min"] == pytest.approx(volume, abs=0.005)
    # ...and equals, to rounding, the mesh moved by the closed-form LBS map (tests/helpers/bend.py).
    p, f = bend["mesh"]
    exact = closed.volume(closed.lbs(p, 4.0, np.pi / 2), f) / closed.volume(p, f)
    assert bend["lbs"]["volume_ratio_min"] == pytest.approx(exact, abs=1e-9)


def test_cor_targets_at_the_90_degree_bend(bend):
    w = bend["cor"]
    assert 0.98 <= w["volume_ratio_min"] <= w["volume_ratio_max"] <= 1.02
    assert w["ring_ratio_min"] >= 0.98
    assert w["bulge_max"] <= 1.5
    assert w["flipped_triangles"] == 0


def test_dqs_bulges_at_the_90_degree_bend_as_the_screw_blend_predicts(bend):
    # DQS of the identity and a turn about joint 1 is a turn about the same axis by
    # alpha(w) (tests/helpers/bend.py): the elbow keeps its ring and bulges out.
    p, f = bend["mesh"]
    posed = closed.dqs(p, 4.0, np.pi / 2)
    assert bend["dqs"]["bulge_max"] == pytest.approx(closed.bulge(posed, 4.0, np.pi / 2, 0.5),
                                                     abs=1e-9)
    assert bend["dqs"]["ring_ratio_min"] == pytest.approx(1.0, abs=1e-9)
    assert bend["dqs"]["volume_ratio_min"] == pytest.approx(
        closed.volume(posed, f) / closed.volume(p, f), abs=1e-9)


def test_twist_keeps_the_middle_ring(twist):
    assert twist["lbs"]["ring_ratio_min"] == pytest.approx(0.0, abs=0.01)
    assert twist["dqs"]["ring_ratio_min"] >= 0.95
    assert twist["cor"]["ring_ratio_min"] >= 0.95


def test_monster_cor_equals_the_reference_and_corrects_lbs_a_little():
    rig = monster()
    m = rig.meshes[0]
    c, ok = deformers.cor_centers(m.positions, m.faces, m.joints, m.weights)
    influences = np.count_nonzero(m.weights > 0, axis=1)
    assert not ok[influences == 1].any() and ok.sum() > 0.5 * (influences > 1).sum()
    assert np.all(np.isfinite(c))
    anim = rig.animations[0]
    s = skinning.skinning_matrices(rig, skinning.world_matrices(rig.skeleton, anim, [0.3, 1.1]))
    got = deformers.cor(m.positions, m.joints, m.weights, s, c, ok)
    # The expectation: scipy forward kinematics and a vertex-by-vertex CoR (helpers/reference).
    skin = rig.skins[0]
    world = reference.world_frames(rig.skeleton, anim, [0.3, 1.1])
    mats = reference.skin_matrices(world, skin.joints, skin.inverse_binds)
    want = reference.cor(m.positions, m.joints, m.weights, mats, c, ok)
    assert np.allclose(got, want, atol=1e-9)
    lbs = reference.lbs(m.positions, m.joints, m.weights, mats)
    assert np.max(np.linalg.norm(got - lbs, axis=-1)) < 0.1  # metres: a correction, not a jump
