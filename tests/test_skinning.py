"""Forward kinematics, bind inverses, sampling, playback and LBS against independent math."""

import numpy as np
import pytest
from helpers.reference import rigid_matrix, scipy_world
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf import evaluate, playback, quat, skinning
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.playback import clip_from_keys, key_order
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin

RNG = np.random.default_rng(42)


def random_skeleton(n: int, seed: int = 0) -> Skeleton:
    rng = np.random.default_rng(seed)
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, n)]
    return Skeleton(
        names=[f"j{j}" for j in range(n)],
        parents=parents,
        translations=rng.normal(size=(n, 3)),
        rotations=Rotation.random(n, random_state=seed).as_quat(),
    )


def test_fk_matches_chained_scipy_rotations():
    sk = random_skeleton(12)
    assert np.allclose(skinning.rest_world(sk), scipy_world(sk), atol=1e-12)


def test_rigid_and_matrix_fk_batched_match_scipy_per_frame():
    sk = random_skeleton(9, seed=3)
    q = Rotation.random(5 * 9, random_state=1).as_quat().reshape(5, 9, 4)
    t = RNG.normal(size=(5, 9, 3))
    qw, tw = skinning.forward_kinematics_rigid(sk.parents, q, t)
    mw = skinning.forward_kinematics(sk.parents, rigid_matrix(q, t))
    # Each frame's pose as a skeleton walked up to the root with scipy.
    want = np.stack([scipy_world(Skeleton(sk.names, sk.parents, t[f], q[f])) for f in range(5)])
    assert np.allclose(mw, want, atol=1e-12)
    assert np.allclose(rigid_matrix(qw, tw), want, atol=1e-12)


def test_bind_inverses_invert_the_rest_frames_scipy_computes():
    sk = random_skeleton(15, seed=5)
    assert np.allclose(skinning.bind_inverses(sk), np.linalg.inv(scipy_world(sk)), atol=1e-12)


def _rig(sk: Skeleton, v: int = 300, k: int = 4) -> Rig:
    n = len(sk)
    joints = RNG.integers(0, n, size=(v, k))
    w = RNG.uniform(0.1, 1, size=(v, k))
    w /= w.sum(axis=1, keepdims=True)
    mesh = Mesh("m", RNG.normal(size=(v, 3)), np.zeros((0, 3)), joints, w)
    return Rig("r", sk, Skin(np.arange(n), skinning.bind_inverses(sk)), [mesh])


def test_skinning_with_inverse_binds_of_another_pose_moves_by_that_pose():
    # Bound at pose A (inverse binds from A's frames, by scipy), shown at rest R: every vertex
    # bound to one joint j moves by R_j A_j^-1, computed here with scipy alone.
    sk = random_skeleton(10, seed=8)
    rng = np.random.default_rng(8)
    posed = Skeleton(sk.names, sk.parents, rng.normal(size=(10, 3)),
                     Rotation.random(10, random_state=9).as_quat())
    v = 50
    joints = rng.integers(0, 10, size=(v, 1))
    mesh = Mesh("m", rng.normal(size=(v, 3)), np.zeros((0, 3)), joints, np.ones((v, 1)))
    rig = Rig("r", sk, Skin(np.arange(10), np.linalg.inv(scipy_world(posed))), [mesh])
    p = evaluate.pose(rig, None, [0.0])[0][0]
    m = scipy_world(sk)[joints[:, 0]] @ np.linalg.inv(scipy_world(posed))[joints[:, 0]]
    expected = np.einsum("vij,vj->vi", m[:, :3, :3], mesh.positions) + m[:, :3, 3]
    assert np.allclose(p, expected, atol=1e-9)


def test_lbs_matches_per_vertex_loop_with_normals():
    rig = _rig(random_skeleton(6, seed=9), v=40, k=3)
    m = rig.meshes[0]
    s = RNG.normal(size=(4, 6, 4, 4))
    s[..., 3, :] = [0, 0, 0, 1]
    n0 = RNG.normal(size=(40, 3))
    # A tiny budget forces blocks of one vertex: blocking must not change the result.
    pos, nrm = skinning.linear_blend(m.positions, m.joints, m.weights, s, normals=n0,
                                     budget_bytes=1)
    for f in range(4):
        for i in range(40):
            blend = sum(m.weights[i, k] * s[f, m.joints[i, k]] for k in range(3))
            assert np.allclose(pos[f, i], blend[:3, :3] @ m.positions[i] + blend[:3, 3])
            n = blend[:3, :3] @ n0[i]
            assert np.allclose(nrm[f, i], n / np.linalg.norm(n))


