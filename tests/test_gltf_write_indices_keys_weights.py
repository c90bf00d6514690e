"""Tests for bugs that a hand mutation review planted and the suite did not catch.

Each test names the mutant it kills; every expected value comes from an independent
formulation (scipy, the glTF specification written out here, the file's bytes decoded with
``struct``/``json``), never from the code under test.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from helpers.arrays import read_npz
from helpers.command import run
from helpers.gltf_docs import Doc
from scipy.spatial.transform import Rotation

from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.io.gltf_write import _weights32, build_document, write_gltf
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin, check_rig
from skin2gltf.skinning import bind_inverses, world_matrices


def _glb_json(path):
    raw = path.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    return json.loads(raw[20:20 + n]), raw[20 + n + 8:]


# -- mutant: root rotation keys not turned for --up z --------------------------------------


def test_z_up_course_rig_at_its_rest_key_stands_where_the_skeleton_says(tmp_path):
    from skin2gltf.io.course import read_course_rig

    root_q = Rotation.from_euler("z", 30, degrees=True)
    q = root_q.as_quat()  # xyzw
    (tmp_path / "r.skeleton").write_text(
        f"-1 0.5 0 0 {q[0]} {q[1]} {q[2]} {q[3]}\n0 0 0 1 0 0 0 1\n1 0 1 0 0 0 0 1\n")
    # Key 0 is the rest pose, root rotation included; key 1 turns the root further, so that
    # the root has a rotation channel.
    q2 = Rotation.from_euler("z", 80, degrees=True).as_quat()
    (tmp_path / "r.animations").write_text(
        f"0.5 0 0 {q[0]} {q[1]} {q[2]} {q[3]}\n0 0 1 0 0 0 1\n0 1 0 0 0 0 1\n"
        f"0.5 0 0 {q2[0]} {q2[1]} {q2[2]} {q2[3]}\n0 0 1 0 0 0 1\n0 1 0 0 0 0 1\n")
    (tmp_path / "r.obj").write_text("v 0 0 0\nv 0 0 1\nv 1 0 1\nsk 0 1\nsk 1 1\nsk 1 1\n"
                                    "f 1 2 3\n")
    rig = read_course_rig(tmp_path / "r.obj", up="z")
    assert any(c.node == 0 and c.path == "rotation" for c in rig.animations[0].channels)
    world = world_matrices(rig.skeleton, rig.animations[0], [0.0])[0][:, :3, 3]
    # The skeleton file's joints by FK in its own (Z-up) axes, then stood upright: x, z, -y.
    j1 = np.array([0.5, 0, 0]) + root_q.apply([0, 0, 1])
    j2 = j1 + root_q.apply([0, 1, 0])
    zup = np.array([[0.5, 0, 0], j1, j2])
    expected = np.column_stack([zup[:, 0], zup[:, 2], -zup[:, 1]])
    assert np.allclose(world, expected, atol=1e-9)


# -- mutant: Animation.duration counted from the first key ---------------------------------


def test_duration_runs_from_zero_not_from_the_first_key():
    c = Channel(0, "translation", [0.5, 1.5], np.zeros((2, 3)))
    w = Channel(0, "weights", [0.25, 2.0], np.zeros((2, 2)))
    assert Animation("a", [c]).duration == 1.5
    assert Animation("a", [c, w]).duration == 2.0


# -- mutant: 16-bit indices kept for meshes of 65,536 vertices or more ----------------------


def _strip_rig(vertices: int) -> Rig:
    sk = Skeleton(["root"], [-1], [[0, 0, 0]], [[0, 0, 0, 1]])
    x = np.arange(vertices, dtype=np.float64)
    pos = np.column_stack([x % 256, x // 256, (x % 2) * 0.5])
    k = np.arange(vertices - 2)
    faces = np.column_stack([k, k + 1, k + 2])
    mesh = Mesh("strip", pos, faces, np.zeros((vertices, 1), int), np.ones((vertices, 1)),
                normals=np.tile([0.0, 0.0, 1.0], (vertices, 1)))
    return Rig("strip", sk, Skin([0], bind_inverses(sk)), [mesh])


@pytest.mark.parametrize("vertices, ctype", [(65535, 5123), (65536, 5125), (70000, 5125)])
def test_index_type_holds_every_index_and_never_the_restart_value(vertices, ctype):
    doc, data = build_document(_strip_rig(vertices))
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]
    assert acc["componentType"] == ctype
    view = doc["bufferViews"][acc["bufferView"]]
    dt = {5123: "<u2", 5125: "<u4"}[ctype]
    idx = np.frombuffer(data, dt, acc["count"], view["byteOffset"])
    assert idx.max() == vertices - 1  # read back exactly: nothing wrapped
    if ctype == 5123:
        assert idx.max() < 65535  # the primitive-restart value is not an index in glTF


# -- mutant: triangle-strip (and fan) winding ------------------------------------------------


def _spec_triangles(mode: int, idx: list[int]) -> list[tuple[int, int, int]]:
    """glTF 2.0, 3.7.2.1: strip p_i = {v_i, v_(i+(1+i%2)), v_(i+(2-i%2))}; fan
    p_i = {v_(i+1), v_(i+2), v_0}."""
    n = len(idx) - 2
    if mode == 5:
        return [(idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]) for i in range(n)]
    return [(idx[i + 1], idx[i + 2], idx[0]) for i in range(n)]


def _same_winding(a, b) -> bool:
    rotations = {tuple(b[k:] + b[:k]) for k in range(3)}
    return tuple(a) in rotations


@pytest.mark.parametrize("mode", [5, 6])
def test_strips_and_fans_decode_with_the_spec_winding(mode, tmp_path):
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    d = Doc(src)
    prim = d.js["meshes"][0]["primitives"][0]
    idx = [0, 1, 9, 10, 18, 17, 25, 26, 3]
    prim["mode"] = mode
    prim["indices"] = d.add(np.array(idx, "<u2"), "SCALAR", 5123, target=34963)
    faces = read_gltf(d.save(tmp_path / f"mode{mode}.gltf")).meshes[0].faces.tolist()
    spec = _spec_triangles(mode, idx)
    assert len(faces) == len(spec)
    assert all(_same_winding(list(f), list(s)) for f, s in zip(faces, spec, strict=True))


# -- mutant: the "same joint twice" check disabled -----------------------------------------


def test_check_rig_reports_a_vertex_that_lists_a_joint_twice():
    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [0, 1, 0]], [[0, 0, 0, 1]] * 2)
    joints = [[1, 1, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0]]
    weights = [[0.5, 0.5, 0, 0], [0.5, 0.5, 0, 0], [1.0, 0.0, 0.0, 0.0]]
    mesh = Mesh("m", np.eye(3), [[0, 1, 2]], joints, weights)
    rig = Rig("r", sk, Skin([0, 1], bind_inverses(sk)), [mesh])
    problems = check_rig(rig)
    assert problems == ["mesh 'm': 1 vertex listing the same joint twice"]


# -- mutant: the writer's quaternion continuity removed -------------------------------------


def test_written_rotation_keys_take_the_short_way_whatever_the_signs_given(tmp_path):
    sk = Skeleton(["a"], [-1], [[0, 0, 0]], [[0, 0, 0, 1]])
    angles = np.radians([0, 50, 100, 150, 200])
    keys = Rotation.from_euler("z", angles[:, None]).as_quat()
    keys[1::2] *= -1.0  # the same rotations, every other key in the far hemisphere
    clip = Animation("turn", [Channel(0, "rotation", np.arange(5.0), keys)])
    mesh = Mesh("m", np.eye(3), [[0, 1, 2]], np.zeros((3, 1), int), np.ones((3, 1)),
                normals=np.tile([0.0, 0.0, 1.0], (3, 1)))
    rig = Rig("r", sk, Skin([0], bind_inverses(sk)), [mesh], [clip])
    out = tmp_path / "r.glb"
    write_gltf(rig, out)
    js, data = _glb_json(out)
    acc = js["accessors"][js["animations"][0]["samplers"][0]["output"]]
    view = js["bufferViews"][acc["bufferView"]]
    q = np.frombuffer(data, "<f4", 4 * acc["count"], view["byteOffset"]).reshape(-1, 4)
    assert np.all(np.einsum("ij,ij->i", q[:-1], q[1:]) > 0)  # viewers slerp the short way
    # ... and each key is still the rotation it was given.
    assert np.allclose(np.abs(np.einsum("ij,ij->i", q, keys)), 1.0, atol=1e-6)


# -- mutant: the float32 weight residual dropped --------------------------------------------


def test_float32_weights_sum_to_one_within_half_an_ulp_of_the_largest():
    rng = np.random.default_rng(0)
    w = rng.random((20000, 4))
    w /= w.sum(axis=1, keepdims=True)
    w32 = _weights32(w)
    assert w32.dtype == np.dtype("<f4")
    # Rounding each weight separately misses 1 by up to about 5e-8; putting the float64
    # residual on the largest weight leaves at most half an ulp of a number below 1 (2^-25).
    assert np.abs(w32.astype(np.float64).sum(axis=1) - 1.0).max() <= 2.0**-25
    assert np.abs(w32.astype(np.float64) - w).max() < 1e-7


# -- crash: bake --normals with DQS/CoR on a mesh without normals --------------------------


@pytest.mark.parametrize("method", ["lbs", "dqs", "cor"])
def test_bake_normals_of_a_gltf_without_normals(method, tmp_path):
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    d = Doc(src)
    del d.js["meshes"][0]["primitives"][0]["attributes"]["NORMAL"]
    plain = d.save(tmp_path / "no_normals.gltf")
    out = tmp_path / "n.npz"
    r = run("bake", plain, "-o", out, "--method", method, "--normals", "--fps", "2")
    assert r.exit_code == 0, r.output
    n = read_npz(out)["normals"]
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)


def test_bake_normals_of_an_obj_without_vn(tmp_path):
    (tmp_path / "r.skeleton").write_text("-1 0 0 0 0 0 0 1\n0 0 1 0 0 0 0 1\n")
    (tmp_path / "r.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nsk 0 1\nsk 0 1\nsk 1 1\n"
                                    "sk 1 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
    for method in ("dqs", "cor"):
        out = tmp_path / f"{method}.npz"
        r = run("bake", tmp_path / "r.obj", "-o", out, "--method", method, "--normals")
        assert r.exit_code == 0, r.output
        assert read_npz(out)["normals"].shape[1:] == (4, 3)
