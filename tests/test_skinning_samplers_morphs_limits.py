"""skinning's samplers, kinematics, morphs, influence limits and weight colours, by hand.

Expected values are closed forms written out here (the glTF 2.0 cubic Hermite spline,
translations composed by hand) or scipy's rotations.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf import evaluate, playback, skinning
from skin2gltf.errors import Skin2GltfError
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin

ID = [0.0, 0.0, 0.0, 1.0]

# ---------------------------------------------------------------- sampling


def hermite(u, dt, p0, m0, p1, m1):
    """glTF 2.0 Appendix C: p(u) with tangents scaled by the key interval dt."""
    return ((2 * u**3 - 3 * u**2 + 1) * p0 + (u**3 - 2 * u**2 + u) * dt * m0
            + (-2 * u**3 + 3 * u**2) * p1 + (u**3 - u**2) * dt * m1)


def test_cubic_translation_over_three_keys_off_zero():
    times = [1.0, 2.0, 4.0]
    # key k: in-tangent a_k, value v_k, out-tangent b_k (per second)
    a = [[9.0, 9, 9], [0.5, -1.0, 2.0], [1.0, 0.25, -3.0]]
    v = [[1.0, 2, 3], [2.0, -1, 0.5], [4.0, 0, 1]]
    b = [[0.3, 0.2, -0.1], [-2.0, 1.5, 0.75], [8.0, 8, 8]]
    ch = Channel(0, "translation", times, [[a[k], v[k], b[k]] for k in range(3)],
                 "CUBICSPLINE")
    t = np.array([0.5, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.9, 4.0, 5.0])
    got = skinning.sample_channel(ch, t)
    assert got.shape == (10, 3) and got.dtype == np.float64
    for row, tt in zip(got, t, strict=True):
        if tt <= 1.0:
            want = v[0]
        elif tt >= 4.0:
            want = v[2]
        else:
            k = 0 if tt < 2.0 else 1
            dt = times[k + 1] - times[k]
            u = (tt - times[k]) / dt
            want = [hermite(u, dt, v[k][c], b[k][c], v[k + 1][c], a[k + 1][c]) for c in range(3)]
        assert np.allclose(row, want, rtol=0, atol=1e-12), tt


def test_cubic_rotations_are_normalised():
    # two unit keys with large tangents: the spline leaves the unit sphere in between
    q0 = Rotation.from_rotvec([0, 0, 0.2]).as_quat()
    q1 = Rotation.from_rotvec([0, 0, 1.2]).as_quat()
    tan = [0.0, 0.0, 3.0, 0.0]
    ch = Channel(1, "rotation", [0.0, 2.0], [[tan, q0, tan], [tan, q1, tan]], "CUBICSPLINE")
    got = skinning.sample_channel(ch, [0.7])[0]
    u, dt = 0.35, 2.0
    raw = np.array([hermite(u, dt, q0[c], tan[c], q1[c], tan[c]) for c in range(4)])
    assert abs(np.linalg.norm(raw) - 1.0) > 0.1
    assert np.allclose(got, raw / np.linalg.norm(raw), rtol=0, atol=1e-12)


@pytest.mark.parametrize("interpolation", ["LINEAR", "STEP", "CUBICSPLINE"])
def test_a_channel_of_one_key_holds_it_everywhere(interpolation):
    value = [0.5, -2.0, 3.0]
    values = [[[7, 7, 7], value, [8, 8, 8]]] if interpolation == "CUBICSPLINE" else [value]
    ch = Channel(0, "scale", [1.5], values, interpolation)
    got = skinning.sample_channel(ch, [0.0, 1.5, 9.0])
    assert got.shape == (3, 3) and got.dtype == np.float64
    assert got.tolist() == [value] * 3


def test_a_scalar_time_and_a_column_of_times():
    ch = Channel(0, "translation", [0.0, 2.0], [[0, 0, 0], [2, 4, 6]])
    assert skinning.sample_channel(ch, 1.0).tolist() == [[1, 2, 3]]
    assert skinning.sample_channel(ch, [[0.5], [1.5]]).tolist() == [[0.5, 1, 1.5], [1.5, 3, 4.5]]


@pytest.mark.parametrize("interpolation", ["LINEAR", "CUBICSPLINE", "STEP"])
def test_a_zero_length_segment_gives_fraction_0_without_a_warning(interpolation):
    # keys at 0, 1, 1: from 1 on the last segment has length 0; its fraction is 0, so
    # LINEAR and CUBICSPLINE give the middle key (STEP the last, from the last time on)
    vals = [[0, 0, 0], [1, 1, 1], [5, 5, 5]]
    if interpolation == "CUBICSPLINE":
        vals = [[[0, 0, 0], v, [0, 0, 0]] for v in vals]
    ch = Channel(0, "translation", [0.0, 1.0, 1.0], vals, interpolation)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = skinning.sample_channel(ch, [1.0, 1.5])
    want = [[5, 5, 5]] * 2 if interpolation == "STEP" else [[1, 1, 1]] * 2
    assert got.dtype == np.float64 and got.tolist() == want


def test_sample_local_scales_and_a_scalar_time():
    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]], [ID, ID],
                  scales=[[1, 2, 3], [4, 5, 6]])
    clip = Animation("s", [Channel(1, "scale", [0.0, 1.0], [[1, 1, 1], [3, 3, 3]])])
    tr, rot, sc = skinning.sample_local(sk, clip, [0.0, 0.5, 1.0])
    assert tr.shape == (3, 2, 3) and rot.shape == (3, 2, 4) and sc.shape == (3, 2, 3)
    assert sc[:, 0].tolist() == [[1, 2, 3]] * 3
    assert sc[:, 1].tolist() == [[1, 1, 1], [2, 2, 2], [3, 3, 3]]
    tr, rot, sc = skinning.sample_local(sk, None, 0.25)
    assert sc.tolist() == [[[1, 2, 3], [4, 5, 6]]] and tr.shape == (1, 2, 3)


# ---------------------------------------------------------------- kinematics


def test_rest_world_applies_scales():
    # the root scaled by 2 carries its child's offset (1, 0, 0) to (2, 0, 0)
    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]], [ID, ID],
                  scales=[[2, 2, 2], [1, 1, 1]])
    w = skinning.rest_world(sk)
    assert w[1, :3, 3].tolist() == [2, 0, 0] and w[1, 0, 0] == 2.0


def test_forward_kinematics_of_float_parents_and_other_dtypes():
    local = np.tile(np.eye(4), (3, 1, 1))
    local[:, :3, 3] = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    for parents in (np.array([-1.0, 0.0, 1.0]), [-1, 0, 1]):
        w = skinning.forward_kinematics(parents, local.astype(np.int32))
        assert w.dtype == np.float64 and w[2, :3, 3].tolist() == [1, 1, 1]
    r = Rotation.from_rotvec([[0.1, 0.2, 0.3], [0.3, -0.2, 0.1]])
    loc = np.tile(np.eye(4), (2, 1, 1))
    loc[:, :3, :3] = r.as_matrix()
    loc[:, :3, 3] = [[0.1, 0.2, 0.3], [1 / 3, 1 / 7, 1 / 9]]
    loc32 = loc.astype(np.float32)
    w = skinning.forward_kinematics([-1, 0], loc32)
    want = loc32[0].astype(np.float64) @ loc32[1].astype(np.float64)
    assert w.dtype == np.float64 and np.allclose(w[1], want, rtol=0, atol=1e-15)


def test_rigid_forward_kinematics_of_float32_and_float_parents():
    q = Rotation.from_rotvec([[0.1, 0.2, 0.3], [0.3, -0.2, 0.1]]).as_quat().astype(np.float32)
    t = np.array([[0.1, 0.2, 0.3], [1 / 3, 1 / 7, 1 / 9]], dtype=np.float32)
    qw, tw = skinning.forward_kinematics_rigid(np.array([-1.0, 0.0]), q, t)
    assert qw.dtype == np.float64 and tw.dtype == np.float64
    r0 = Rotation.from_quat(q[0].astype(np.float64))
    r1 = Rotation.from_quat(q[1].astype(np.float64))
    want_t = r0.apply(t[1].astype(np.float64)) + t[0].astype(np.float64)
    # (scipy normalises the float32 quaternion, which is unit to about 1e-7 only)
    assert np.allclose(tw[1], want_t, rtol=0, atol=1e-6)
    want_q = (r0 * r1).as_quat()
    assert abs(abs(float(np.dot(qw[1], want_q))) - 1.0) < 1e-6
    # integer input: a half turn about z, composed exactly
    qi = np.array([[0, 0, 1, 0], [0, 0, 0, 1]])
    ti = np.array([[0, 0, 0], [1, 2, 3]])
    qw, tw = skinning.forward_kinematics_rigid([-1, 0], qi, ti)
    assert tw[1].tolist() == [-1, -2, 3] and tw.dtype == np.float64


def test_iter_frame_chunks():
    times = np.arange(7) / 10
    got = [(a, c.tolist()) for a, c in evaluate.iter_frame_chunks(times, 3)]
    assert got == [(0, [0.0, 0.1, 0.2]), (3, [0.3, 0.4, 0.5]), (6, [0.6])]
    assert list(evaluate.iter_frame_chunks(np.zeros(0), 4)) == []


# ---------------------------------------------------------------- sample times


def clip_of(duration):
    return Animation("walk", [Channel(0, "translation", [0.0, duration], [[0, 0, 0]] * 2)])


def test_clip_times_refuse_bad_options_naming_them():
    def msg(*args, **kw):
        with pytest.raises(Skin2GltfError) as info:
            playback.clip_times(*args, **kw)
        return str(info.value)

    assert msg(clip_of(2.0), 0) == "--fps: 0 is not a positive number"
    assert msg(clip_of(2.0), -3.0) == "--fps: -3.0 is not a positive number"
    assert msg(clip_of(2.0), float("nan")) == "--fps: nan is not a positive number"
    assert msg(clip_of(2.0), 10, end=5) == "--end: 5 s is outside clip 'walk' (0 to 2 s)"
    assert msg(clip_of(2.0), 10, start=1.5, end=1.0) == "--end: 1 s is before --start 1.5 s"
    assert msg(clip_of(2.0), 2e6, start=1.0) == (
        "--fps: 2e+06 samples 1 s 2e+06 times; at most 1,000,000")


def test_clip_times_at_slow_frame_rates_and_from_a_start():
    assert playback.clip_times(clip_of(4.0), 0.5).tolist() == [0.0, 2.0, 4.0]
    assert playback.clip_times(clip_of(2.0), 4, start=1.0).tolist() == [1.0, 1.25, 1.5, 1.75, 2.0]


def test_clip_times_allow_a_million_samples_and_no_more():
    # 1 s at 999,999 fps is exactly 1,000,000 samples; at 1e6 fps one too many
    assert playback.clip_times(clip_of(1.0), 999_999).size == 1_000_000
    assert playback.clip_times(clip_of(2.0), 999_999, start=1.0).size == 1_000_000
    with pytest.raises(Skin2GltfError):
        playback.clip_times(clip_of(1.0), 1e6)
    # 3 s at 1e6 / 3 fps: 999999.9999999999 by rounding, which counts as 1e6 intervals
    with pytest.raises(Skin2GltfError):
        playback.clip_times(clip_of(3.0), 1e6 / 3)


# ---------------------------------------------------------------- skinning matrices


def test_skinning_matrices_need_the_flat_view():
    sk = Skeleton(["a"], [-1], [[0, 0, 0]], [ID])
    rig = Rig("r", sk, [Skin([0], np.eye(4)), Skin([0], np.eye(4))], [])
    with pytest.raises(Skin2GltfError) as info:
        skinning.skinning_matrices(rig, np.tile(np.eye(4), (1, 1, 1, 1)))
    assert str(info.value) == "skinning_matrices needs the rig's flat view (one skin)"


# ---------------------------------------------------------------- morph targets


def morph_mesh(name="m", node=None, normals=True, targets=2, weights=None):
    p = [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]
    tg = [{"POSITION": [[1.0, 0, 0]] * 3, "NORMAL": [[1.0, 0, 0], [0, 0, 0], [0, 0, -1]]},
          {"POSITION": [[0, 0, 2.0], [0, 0, 0], [0, 0, 0]]}][:targets]
    return Mesh(name, p, [[0, 1, 2]], [[0]] * 3, [[1.0]] * 3,
                normals=[[0, 0, 1.0]] * 3 if normals else None, node=node, targets=tg,
                morph_weights=weights)


def test_morphed_without_weights_is_the_rest_mesh():
    m = morph_mesh()
    p, n = skinning.morphed(m, None)
    assert p.shape == (1, 3, 3) and p[0].tolist() == m.positions.tolist()
    assert n.shape == (1, 3, 3) and n[0].tolist() == m.normals.tolist()
    p, n = skinning.morphed(morph_mesh(normals=False, targets=0), None)
    assert p.shape == (1, 3, 3) and n is None


def test_morphed_adds_weighted_deltas_and_renormalises_normals():
    m = morph_mesh()
    p, n = skinning.morphed(m, [[0.5, 0.25], [1.0, 0.0], [0.0, 0.0]])
    assert p.shape == (3, 3, 3)
    assert p[0].tolist() == [[0.5, 0, 0.5], [1.5, 0, 0], [0.5, 1, 0]]
    assert p[1].tolist() == [[1, 0, 0], [2, 0, 0], [1, 1, 0]]
    assert p[2].tolist() == m.positions.tolist()
    r = 1 / math.sqrt(1.25)
    assert np.allclose(n[0], [[0.5 * r, 0, r], [0, 0, 1], [0, 0, 1]], rtol=0, atol=1e-15)
    # frame 1: vertex 0's normal (1, 0, 1) / sqrt 2, vertex 2's (0, 0, 0) stays 0
    assert np.allclose(n[1], [[1 / math.sqrt(2), 0, 1 / math.sqrt(2)], [0, 0, 1], [0, 0, 0]],
                       rtol=0, atol=1e-15)
    assert not np.any(np.isnan(n))
    # a short blended normal is scaled up to unit length
    p, n = skinning.morphed(m, [[0.0, 0.0]])
    assert n[0].tolist() == [[0, 0, 1]] * 3
    p, n = skinning.morphed(m, [[-0.5, 0.0]])  # vertex 2: (0, 0, 1.5) -> (0, 0, 1)
    assert np.allclose(n[0, 2], [0, 0, 1], rtol=0, atol=0)
    p, n = skinning.morphed(m, [[0.5, 0.0]])  # vertex 2: (0, 0, 0.5) -> (0, 0, 1)
    assert np.allclose(n[0, 2], [0, 0, 1], rtol=0, atol=0)


def morph_rig(clip=None):
    sk = Skeleton(["root", "a", "b"], [-1, 0, 0], [[0, 0, 0], [0, 0, 0], [0, 0, 0]], [ID] * 3)
    plain = Mesh("plain", [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], [[0]] * 3,
                 [[1.0]] * 3)
    meshes = [plain, morph_mesh("driven", node=1, weights=[0.1, 0.2]),
              morph_mesh("rest", node=2, weights=[0.3, 0.4]),
              morph_mesh("nodeless", node=None, weights=[0.5, 0.6]),
              morph_mesh("one", node=0, targets=1, weights=[0.7])]
    return Rig("r", sk, Skin([0, 1, 2], np.tile(np.eye(4), (3, 1, 1))), meshes,
               [clip] if clip else [])


def test_morph_weights_drive_fit_and_hold():
    clip = Animation("w", [
        Channel(1, "weights", [0.0, 2.0], [[0.0], [1.0]]),                  # one for two
        Channel(0, "weights", [0.0, 2.0], [[0.2, 9, 9], [0.6, 9, 9]]),     # three for one
        Channel(2, "translation", [0.0, 2.0], [[0, 0, 0], [1, 0, 0]]),
    ])
    rig = morph_rig(clip)
    out = skinning.morph_weights(rig, clip, [0.0, 1.0, 2.0])
    assert len(out) == 5 and out[0] is None
    assert out[1].tolist() == [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]]
    assert out[2].tolist() == [[0.3, 0.4]] * 3  # its node is not driven
    assert out[3].tolist() == [[0.5, 0.6]] * 3  # no node
    assert out[4].tolist() == [[0.2], [0.4], [0.6]]
    none = skinning.morph_weights(rig, None, [0.0, 1.0])
    assert none[0] is None and none[1].tolist() == [[0.1, 0.2]] * 2
    assert none[4].tolist() == [[0.7]] * 2
    assert skinning.morph_weights(rig, clip, 1.0)[1].tolist() == [[0.5, 0.0]]


def test_pose_morphs_then_skins():
    # joint 1 (the driven mesh's only joint? no: every mesh is bound to joint 0) moves the
    # root by (0, 0, 10) at t = 2; the driven mesh's first target reaches weight 1 there
    clip = Animation("w", [
        Channel(1, "weights", [0.0, 2.0], [[0.0, 0.0], [1.0, 0.0]]),
        Channel(0, "translation", [0.0, 2.0], [[0, 0, 0], [0, 0, 10]]),
    ])
    rig = morph_rig(clip)
    got = evaluate.pose(rig, clip, [0.0, 2.0])
    assert len(got) == 5 and all(p.shape == (2, 3, 3) for p in got)
    rest = [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]
    assert got[0][0].tolist() == rest and got[0][1].tolist() == [[x, y, z + 10]
                                                                 for x, y, z in rest]
    assert got[1][0].tolist() == rest
    assert got[1][1].tolist() == [[1, 0, 10], [2, 0, 10], [1, 1, 10]]
    # the rest-weighted meshes: 0.3 * (1, 0, 0) + 0.4 * (0, 0, 2) on vertex 0
    assert np.allclose(got[2][1][0], [0.3, 0, 10 + 0.8], rtol=0, atol=1e-15)
    assert np.allclose(got[4][1][0], [0.7, 0, 10], rtol=0, atol=1e-15)


# ---------------------------------------------------------------- linear blend


def test_linear_blend_of_many_frames_float_joints_and_zero_normals():
    f = 30  # 30 frames of 2 influences: more than one block's worth of bookkeeping
    mats = np.tile(np.eye(4), (f, 2, 1, 1))
    mats[:, 1, :3, 3] = np.arange(f)[:, None] * [1.0, 0, 0]
    p = [[0.0, 0, 0], [0, 1, 0]]
    joints = np.array([[0.0, 1.0], [1.0, 0.0]])
    w = [[0.75, 0.25], [1.0, 0.0]]
    normals = [[0.0, 0, 0], [0, 0, 2.0]]
    out, nout = skinning.linear_blend(p, joints, w, mats, normals=normals)
    assert out.shape == (f, 2, 3)
    for k in range(f):
        assert out[k].tolist() == [[0.25 * k, 0, 0], [k, 1, 0]]
    assert nout[:, 0].tolist() == [[0, 0, 0]] * f and nout[:, 1].tolist() == [[0, 0, 1]] * f
    only = skinning.linear_blend(p, joints, w, mats)
    assert isinstance(only, np.ndarray) and only.tolist() == out.tolist()


# ---------------------------------------------------------------- influences and colours


def test_limit_influences_pads_to_more_slots_than_given():
    j, w = skinning.limit_influences([[4], [2]], [[1.0], [0.0]], 3)
    assert j.dtype == np.int64 and w.dtype == np.float64
    assert j.tolist() == [[4, 0, 0], [0, 0, 0]] and w.tolist() == [[1, 0, 0], [0, 0, 0]]


def test_limit_influences_renormalises_in_float64():
    w32 = np.array([[0.1, 0.2, 0.3]], dtype=np.float32)
    j, w = skinning.limit_influences(np.array([[1.0, 2.0, 3.0]]), w32, 2)
    assert j.dtype == np.int64 and j.tolist() == [[3, 2]]
    a, b = float(w32[0, 2]), float(w32[0, 1])
    assert w.dtype == np.float64 and w.tolist() == [[a / (a + b), b / (a + b)]]


def test_limit_influences_of_no_vertices_and_of_weights_summing_to_zero():
    j, w = skinning.limit_influences(np.zeros((0, 4), dtype=np.int64), np.zeros((0, 4)), 2)
    assert j.shape == (0, 2) and w.shape == (0, 2) and j.dtype == np.int64
    j, w = skinning.limit_influences(np.zeros((0, 1), dtype=np.int64), np.zeros((0, 1)), 2)
    assert j.shape == (0, 2) and w.shape == (0, 2)
    # all zero: kept as zeros on joint 0; summing to 0: kept as they are, not divided
    j, w = skinning.limit_influences([[3, 5], [2, 6]], [[0.0, 0.0], [0.5, -0.5]], 2)
    assert j.tolist() == [[0, 0], [2, 0]] and w.tolist() == [[0, 0], [0.5, -0.5]]
    j, w = skinning.limit_influences([[3, 5]], [[1.0, 0.0]], 2)
    assert j.tolist() == [[3, 0]] and w.tolist() == [[1, 0]]


def test_weight_colors_of_integer_weights_and_of_no_slots():
    c = skinning.weight_colors([[0, 1], [2, 0]], [[1, 1], [1, 0]])
    assert c.dtype == np.float64 and c.tolist() == [[1, 1, 0], [0, 0, 1]]
    c = skinning.weight_colors(np.zeros((3, 0), dtype=np.int64), np.zeros((3, 0)))
    assert c.shape == (3, 3) and c.tolist() == [[0, 0, 0]] * 3
    c = skinning.weight_colors(np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)))
    assert c.shape == (0, 3)
    c = skinning.weight_colors(np.zeros((0, 4), dtype=np.int64), np.zeros((0, 4)))
    assert c.shape == (0, 3)


def test_weight_colors_of_one_slot_per_vertex_given_as_a_vector():
    """Weights (V,) and joints (V,): one influence a vertex, so each is bound to a single joint
    (blue) or to none (black), as the docstring has it."""
    c = skinning.weight_colors([0, 1, 2], [1.0, 0.25, 0.0])
    assert c.tolist() == [[0, 0, 1], [0, 0, 1], [0, 0, 0]]


def test_weight_colors_clip_to_the_unit_range():
    # weights outside [0, 1] (unchecked input) are shown clipped
    c = skinning.weight_colors([[0, 1, 2]], [[1.5, 0.5, -0.5]])
    assert c.tolist() == [[1, 0.5, 0]]
    c = skinning.weight_colors([[3, 1]], [[0.9, -0.4]])
    assert c.tolist() == [[0, 0, 1]]
    c = skinning.weight_colors([[1, 3]], [[-0.2, 0.9], ])
    assert c.tolist() == [[0, 0, 1]]
    c = skinning.weight_colors([[0, 1, 2]], [[0.9, 0.6, -0.5]])
    assert c.tolist() == [[0.9, 0.6, 0]]
    c = skinning.weight_colors([[2, 0, 1]], [[0.9, 0.6, -0.5]])
    assert c.tolist() == [[0.6, 0.9, 0]]
    c = skinning.weight_colors([[1, 0]], [[2.5, 1.5]])
    assert c.tolist() == [[1, 1, 0]]
    c = skinning.weight_colors([[1, 0]], [[-2.5, -1.5]])
    assert c.tolist() == [[0, 0, 0]]


def test_weight_colors_of_a_joint_named_twice_keep_the_heavier_first():
    c = skinning.weight_colors([[2, 2]], [[0.3, 0.7]])
    assert c.tolist() == [[0.7, 0.3, 0]]


# ---------------------------------------------------------------- the flat view


def _ibms(n, offset):
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, 3] = [[offset + k, 0, 0] for k in range(n)]
    return out


def flat_rig():
    sk = Skeleton(list("abcde"), [-1, 0, 0, 2, 3], np.zeros((5, 3)), [ID] * 5)
    tri = [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]
    quad = [[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    m0 = Mesh("b-skinned", tri, [[0, 1, 2]], [[2, 1], [0, 1], [1, 0]],
              [[0.5, 0.5], [1.0, 0.0], [0.25, 0.75]], skin=1)
    m1 = Mesh("rigid-e", quad, [[0, 1, 2], [0, 2, 3]], np.zeros((4, 0)), np.zeros((4, 0)),
              skin=None, node=4)
    m2 = Mesh("a-skinned", tri, [[0, 1, 2]], [[1], [0], [1]], [[1.0]] * 3, skin=0, node=0)
    m3 = Mesh("rigid-c", tri, [[0, 1, 2]], np.zeros((3, 0)), np.zeros((3, 0)),
              skin=None, node=2)
    m4 = Mesh("rigid-e-again", tri, [[0, 1, 2]], np.zeros((3, 0)), np.zeros((3, 0)),
              skin=None, node=4)
    skins = [Skin([0, 1], _ibms(2, 10), name="A"), Skin([2, 3, 1], _ibms(3, 20), name="B")]
    return Rig("flat", sk, skins, [m0, m1, m2, m3, m4], [Animation("x")])


def test_flat_view_lists_every_skin_then_the_rigid_nodes():
    rig = flat_rig()
    flat = skinning.flat_view(rig)
    assert flat is not rig and flat.name == "flat" and flat.animations == rig.animations
    assert len(flat.skins) == 1
    pal = flat.skins[0]
    assert pal.name == "palette" and pal.joints.dtype == np.int64
    assert pal.joints.tolist() == [0, 1, 2, 3, 1, 4, 2]
    want = np.concatenate([_ibms(2, 10), _ibms(3, 20), np.tile(np.eye(4), (2, 1, 1))])
    assert pal.inverse_binds.tolist() == want.tolist()
    m = flat.meshes
    assert [x.name for x in m] == [x.name for x in rig.meshes]
    assert all(x.skin == 0 for x in m)
    # skin B's joints move up by skin A's 2; a slot of weight 0 holds joint 0
    assert m[0].joints.tolist() == [[4, 3], [2, 0], [3, 2]]
    assert m[0].weights.tolist() == [[0.5, 0.5], [1.0, 0.0], [0.25, 0.75]]
    assert m[1].joints.tolist() == [[5]] * 4 and m[1].weights.tolist() == [[1.0]] * 4
    assert m[2].joints.tolist() == [[1], [0], [1]]
    assert m[3].joints.tolist() == [[6]] * 3 and m[3].weights.tolist() == [[1.0]] * 3
    assert m[4].joints.tolist() == [[5]] * 3
    assert m[1].node == 4 and m[3].node == 2
    # the rig itself is left as it was
    assert rig.meshes[0].joints.tolist() == [[2, 1], [0, 1], [1, 0]] and rig.meshes[1].skin is None


def test_flat_view_of_one_skin():
    rig = flat_rig()
    one = Rig("one", rig.skeleton, [rig.skins[0]], [rig.meshes[2]])
    assert skinning.flat_view(one) is one
    with_rigid = Rig("two", rig.skeleton, [rig.skins[0]], [rig.meshes[2], rig.meshes[3]])
    flat = skinning.flat_view(with_rigid)
    assert flat.skins[0].joints.tolist() == [0, 1, 2]
    assert flat.meshes[1].joints.tolist() == [[2]] * 3 and flat.meshes[1].skin == 0


def test_flat_view_of_no_skin():
    rig = flat_rig()
    empty = skinning.flat_view(Rig("e", rig.skeleton, [], []))
    pal = empty.skins[0]
    assert pal.joints.shape == (0,) and pal.joints.dtype == np.int64
    assert pal.inverse_binds.shape == (0, 4, 4) and empty.meshes == []
    rigid = skinning.flat_view(Rig("r", rig.skeleton, [], [rig.meshes[1]]))
    assert rigid.skins[0].joints.tolist() == [4]
    assert rigid.skins[0].inverse_binds.tolist() == [np.eye(4).tolist()]
    assert rigid.meshes[0].joints.tolist() == [[0]] * 4


# ---------------------------------------------------------------- world frames


def chain(n, scale):
    return Skeleton([f"j{k}" for k in range(n)], list(range(-1, n - 1)), np.ones((n, 3)),
                    np.tile(ID, (n, 1)), scales=np.full((n, 3), scale))


def test_world_matrices_apply_scales():
    w = skinning.world_matrices(chain(2, 2.0), None, [0.0])
    # root: scale 2 at (1, 1, 1); its child's offset (1, 1, 1) doubled, then its own scale
    assert w.shape == (1, 2, 4, 4) and w[0, 1, :3, 3].tolist() == [3, 3, 3]
    assert w[0, 1, 0, 0] == 4.0


def test_world_matrices_beyond_the_bound_name_the_node_and_the_clip():
    def msg(skeleton, clip):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # overflow on the way is no warning either
            with pytest.raises(Skin2GltfError) as info:
                skinning.world_matrices(skeleton, clip, [0.0])
        return str(info.value)

    assert msg(chain(2, 1e7), None) == (
        "the rest pose: node 1 ('j1') moves to a world transform beyond ±1e+12")
    assert msg(chain(30, 1e12), Animation("walk")) == (
        "clip 'walk': node 1 ('j1') moves to a world transform beyond ±1e+12")
    assert msg(chain(30, 1e30), Animation(None)) == (
        "the unnamed clip: node 0 ('j0') moves to a world transform beyond ±1e+12")


def test_world_matrices_of_no_node():
    sk = Skeleton([], np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 4)))
    assert skinning.world_matrices(sk, None, [0.0, 1.0]).shape == (2, 0, 4, 4)


# ---------------------------------------------------------------- rig-wide helpers


def test_with_max_influences_limits_skinned_meshes_only():
    rig = flat_rig()
    out = skinning.with_max_influences(rig, 1)
    assert out is not rig and out.name == "flat" and len(out.meshes) == 5
    assert out.meshes[0].joints.tolist() == [[1], [0], [0]]  # ties: the lower joint
    assert out.meshes[0].weights.tolist() == [[1.0]] * 3
    assert out.meshes[1] is rig.meshes[1] and out.meshes[3] is rig.meshes[3]
    assert out.meshes[2].joints.tolist() == [[1], [0], [1]]
    assert rig.meshes[0].joints.shape == (3, 2)  # the rig itself is left as it was
    two = skinning.with_max_influences(rig, 3)
    assert two.meshes[0].joints.tolist() == [[1, 2, 0], [0, 0, 0], [0, 1, 0]]
    assert two.meshes[0].weights.tolist() == [[0.5, 0.5, 0], [1, 0, 0], [0.75, 0.25, 0]]
    assert two.meshes[2].joints.tolist() == [[1, 0, 0], [0, 0, 0], [1, 0, 0]]


def test_with_normals_fills_in_area_weighted_normals():
    rig = flat_rig()
    lit = Mesh("lit", [[0.0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], [[0]] * 3, [[1.0]] * 3,
               normals=[[1.0, 0, 0]] * 3)
    mixed = Rig("m", rig.skeleton, rig.skins, [lit, rig.meshes[1]])
    out = skinning.with_normals(mixed)
    assert out is not mixed and out.meshes[0] is lit
    # the quad in the xy plane, counter-clockwise: +z everywhere
    assert out.meshes[1].normals.tolist() == [[0, 0, 1]] * 4
    assert out.meshes[1].name == "rigid-e" and mixed.meshes[1].normals is None
    every = Rig("e", rig.skeleton, rig.skins, [lit])
    assert skinning.with_normals(every) is every