def test_linear_channel_matches_scipy_slerp_and_numpy_interp():
    times = np.array([0.0, 0.5, 2.0, 3.0])
    rots = Rotation.random(4, random_state=11).as_quat()
    trans = RNG.normal(size=(4, 3))
    t = np.array([-1.0, 0.0, 0.25, 0.5, 1.7, 2.999, 3.0, 5.0])
    q = skinning.sample_channel(Channel(0, "rotation", times, rots), t)
    expected = Slerp(times, Rotation.from_quat(rots))(np.clip(t, 0, 3)).as_quat()
    d = np.minimum(np.linalg.norm(q - expected, axis=1), np.linalg.norm(q + expected, axis=1))
    assert np.all(d < 1e-9)
    p = skinning.sample_channel(Channel(0, "translation", times, trans), t)
    for c in range(3):
        assert np.allclose(p[:, c], np.interp(t, times, trans[:, c]))


def test_step_channel_holds_each_key():
    times = np.array([0.0, 1.0, 2.0])
    vals = np.array([[0.0, 0, 0], [1, 1, 1], [2, 2, 2]])
    out = skinning.sample_channel(Channel(0, "scale", times, vals, "STEP"), [0, 0.99, 1, 1.5, 2, 9])
    assert np.array_equal(out[:, 0], [0, 0, 1, 1, 2, 2])


def test_cubic_channel_hits_keys_and_follows_hermite():
    times = np.array([0.0, 2.0])
    # in-tangent, value, out-tangent per key; a cubic with p(0)=0, p(2)=1, m0=m1=0 in 1/s.
    vals = np.array([[[0, 0, 0], [0, 0, 0], [0.5, 0, 0]], [[0.5, 0, 0], [1, 0, 0], [0, 0, 0]]])
    ch = Channel(0, "translation", times, vals, "CUBICSPLINE")
    out = skinning.sample_channel(ch, [0.0, 1.0, 2.0])
    # Hermite with m0 = m1 = 0.5 * dt = 1: at u = 0.5, 0.5 + (0.125 - 0.125) = 0.5.
    assert np.allclose(out[:, 0], [0.0, 0.5, 1.0])
    quarter = skinning.sample_channel(ch, [0.5])[0, 0]
    u = 0.25
    h = (2 * u**3 - 3 * u**2 + 1) * 0 + (u**3 - 2 * u**2 + u) * 1 + (-2 * u**3 + 3 * u**2) * 1
    h += (u**3 - u**2) * 1
    assert np.isclose(quarter, h)


def test_key_orders():
    assert key_order(4, "pingpong").tolist() == [0, 1, 2, 3, 2, 1, 0]
    assert key_order(4, "loop").tolist() == [0, 1, 2, 3, 0]
    assert key_order(4, "once").tolist() == [0, 1, 2, 3]
    assert key_order(1, "pingpong").tolist() == [0]
    with pytest.raises(Skin2GltfError, match="--playback"):
        key_order(3, "bounce")


def _chain(n=3):
    return Skeleton([f"j{i}" for i in range(n)], [-1] + list(range(n - 1)),
                    [[0, i, 0] for i in range(n)], np.tile([0, 0, 0, 1.0], (n, 1)))


def test_pingpong_clip_plays_forward_then_back_and_loops_without_a_jump():
    sk = _chain()
    kq = np.repeat(sk.rotations[None], 4, axis=0)
    kq[:, 1] = quat.from_axis_angle([1, 0, 0], np.radians([0, 30, 60, 90]))
    kt = np.repeat(sk.translations[None], 4, axis=0)
    clip = clip_from_keys(sk, kt, kq, seconds_per_key=1.0, playback="pingpong")
    assert clip.duration == 6.0
    _, rot, _ = skinning.sample_local(sk, clip, [0, 1, 2, 3, 4, 5, 6, 1.5, 4.5])
    angles = 2 * np.degrees(np.arctan2(np.linalg.norm(rot[:, 1, :3], axis=1), rot[:, 1, 3]))
    assert np.allclose(angles, [0, 30, 60, 90, 60, 30, 0, 45, 45], atol=1e-9)
    # Only joint 1 moves: one translation and one rotation channel.
    assert sorted((c.node, c.path) for c in clip.channels) == [(1, "rotation"),
                                                                (1, "translation")]


