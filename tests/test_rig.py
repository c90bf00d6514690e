"""The rig model's checks, conversions and messages, and reoriented() against scipy.

Messages are written out by hand, rotations come from scipy.spatial.transform.Rotation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf.errors import Skin2GltfError
from skin2gltf.rig import (
    Animation,
    Channel,
    Mesh,
    Rig,
    Skeleton,
    Skin,
    check_rig,
    reoriented,
)
from skin2gltf.skinning import bind_inverses

ID = [0.0, 0.0, 0.0, 1.0]


def skel3():
    return Skeleton(["root", "arm", "hand"], [-1, 0, 1],
                    [[1, 2, 3], [0, 1, 0], [0, 1, 0]], [ID, ID, ID])


def tri_mesh(name="m", **kw):
    base = dict(positions=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]],
                joints=[[0, 1], [1, 0], [2, 0]], weights=[[0.5, 0.5], [1, 0], [1, 0]])
    base.update(kw)
    return Mesh(name, **base)


def rig_of(meshes=None, skins=None, animations=None, skeleton=None):
    sk = skeleton or skel3()
    if skins is None:
        skins = Skin([0, 1, 2], np.tile(np.eye(4), (3, 1, 1)), name="body")
    return Rig("r", sk, skins, meshes if meshes is not None else [tri_mesh()],
               animations or [])


def raises(fn, *args, **kw) -> str:
    with pytest.raises(Skin2GltfError) as info:
        fn(*args, **kw)
    return str(info.value)


# ---------------------------------------------------------------- Skeleton


def test_skeleton_converts_and_fills_in_unit_scales():
    sk = Skeleton(["a", "b"], [[-1.0], [0.0]], [0, 0, 0, 1, 2, 3], [[0, 0, 0, 1], [0, 0, 1, 0]])
    assert sk.parents.dtype == np.int64 and sk.parents.tolist() == [-1, 0]
    assert sk.translations.dtype == np.float64 and sk.translations.tolist() == [[0, 0, 0],
                                                                                [1, 2, 3]]
    assert sk.rotations.dtype == np.float64 and sk.rotations.shape == (2, 4)
    assert sk.scales.dtype == np.float64 and sk.scales.tolist() == [[1, 1, 1], [1, 1, 1]]
    sk = Skeleton(["a"], [-1], [0, 0, 0], ID, scales=[2, 3, 4])
    assert sk.scales.dtype == np.float64 and sk.scales.tolist() == [[2, 3, 4]]
    assert len(sk) == 1 and isinstance(len(sk), int)


def test_skeleton_roots_and_children():
    sk = Skeleton(list("abcde"), [-1, 0, -1, 0, 1], np.zeros((5, 3)), np.tile(ID, (5, 1)))
    assert sk.roots == [0, 2] and sk.children(0) == [1, 3] and sk.children(1) == [4]
    assert sk.children(4) == [] and all(type(c) is int for c in sk.children(0))
    assert len(sk) == 5


@pytest.mark.parametrize(("parents", "message"), [
    ([-1, 1, 0], "skeleton: parent 1 of joint 1 is not defined before it"),
    ([-1, 2, 0], "skeleton: parent 2 of joint 1 is not defined before it"),
    ([-1, 0, -2], "skeleton: parent -2 of joint 2 is not defined before it"),
    ([0, 0, 0], "skeleton: parent 0 of joint 0 is not defined before it"),
])
def test_skeleton_refuses_a_parent_after_its_child(parents, message):
    assert raises(Skeleton, list("abc"), parents, np.zeros((3, 3)),
                  np.tile(ID, (3, 1))) == message


def test_skeleton_refuses_names_that_do_not_match():
    assert raises(Skeleton, ["a", "b"], [-1, 0, 1], np.zeros((3, 3)),
                  np.tile(ID, (3, 1))) == "skeleton: 2 names for 3 joints"


# ---------------------------------------------------------------- Skin


def test_skin_converts():
    s = Skin([[0], [2]], np.eye(4).tolist() * 2)
    assert s.joints.dtype == np.int64 and s.joints.tolist() == [0, 2]
    assert s.inverse_binds.dtype == np.float64 and s.inverse_binds.shape == (2, 4, 4)
    assert s.name == "skin" and s.root is None and s.extras == {}


def test_skin_refuses_a_count_of_inverse_binds_other_than_joints():
    assert raises(Skin, [0, 1], np.eye(4), name="hips") == (
        "skin 'hips': 1 inverse bind matrices for 2 joints")
    assert raises(Skin, [0], np.zeros((3, 4, 4)), name=None) == (
        "a skin: 3 inverse bind matrices for 1 joints")


# ---------------------------------------------------------------- Mesh


def test_mesh_converts_every_array():
    m = Mesh("m", [0, 0, 0, 1, 0, 0, 0, 1, 0], [0, 1, 2], [0, 1, 2], [1, 1, 1],
             normals=[0, 0, 1] * 3, uvs=[0, 0, 1, 0, 0, 1],
             attributes={"COLOR_0": [1, 0, 0, 1] * 3, "TEXCOORD_1": [[0, 1]] * 3},
             targets=[{"POSITION": [0, 0, 1] * 3, "NORMAL": [[0, 0, 0]] * 3}],
             morph_weights=[[0.25]])
    assert m.positions.dtype == np.float64 and m.positions.shape == (3, 3)
    assert m.faces.dtype == np.int64 and m.faces.shape == (1, 3)
    assert m.joints.dtype == np.int64 and m.joints.shape == (3, 1)
    assert m.weights.dtype == np.float64 and m.weights.shape == (3, 1)
    assert m.normals.dtype == np.float64 and m.normals.shape == (3, 3)
    assert m.uvs.dtype == np.float64 and m.uvs.shape == (3, 2)
    assert m.attributes["COLOR_0"].dtype == np.float64
    assert m.attributes["COLOR_0"].shape == (3, 4) and m.attributes["TEXCOORD_1"].shape == (3, 2)
    t = m.targets[0]
    assert set(t) == {"POSITION", "NORMAL"} and t["POSITION"].dtype == np.float64
    assert t["POSITION"].shape == (3, 3) and t["POSITION"][:, 2].tolist() == [1, 1, 1]
    assert m.morph_weights.dtype == np.float64 and m.morph_weights.tolist() == [0.25]
    assert m.skin == 0 and m.node is None


def test_mesh_defaults_a_target_position_and_rest_weights():
    m = tri_mesh(targets=[{"NORMAL": [[0, 0, 1]] * 3}, {"POSITION": [[1, 0, 0]] * 3}])
    assert m.targets[0]["POSITION"].tolist() == [[0, 0, 0]] * 3
    assert m.targets[0]["POSITION"].dtype == np.float64
    assert m.morph_weights.tolist() == [0.0, 0.0] and m.morph_weights.dtype == np.float64
    assert tri_mesh().morph_weights.shape == (0,)
    # an empty target is a zero position delta
    assert tri_mesh(targets=[{}]).targets[0]["POSITION"].tolist() == [[0, 0, 0]] * 3


def test_mesh_refusals():
    assert raises(tri_mesh, joints=[[0], [1], [2]]) == (
        "mesh 'm': joints and weights differ in shape")
    assert raises(tri_mesh, faces=[[0, 1, 3]]) == "mesh 'm': a face index is out of range"
    assert raises(tri_mesh, faces=[[0, -1, 2]]) == "mesh 'm': a face index is out of range"
    assert raises(tri_mesh, targets=[{}], morph_weights=[0.5, 0.5]) == (
        "mesh 'm': 2 morph weights for 1 targets")
    assert raises(tri_mesh, morph_weights=[0.5]) == "mesh 'm': 1 morph weights for 0 targets"
    assert raises(tri_mesh, skin=None) == "mesh 'm': a rigid mesh needs a node"
    # faces at the edges of the range are fine, and no faces at all
    assert tri_mesh(faces=[[0, 2, 1]]).faces.max() == 2
    assert tri_mesh(faces=np.zeros((0, 3))).faces.shape == (0, 3)


def test_mesh_rigid_and_max_influences():
    m = tri_mesh(skin=None, node=1, joints=np.zeros((3, 0)), weights=np.zeros((3, 0)))
    assert m.max_influences == 0
    assert tri_mesh().max_influences == 2
    w = [[0.2, 0.3, 0.5], [1, 0, 0], [0.5, 0, 0.5]]
    m = tri_mesh(joints=[[0, 1, 2]] * 3, weights=w)
    assert m.max_influences == 3 and type(m.max_influences) is int
    m = tri_mesh(joints=[[0, 1, 2]] * 3, weights=[[1, 0, 0], [0.5, 0, 0.5], [1, 0, 0]])
    assert m.max_influences == 2


# ---------------------------------------------------------------- Channel and Animation


def test_channel_converts_and_shapes_cubic_values():
    c = Channel(0, "rotation", [[0], [1]], [0, 0, 0, 1, 0, 0, 1, 0])
    assert c.times.dtype == np.float64 and c.times.shape == (2,)
    assert c.values.dtype == np.float64 and c.values.shape == (2, 4)
    assert c.interpolation == "LINEAR"
    c = Channel(0, "translation", [0, 1], np.arange(18), "CUBICSPLINE")
    assert c.values.shape == (2, 3, 3)
    c = Channel(0, "scale", [0, 1], [[1, 1, 1], [2, 2, 2]], "STEP")
    assert c.values.shape == (2, 3)
    c = Channel(0, "weights", [0, 1], [[0, 1, 0.5], [1, 0, 0.5]])
    assert c.values.shape == (2, 3) and c.values.dtype == np.float64
    c = Channel(0, "weights", [0, 1], np.zeros((2, 3, 2)), "CUBICSPLINE")
    assert c.values.shape == (2, 3, 2)


def test_channel_refusals():
    assert raises(Channel, 3, "color", [0], [[1, 1, 1]]) == "channel path 'color' is not supported"
    assert raises(Channel, 3, "scale", [0], [[1, 1, 1]], "SPLINE") == (
        "interpolation 'SPLINE' is not supported")
    assert raises(Channel, 3, "weights", [0, 1], [0.5, 1]) == (
        "weights channel of node 3: values of shape (2,) are not (K, T)")
    assert raises(Channel, 3, "weights", [0, 1], [[0.5], [1]], "CUBICSPLINE") == (
        "weights channel of node 3: values of shape (2, 1) are not (K, 3, T)")
    assert raises(Channel, 3, "translation", [0, 1, 2], [[0, 0, 0], [1, 1, 1]]) == (
        "channel translation of node 3: 3 times for 2 values")
    assert raises(Channel, 3, "weights", [0], [[0.5], [1]]) == (
        "channel weights of node 3: 1 times for 2 values")


def test_animation_label_duration_and_key_count():
    a = Animation("walk", [Channel(0, "translation", [0, 1.5], [[0, 0, 0]] * 2),
                           Channel(1, "rotation", [0.5, 1.0, 2.5], [ID] * 3)])
    assert a.label == "walk" and a.duration == 2.5 and a.key_count == 5
    assert isinstance(a.duration, float) and type(a.key_count) is int
    assert Animation(None).label == "(unnamed)"
    assert Animation(None).duration == 0.0 and Animation(None).key_count == 0
    b = Animation("x", [Channel(0, "scale", [], np.zeros((0, 3)))])
    assert b.duration == 0.0 and b.key_count == 0


# ---------------------------------------------------------------- Rig


def test_rig_wraps_one_skin_and_finds_clips():
    a, b = Animation("walk"), Animation(None)
    rig = rig_of(animations=[a, b])
    assert isinstance(rig.skins, list) and len(rig.skins) == 1
    assert rig.animation(None) is a and rig.animation("walk") is a
    assert rig_of().animation(None) is None
    assert raises(rig.animation, "run") == (
        "--clip: no clip named 'run' (clips: 0 'walk', 1 (unnamed); or an index 0 to 1)")
    assert raises(rig_of().animation, "run") == "--clip: no clip named 'run' (clips: none)"


def test_rig_refusals():
    assert raises(rig_of, skins=Skin([0, 3], np.tile(np.eye(4), (2, 1, 1)), name="s")) == (
        "skin 's': a joint is not a skeleton node")
    assert raises(rig_of, skins=Skin([-1, 0], np.tile(np.eye(4), (2, 1, 1)), name="s")) == (
        "skin 's': a joint is not a skeleton node")
    assert raises(rig_of, meshes=[tri_mesh(skin=1)]) == "mesh 'm': skin 1 does not exist"
    assert raises(rig_of, meshes=[tri_mesh(skin=-1)]) == "mesh 'm': skin -1 does not exist"
    two = Skin([0, 1], np.tile(np.eye(4), (2, 1, 1)))
    assert raises(rig_of, skins=two) == "mesh 'm': a joint index is out of range 0..1"
    assert raises(rig_of, meshes=[tri_mesh(joints=[[0, -1], [1, 0], [2, 0]])]) == (
        "mesh 'm': a joint index is out of range 0..2")
    assert raises(rig_of, meshes=[tri_mesh(node=3)]) == "mesh 'm': node 3 does not exist"
    assert raises(rig_of, meshes=[tri_mesh(node=-1)]) == "mesh 'm': node -1 does not exist"
    for node in (3, -1):
        clip = Animation("walk", [Channel(node, "scale", [0], [[1, 1, 1]])])
        assert raises(rig_of, animations=[clip]) == f"animation 'walk': node {node} does not exist"
    # the edges of every range are fine
    rig_of(meshes=[tri_mesh(node=2)], animations=[Animation("a", [Channel(2, "scale", [0],
                                                                          [[1, 1, 1]])])])
    rig_of(skins=[Skin([], np.zeros((0, 4, 4)))], meshes=[])


# ---------------------------------------------------------------- reoriented


def _rig_to_turn():
    sk = Skeleton(["root", "arm", "other"], [-1, 0, -1],
                  [[1, 2, 3], [0, 1, 0], [4, 5, 6]],
                  [Rotation.from_rotvec([0.1, 0.2, 0.3]).as_quat(), ID,
                   Rotation.from_rotvec([0.0, 0.5, 0.0]).as_quat()])
    ibm = np.stack([np.eye(4)] * 3)
    ibm[1, :3, 3] = [0, -1, 0]
    skinned = tri_mesh("skinned", normals=[[0, 0, 1]] * 3,
                       attributes={"TANGENT": [[0, 1, 0, -1]] * 3, "COLOR_0": [[1, 0, 0]] * 3},
                       targets=[{"POSITION": [[0, 0, 1]] * 3, "NORMAL": [[1, 0, 0]] * 3}])
    rigid = tri_mesh("rigid", skin=None, node=1, joints=np.zeros((3, 0)),
                     weights=np.zeros((3, 0)))
    clip = Animation("a", [
        Channel(0, "translation", [0, 1], [[1, 0, 0], [0, 1, 0]]),
        Channel(0, "rotation", [0, 1], [ID, Rotation.from_rotvec([0, 0, 1.0]).as_quat()]),
        Channel(0, "scale", [0, 1], [[1, 1, 1], [2, 2, 2]]),
        Channel(1, "translation", [0, 1], [[1, 0, 0], [0, 1, 0]]),
        Channel(1, "rotation", [0, 1], [ID, Rotation.from_rotvec([0, 0, 1.0]).as_quat()]),
        Channel(2, "translation", [0, 1], [[7, 0, 0], [0, 7, 0]]),
    ])
    return Rig("r", sk, [Skin([0, 1, 2], ibm)], [skinned, rigid], [clip])


def _same_rotation(q1, q2):
    return np.allclose(np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1)), 1.0,
                       rtol=0, atol=1e-12)


def test_reoriented_turns_meshes_roots_binds_and_root_channels():
    rig = _rig_to_turn()
    r = Rotation.from_euler("x", -90, degrees=True)  # Z-up to Y-up
    m = np.eye(4)
    m[:3, :3] = r.as_matrix()
    out = reoriented(rig, m)
    sk, old = out.skeleton, rig.skeleton
    for j in (0, 2):  # roots
        assert np.allclose(sk.translations[j], r.apply(old.translations[j]), atol=1e-12)
        want = (r * Rotation.from_quat(old.rotations[j])).as_quat()
        assert _same_rotation(sk.rotations[j], want)
    assert sk.translations[1].tolist() == [0, 1, 0] and sk.rotations[1].tolist() == ID
    s = out.meshes[0]
    p0 = rig.meshes[0].positions
    assert np.allclose(s.positions, r.apply(p0), atol=1e-12)
    assert np.allclose(s.normals, r.apply([[0, 0, 1]] * 3), atol=1e-12)
    assert np.allclose(s.targets[0]["POSITION"], r.apply([[0, 0, 1]] * 3), atol=1e-12)
    assert np.allclose(s.targets[0]["NORMAL"], r.apply([[1, 0, 0]] * 3), atol=1e-12)
    assert np.allclose(s.attributes["TANGENT"][:, :3], [[0, 0, -1]] * 3, atol=1e-12)
    assert s.attributes["TANGENT"][:, 3].tolist() == [-1, -1, -1]
    assert s.attributes["COLOR_0"].tolist() == [[1, 0, 0]] * 3
    assert rig.meshes[0].attributes["TANGENT"][:, :3].tolist() == [[0, 1, 0]] * 3  # untouched
    assert out.meshes[1] is rig.meshes[1]  # rigid: local to its node
    want_ibm = rig.skins[0].inverse_binds @ np.linalg.inv(m)
    assert np.allclose(out.skins[0].inverse_binds, want_ibm, atol=1e-12)
    ch = out.animations[0].channels
    old_ch = rig.animations[0].channels
    assert np.allclose(ch[0].values, r.apply(old_ch[0].values), atol=1e-12)
    want = (r * Rotation.from_quat(old_ch[1].values)).as_quat()
    assert _same_rotation(ch[1].values, want)
    assert ch[2].values.tolist() == [[1, 1, 1], [2, 2, 2]]  # scale of a root: not turned
    assert ch[3].values.tolist() == old_ch[3].values.tolist()  # not a root
    assert ch[4].values.tolist() == old_ch[4].values.tolist()
    assert np.allclose(ch[5].values, r.apply(old_ch[5].values), atol=1e-12)
    assert out.animations[0].name == "a" and out.name == "r"


def test_reoriented_keeps_a_mesh_without_normals_so():
    rig = rig_of(meshes=[tri_mesh()])
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("y", 30, degrees=True).as_matrix()
    out = reoriented(rig, m.tolist())
    assert out.meshes[0].normals is None and out.meshes[0].attributes == {}


# ---------------------------------------------------------------- check_rig


def test_a_sound_rig_breaks_no_rule():
    assert check_rig(rig_of()) == []
    assert check_rig(_rig_to_turn()) == []


def test_check_rig_lists_repairs_first():
    rig = rig_of(meshes=[tri_mesh(weights=[[0.5, 0.4], [1, 0], [1, 0]])])
    rig.repairs = ["fixed one thing"]
    out = check_rig(rig)
    assert out[0] == "fixed one thing" and len(out) == 2


def test_check_rig_inverse_bind_matrices():
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[0, 3] = [0, 0, 1e-4, 1]           # last row off
    ibm[1, 3, 3] = 1 + 2e-5               # off by more than 1e-5
    ibm[2, :3, :3] = np.diag([1, 1, 0])   # singular
    out = check_rig(rig_of(skins=Skin([0, 1, 2], ibm, name="body")))
    assert out == ["skin 'body': 2 inverse bind matrices with a last row that is not 0 0 0 1",
                   "skin 'body': 1 singular inverse bind matrix"]
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[0, 3] = [0, 0, 0.5e-5, 1 - 0.5e-5]  # within 1e-5
    ibm[1, :3, :3] *= 1e-3                   # determinant 1e-9: small but not singular
    ibm[2, :3, :3] = np.diag([1e4, 1e4, 1e-3])  # 1e5 > 1e-12 * 1e12
    assert check_rig(rig_of(skins=Skin([0, 1, 2], ibm))) == []
    ibm[2, :3, :3] = np.diag([1e4, 1e4, 1e-9])  # 0.1 <= 1e-12 * (1e4)^3 = 1
    ibm[1, :3, :3] = np.eye(3) * 0.9e-4         # 7.3e-13 <= 1e-12 (the scale floor 1)
    out = check_rig(rig_of(skins=[Skin([0, 1, 2], ibm, name=None)]))
    assert out == ["skin 0: 2 singular inverse bind matrices"]
    out = check_rig(rig_of(skins=[Skin([0, 1, 2], np.tile(np.eye(4), (3, 1, 1))),
                                  Skin([0], np.zeros((1, 4, 4)), name=None)]))
    assert out == ["skin 1: 1 inverse bind matrix with a last row that is not 0 0 0 1",
                   "skin 1: 1 singular inverse bind matrix"]


def test_check_rig_weights():
    w = [[0.7, -0.2], [0.0, 0.0], [0.6, 0.5]]
    out = check_rig(rig_of(meshes=[tri_mesh(weights=w)]))
    assert out == ["mesh 'm': 1 vertex with negative weights (lowest -0.2)",
                   "mesh 'm': 1 vertex with no weight at all",
                   "mesh 'm': 2 vertices with weights that do not sum to 1 (worst sum 0.5)"]
    w = [[0.7, -0.2], [0.5, -0.5], [1.0, 0.0]]
    out = check_rig(rig_of(meshes=[tri_mesh(weights=w)]))
    assert out == ["mesh 'm': 2 vertices with negative weights (lowest -0.5)",
                   "mesh 'm': 1 vertex with no weight at all",
                   "mesh 'm': 1 vertex with weights that do not sum to 1 (worst sum 0.5)"]


def test_check_rig_weight_sums_within_the_tolerance_per_slot():
    # two slots: sums within 2e-5 of 1 pass, beyond fail
    w = [[0.5, 0.5 + 1.9e-5], [1, 0], [1, 0]]
    assert check_rig(rig_of(meshes=[tri_mesh(weights=w)])) == []
    w = [[0.5, 0.5 + 2.1e-5], [1, 0], [1 - 3e-5, 0]]
    assert check_rig(rig_of(meshes=[tri_mesh(weights=w)])) == [
        "mesh 'm': 2 vertices with weights that do not sum to 1 (worst sum 0.99997)"]
    one = tri_mesh(joints=[[0], [1], [2]], weights=[[1 + 1.5e-5], [1], [1]])
    assert check_rig(rig_of(meshes=[one])) == [
        "mesh 'm': 1 vertex with weights that do not sum to 1 (worst sum 1.00002)"]
    assert check_rig(rig_of(meshes=[one]), tolerance=1e-4) == []


def test_check_rig_mesh_without_weights_and_rigid_meshes():
    bare = tri_mesh(joints=np.zeros((3, 0)), weights=np.zeros((3, 0)))
    assert check_rig(rig_of(meshes=[bare])) == [
        "mesh 'm': no skinning weights (convert computes bone-heat weights)"]
    rigid = tri_mesh(skin=None, node=1, weights=[[-1, 0], [0, 0], [3, 0]])
    assert check_rig(rig_of(meshes=[rigid])) == []


def test_check_rig_a_joint_twice():
    j = [[1, 1], [0, 2], [2, 2]]
    w = [[0.5, 0.5], [0.5, 0.5], [1.0, 0.0]]  # vertex 2 names 2 twice, once with weight 0
    out = check_rig(rig_of(meshes=[tri_mesh(joints=j, weights=w)]))
    assert out == ["mesh 'm': 1 vertex listing the same joint twice"]
    j = [[0, 0, 1], [0, 0, 0], [2, 1, 2]]
    w = [[0, 0.5, 0.5], [0.5, 0.5, 0], [0.5, 0, 0.5]]
    out = check_rig(rig_of(meshes=[tri_mesh(joints=j, weights=w)]))
    assert out == ["mesh 'm': 2 vertices listing the same joint twice"]


def test_check_rig_rotations_and_keys():
    sk = skel3()
    sk.rotations[1] = [0, 0, 0, 1.5]
    sk.rotations[2] = [0, 0, 0, 1 + 0.9e-5]
    clip = Animation("walk", [
        Channel(1, "translation", [-0.5, 0.0, 0.0], [[0, 0, 0]] * 3),
        Channel(2, "rotation", [0, 1, 0.5], [[0, 0, 0, 0.5], ID, [0, 0, 0, 2]]),
        Channel(2, "scale", [0, 1], [[1, 1, 1]] * 2),
    ])
    out = check_rig(rig_of(skeleton=sk, animations=[clip]))
    assert out == [
        "joint 'arm': rotation is not unit length (|q| = 1.5)",
        "animation 'walk', translation of 'arm': negative key time -0.5",
        "animation 'walk', translation of 'arm': key times are not strictly increasing",
        "animation 'walk', rotation of 'hand': key times are not strictly increasing",
        "animation 'walk', rotation of 'hand': rotation keys are not unit length "
        "(|q| from 0.5 to 2)",
    ]


def test_check_rig_cubic_rotation_keys_are_the_middle_values():
    vals = np.array([[[9, 9, 9, 9], ID, [5, 0, 0, 0]], [[0, 0, 0, 0], ID, [0, 0, 0, 7]]])
    clip = Animation(None, [Channel(1, "rotation", [0, 1], vals, "CUBICSPLINE")])
    assert check_rig(rig_of(animations=[clip])) == []
    vals[1, 1] = [0, 0, 0, 1.001]
    clip = Animation(None, [Channel(1, "rotation", [0, 1], vals, "CUBICSPLINE")])
    assert check_rig(rig_of(animations=[clip])) == [
        "animation '(unnamed clip 0)', rotation of 'arm': rotation keys are not unit length "
        "(|q| from 1 to 1.001)"]
    assert check_rig(rig_of(animations=[clip]), tolerance=1e-2) == []


def test_check_rig_one_key_and_no_keys():
    clip = Animation("a", [Channel(1, "scale", [0.0], [[1, 1, 1]]),
                           Channel(2, "scale", [], np.zeros((0, 3)))])
    assert check_rig(rig_of(animations=[clip])) == []


def test_check_rig_a_unit_rotation_within_rounding():
    sk = skel3()
    sk.rotations[1] = [0, 0, math.sin(0.5), math.cos(0.5)]
    assert check_rig(rig_of(skeleton=sk)) == []


def test_check_rig_weight_sums_at_the_tolerance_and_the_worst_sum():
    one = tri_mesh(joints=[[0], [1], [2]], weights=[[1.25], [1], [1]])
    assert check_rig(rig_of(meshes=[one]), tolerance=0.25) == []
    w = [[0.5, 0.8], [0.4, 0.4], [1, 0]]  # sums 1.3 and 0.8: 1.3 is further from 1
    assert check_rig(rig_of(meshes=[tri_mesh(weights=w)])) == [
        "mesh 'm': 2 vertices with weights that do not sum to 1 (worst sum 1.3)"]


def test_check_rig_at_the_tolerance_itself():
    sk = skel3()
    sk.rotations[1] = [0, 0, 0, 1.25]
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[0, 3, 3] = 1.25
    rig = rig_of(skeleton=sk, skins=Skin([0, 1, 2], ibm))
    assert check_rig(rig, tolerance=0.25) == []
    assert len(check_rig(rig, tolerance=0.2)) == 2


def test_check_rig_a_zero_weight_slot_is_no_joint():
    # slot 1 has weight 0: whatever its joint, joint 0 is named once
    m = tri_mesh(joints=[[0, 2], [1, 1], [0, 0]], weights=[[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    assert check_rig(rig_of(meshes=[m])) == []
    m = tri_mesh(joints=[[1, 2, 1], [0, 0, 0], [2, 0, 0]],
                 weights=[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert check_rig(rig_of(meshes=[m])) == []


def test_a_rigid_mesh_first_does_not_stop_the_checks_or_the_turn():
    rigid = tri_mesh("r", skin=None, node=1, joints=np.zeros((3, 0)), weights=np.zeros((3, 0)))
    bad = tri_mesh(weights=[[0.5, 0.4], [1, 0], [1, 0]])
    assert check_rig(rig_of(meshes=[rigid, bad])) == [
        "mesh 'm': 1 vertex with weights that do not sum to 1 (worst sum 0.9)"]
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    out = reoriented(rig_of(meshes=[rigid, bad]), m)
    assert np.allclose(out.meshes[1].positions, [[0, 0, 0], [0, 1, 0], [-1, 0, 0]], atol=1e-12)


def test_check_rig_names_an_unnamed_skin_by_its_index():
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[1, 3] = [0, 0, 1, 1]
    out = check_rig(rig_of(skins=[Skin([0, 1, 2], np.tile(np.eye(4), (3, 1, 1))),
                                  Skin([0, 1, 2], ibm, name=None)]))
    assert out == ["skin 1: 1 inverse bind matrix with a last row that is not 0 0 0 1"]
    out = check_rig(rig_of(skins=[Skin([0, 1, 2], ibm, name="hips")]))
    assert out == ["skin 'hips': 1 inverse bind matrix with a last row that is not 0 0 0 1"]


def test_check_rig_singular_bounds_and_rotation_keys_at_the_tolerance():
    def singular(m3, last=(0, 0, 0, 1), t=(0, 0, 0)):
        ibm = np.tile(np.eye(4), (3, 1, 1))
        ibm[1, :3, :3] = m3
        ibm[1, :3, 3] = t
        ibm[1, 3] = last
        return [x for x in check_rig(rig_of(skins=Skin([0, 1, 2], ibm, name="s")))
                if "singular" in x]

    assert singular(np.diag([0.5, 0.5, 3.9e-12])) == ["skin 's': 1 singular inverse bind matrix"]
    # the bound scales with the cube of the largest of the 3x3 part, at least 1
    assert singular(np.diag([1.5, 1.5, 2e-12])) == []  # 4.5e-12 > 3.375e-12
    assert singular(np.diag([1.0, 1.0, 1e-3]), t=(1e4, 0, 0)) == []
    assert singular(np.diag([1.0, 1.0, 1e-3]), last=(0, 0, 1e4, 1)) == []
    clip = Animation("a", [Channel(1, "rotation", [0, 1], [ID, [0, 0, 0, 1.25]])])
    assert check_rig(rig_of(animations=[clip]), tolerance=0.25) == []


def test_a_skin_holds_float64_inverse_binds_and_int64_joints():
    """float32 matrices (as a glTF file stores them) widen exactly; the joints become int64."""
    ibm = np.tile(np.eye(4, dtype=np.float32), (2, 1, 1))
    ibm[1, :3, 3] = np.float32(0.1)
    skin = Skin(np.array([3, 4], dtype=np.uint8), ibm)
    assert skin.inverse_binds.dtype == np.float64 and skin.joints.dtype == np.int64
    assert skin.inverse_binds[1, 0, 3] == float(np.float32(0.1)) and skin.joints.tolist() == [3, 4]


# ---- a clip's duration from time 0; a joint listed twice by one vertex ------------------

def test_duration_runs_from_zero_not_from_the_first_key():
    c = Channel(0, "translation", [0.5, 1.5], np.zeros((2, 3)))
    w = Channel(0, "weights", [0.25, 2.0], np.zeros((2, 2)))
    assert Animation("a", [c]).duration == 1.5
    assert Animation("a", [c, w]).duration == 2.0


def test_check_rig_reports_a_vertex_that_lists_a_joint_twice():
    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [0, 1, 0]], [[0, 0, 0, 1]] * 2)
    joints = [[1, 1, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0]]
    weights = [[0.5, 0.5, 0, 0], [0.5, 0.5, 0, 0], [1.0, 0.0, 0.0, 0.0]]
    mesh = Mesh("m", np.eye(3), [[0, 1, 2]], joints, weights)
    rig = Rig("r", sk, Skin([0, 1], bind_inverses(sk)), [mesh])
    problems = check_rig(rig)
    assert problems == ["mesh 'm': 1 vertex listing the same joint twice"]