def test_loop_and_step_and_root_motion():
    sk = _chain()
    kq = np.repeat(sk.rotations[None], 3, axis=0)
    kt = np.repeat(sk.translations[None], 3, axis=0)
    kt[:, 2, 0] = [0.0, 1.0, 2.0]
    loop = clip_from_keys(sk, kt, kq, seconds_per_key=0.5, playback="loop",
                          interpolation="step", root_motion=[3.0, 0, 0])
    assert loop.duration == 1.5
    tr, _, _ = skinning.sample_local(sk, loop, [0.0, 0.49, 0.5, 1.0, 1.4, 1.5])
    assert np.allclose(tr[:, 2, 0], [0, 0, 1, 2, 2, 0])
    assert np.allclose(tr[:, 0, 0], [0, 0, 1, 2, 2, 3])  # step holds the root offset too
    pp = clip_from_keys(sk, kt, kq, playback="pingpong", root_motion=[0, 0, 2.0])
    tr, _, _ = skinning.sample_local(sk, pp, [0, 1, 2, 3, 4])
    assert np.allclose(tr[:, 0, 2], [0, 1, 2, 1, 0])


def test_limit_influences_keeps_the_heaviest_and_renormalises():
    j = np.array([[3, 1, 4, 1, 5, 9], [2, 6, 0, 0, 0, 0]])
    w = np.array([[0.1, 0.3, 0.2, 0.0, 0.25, 0.15], [0.5, 0.5, 0, 0, 0, 0]])
    jj, ww = skinning.limit_influences(j, w, 4)
    assert jj[0].tolist() == [1, 5, 4, 9]
    assert np.allclose(ww[0], np.array([0.3, 0.25, 0.2, 0.15]) / 0.9)
    assert jj[1].tolist() == [2, 6, 0, 0] and ww[1].tolist() == [0.5, 0.5, 0, 0]


def test_weight_colors_follow_equation_17():
    j = np.array([[1, 0, 0], [0, 1, 0], [2, 0, 0], [5, 3, 7], [0, 0, 0], [4, 2, 0],
                  [3, 1, 2]])
    w = np.array([[0.7, 0.3, 0], [0.7, 0.3, 0], [1, 0, 0], [0.5, 0.3, 0.2], [1, 0, 0],
                  [0, 0, 0], [0.4, 0.3, 0.3]])
    c = skinning.weight_colors(j, w)
    assert c[0].tolist() == [0.3, 0.7, 0]  # R is the lower joint ID's weight
    assert c[1].tolist() == [0.7, 0.3, 0]
    assert c[2].tolist() == [0, 0, 1]  # a single joint, whatever its index
    assert c[3].tolist() == [0.3, 0.5, 0]  # the two heaviest (5, 3) in ID order, as they are
    assert c[4].tolist() == [0, 0, 1]
    assert c[5].tolist() == [0, 0, 0]  # no weight at all
    assert c[6].tolist() == [0.3, 0.4, 0]  # a tie for second: joint 1 (lower ID) beats 2
    one = skinning.weight_colors(np.array([[3], [0]]), np.array([[1.0], [0.0]]))
    assert one.tolist() == [[0, 0, 1], [0, 0, 0]]


def test_weight_colors_of_the_cylinders():
    rigid = cylinder(weights="rigid").meshes[0]
    assert np.all(skinning.weight_colors(rigid.joints, rigid.weights) == [0, 0, 1])
    linear = cylinder(weights="linear", caps=False).meshes[0]
    c = skinning.weight_colors(linear.joints, linear.weights)
    # Rings at z = 0, L/16, ..., L (17 of them); the one at z = L/4 is ring 4. Height is +y.
    ring = np.isclose(linear.positions[:, 1], 1.0)
    assert ring.sum() == 24
    assert np.allclose(c[ring], [0.75, 0.25, 0], atol=1e-12)


def test_clip_times():
    a = Animation("a", [Channel(0, "scale", [0.0, 1.0], [[1, 1, 1], [2, 2, 2]])])
    assert np.allclose(playback.clip_times(a, 4), [0, 0.25, 0.5, 0.75, 1.0])
    assert np.allclose(playback.clip_times(a, 2, 0.5, 1.0), [0.5, 1.0])
    assert np.allclose(playback.clip_times(None, 30), [0.0])
    for bad in [dict(fps=0), dict(fps=10, start=-1), dict(fps=10, start=0.6, end=0.5)]:
        with pytest.raises(Skin2GltfError):
            playback.clip_times(a, **bad)


def test_clip_times_refuse_absurd_sampling_and_name_the_option():
    a = Animation("a", [Channel(0, "scale", [0.0, 6.0], [[1, 1, 1], [2, 2, 2]])])
    with pytest.raises(Skin2GltfError, match="--fps: 1e\\+09 samples"):
        playback.clip_times(a, 1e9)
    with pytest.raises(Skin2GltfError, match=r"--start: 10 s is outside clip 'a' \(0 to 6 s\)"):
        playback.clip_times(a, 30, start=10)
