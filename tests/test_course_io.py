"""The course formats: .obj with sk lines, .skeleton, .animations, and the rig built from them."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest
from helpers.course import BAD, _animations, _obj, _skeleton
from helpers.course import reference as course_reference
from helpers.reference import scipy_world
from scipy.spatial.transform import Rotation

from skin2gltf import quat
from skin2gltf.errors import Skin2GltfError
from skin2gltf.evaluate import pose
from skin2gltf.io.animations import read_animations, write_animations
from skin2gltf.io.course import read_course_rig, write_course_rig
from skin2gltf.io.obj_sk import read_obj, write_obj
from skin2gltf.io.skeleton import read_skeleton, write_skeleton
from skin2gltf.rig import Mesh, Skeleton
from skin2gltf.skinning import rest_world, world_matrices


def put(folder: Path, name: str, text: str | bytes) -> Path:
    path = folder / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    return path


def unit_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def cube_obj(sk: bool = True) -> str:
    """A unit cube: 8 positions, 4 uvs, 6 face normals, 6 quads, two joints by height."""
    out = [f"v {x} {y} {z}" for z in (0, 1) for y in (0, 1) for x in (0, 1)]
    out += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    out += ["vn -1 0 0", "vn 1 0 0", "vn 0 -1 0", "vn 0 1 0", "vn 0 0 -1", "vn 0 0 1"]
    if sk:
        # Six pairs with unnormalised sums and zero padding, as in the course files.
        for i in range(8):
            z = i // 4
            out.append(f"sk 0 {2 - z} 1 {1 + z} 0 0 0 0 0 0 0 0")
    quads = [  # (corners 1-based, normal index)
        ((1, 5, 7, 3), 1),
        ((2, 4, 8, 6), 2),
        ((1, 2, 6, 5), 3),
        ((3, 7, 8, 4), 4),
        ((1, 3, 4, 2), 5),
        ((5, 6, 8, 7), 6),
    ]
    for corners, n in quads:
        out.append("f " + " ".join(f"{c}/{k + 1}/{n}" for k, c in enumerate(corners)))
    return "\n".join(out) + "\n"


# -- .skeleton ---------------------------------------------------------------------------------


def test_skeleton_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    sk = Skeleton(
        names=["hips", "spine 1", "head", "arm.L", "prop"],
        parents=[-1, 0, 1, 1, -1],
        translations=rng.normal(size=(5, 3)) * [1.0, 1e-7, 1e5],
        rotations=unit_quats(rng, 5),
    )
    path = tmp_path / "a.skeleton"
    write_skeleton(path, sk)
    back = read_skeleton(path)
    assert back.names == sk.names
    assert np.array_equal(back.parents, sk.parents)
    assert np.array_equal(back.translations, sk.translations)
    assert np.array_equal(back.rotations, sk.rotations)
    assert np.array_equal(back.scales, np.ones((5, 3)))


def test_skeleton_comments_names_crlf_and_normalisation(tmp_path: Path) -> None:
    text = (
        "\ufeff# a comment line\r\n"
        "\r\n"
        "-1 0 0 0 0 0 0 2   #  root bone \r\n"
        "   # indented comment\r\n"
        "0 1 2 3 0 3 0 4\r\n"
        "1 0 1 0 0 0 0 1 #\r\n"
    )
    sk = read_skeleton(put(tmp_path, "b.skeleton", text))
    assert sk.names == ["root bone", "joint_1", "joint_2"]
    assert sk.parents.tolist() == [-1, 0, 1]
    assert sk.translations.tolist() == [[0, 0, 0], [1, 2, 3], [0, 1, 0]]
    assert np.allclose(sk.rotations, [[0, 0, 0, 1], [0, 0.6, 0, 0.8], [0, 0, 0, 1]], atol=0)


def test_write_skeleton_refuses_scales_and_leaves_no_file(tmp_path: Path) -> None:
    sk = Skeleton(["a"], [-1], [[0, 0, 0]], [[0, 0, 0, 1]], scales=[[2, 2, 2]])
    path = tmp_path / "s.skeleton"
    with pytest.raises(Skin2GltfError, match=r"s\.skeleton: cannot write: joint 0 .* no scales"):
        write_skeleton(path, sk)
    assert list(tmp_path.iterdir()) == []


# -- .animations -------------------------------------------------------------------------------


def test_animations_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    key_t = rng.normal(size=(3, 4, 3))
    key_q = unit_quats(rng, 12).reshape(3, 4, 4)
    path = tmp_path / "a.animations"
    write_animations(path, key_t, key_q)
    assert len(path.read_text().splitlines()) == 12
    t, q = read_animations(path, 4)
    assert t.shape == (3, 4, 3) and q.shape == (3, 4, 4)
    assert np.array_equal(t, key_t)
    assert np.array_equal(q, key_q)


def test_animations_layout_is_key_major(tmp_path: Path) -> None:
    text = "# two joints, two keys\n0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n\n2 0 0 0 0 0 1\n3 0 0 0 0 2 0\n"
    t, q = read_animations(put(tmp_path, "k.animations", text), 2)
    assert t[:, :, 0].tolist() == [[0, 1], [2, 3]]
    assert q[1, 1].tolist() == [0, 0, 1, 0]


# -- .obj --------------------------------------------------------------------------------------


def test_cube_with_face_normals_splits_into_24_vertices(tmp_path: Path) -> None:
    d = read_obj(put(tmp_path, "cube.obj", cube_obj()), joint_count=2)
    assert d.positions.shape == (24, 3)
    assert d.faces.shape == (12, 3)
    assert np.unique(d.positions, axis=0).shape == (8, 3)
    assert np.array_equal(np.abs(d.normals).sum(axis=1), np.ones(24))
    # Every triangle's three vertices share the normal of its quad.
    assert np.all(d.normals[d.faces[:, 0]] == d.normals[d.faces[:, 1]])
    assert np.all(d.normals[d.faces[:, 0]] == d.normals[d.faces[:, 2]])
    # Split vertices carry the weights of their v line.
    low = d.positions[:, 2] == 0
    assert d.joints.shape == (24, 2)
    assert np.allclose(d.weights[low], [2 / 3, 1 / 3])
    assert np.allclose(d.weights[~low], [1 / 3, 2 / 3])
    assert np.array_equal(d.joints, np.tile([0, 1], (24, 1)))
    assert any("split 8 positions into 24 vertices" in n for n in d.notes)


def test_obj_round_trip_of_split_vertices_is_exact(tmp_path: Path) -> None:
    d = read_obj(put(tmp_path, "cube.obj", cube_obj()))
    mesh = Mesh("cube", d.positions, d.faces, d.joints, d.weights, d.normals, d.uvs)
    write_obj(tmp_path / "again.obj", mesh)
    e = read_obj(tmp_path / "again.obj")
    for name in ("positions", "faces", "normals", "uvs", "joints", "weights"):
        assert np.array_equal(getattr(e, name), getattr(d, name)), name
    assert e.notes == []


def test_obj_round_trip_of_a_built_mesh_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    v = 9
    n = rng.normal(size=(v, 3))
    w = rng.random(size=(v, 3)) + 0.01
    mesh = Mesh(
        "m",
        positions=rng.normal(size=(v, 3)),
        faces=[[0, 1, 2], [2, 1, 3], [4, 5, 6], [6, 7, 8], [8, 7, 0]],
        joints=np.array([rng.permutation(40)[:3] for _ in range(v)]),  # distinct in a row
        weights=w / w.sum(axis=1, keepdims=True),
        normals=n / np.linalg.norm(n, axis=1, keepdims=True),
        uvs=rng.integers(0, 64, size=(v, 2)) / 64.0,
    )
    write_obj(tmp_path / "m.obj", mesh)
    sk_lines = [s for s in (tmp_path / "m.obj").read_text().splitlines() if s.startswith("sk ")]
    assert all(len(s.split()) == 13 for s in sk_lines)  # padded to six pairs
    d = read_obj(tmp_path / "m.obj")
    for name in ("positions", "faces", "normals", "uvs", "joints", "weights"):
        assert np.array_equal(getattr(d, name), getattr(mesh, name)), name


def test_write_obj_keeps_more_than_six_influences(tmp_path: Path) -> None:
    w = np.full((3, 8), 1 / 8)
    mesh = Mesh("m", np.eye(3), [[0, 1, 2]], np.tile(np.arange(8), (3, 1)), w)
    write_obj(tmp_path / "m.obj", mesh)
    d = read_obj(tmp_path / "m.obj")
    assert np.array_equal(d.joints, mesh.joints) and np.array_equal(d.weights, w)
    assert d.normals is None and d.uvs is None


def test_obj_fans_polygons(tmp_path: Path) -> None:
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv -1 1 0\nf 1 2 3 4\nf 1 2 3 4 5\n"
    d = read_obj(put(tmp_path, "p.obj", text))
    assert d.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3], [0, 3, 4]]
    assert d.positions.shape == (5, 3)
    assert d.weights is None and d.joints is None


@pytest.mark.parametrize(
    ("corner", "has_uv", "has_normal"),
    [
        ("{i}", False, False),
        ("{i}/{i}", True, False),
        ("{i}//{i}", False, True),
        ("{i}/{i}/{i}", True, True),
    ],
)
def test_obj_corner_forms(tmp_path: Path, corner: str, has_uv: bool, has_normal: bool) -> None:
    text = "".join(f"v {i} 0 0\nvt 0.25 {i / 4}\nvn 0 0 3\n" for i in range(3))
    text += "f " + " ".join(corner.format(i=i) for i in (1, 2, 3)) + "\n"
    d = read_obj(put(tmp_path, "c.obj", text))
    assert d.faces.tolist() == [[0, 1, 2]]
    assert d.positions[:, 0].tolist() == [0, 1, 2]
    assert (d.uvs is not None) == has_uv
    assert (d.normals is not None) == has_normal
    if has_uv:
        assert d.uvs.tolist() == [[0.25, 1.0], [0.25, 0.75], [0.25, 0.5]]  # v flipped
    if has_normal:
        assert d.normals.tolist() == [[0, 0, 1]] * 3  # normalised


def test_obj_negative_indices_are_relative(tmp_path: Path) -> None:
    head = "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
    a = read_obj(put(tmp_path, "a.obj", head + "f 1/1/1 2/2/1 3/3/1\n"))
    b = read_obj(put(tmp_path, "b.obj", head + "f -3/-3/-1 -2/-2/-1 -1/-1/-1\n"))
    # Relative to the elements defined so far, not to the end of the file.
    c = read_obj(put(tmp_path, "c.obj", head + "f -3/-3/-1 -2/-2/-1 -1/-1/-1\nv 9 9 9\n"))
    for d in (b, c):
        assert np.array_equal(d.positions, a.positions)
        assert np.array_equal(d.uvs, a.uvs)
        assert np.array_equal(d.faces, a.faces)


def test_obj_vertices_in_v_line_order_and_unused_dropped(tmp_path: Path) -> None:
    text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 4 2 3\n"
    d = read_obj(put(tmp_path, "o.obj", text))
    assert d.positions[:, 0].tolist() == [1, 2, 3]
    assert d.faces.tolist() == [[2, 0, 1]]
    assert any("dropped 1 v line no face uses" in n for n in d.notes)


def test_sk_drops_zero_pairs_merges_repeats_and_renormalises(tmp_path: Path) -> None:
    text = (
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
        "sk 3 2 0 0 5 6 0 0 0 0 0 0\n"
        "sk 0 0 0 0 0 0 0 0 0 0 7 0.5\n"
        "sk 1 1 2 1 1 2\n"
        "f 1 2 3\n"
    )
    d = read_obj(put(tmp_path, "w.obj", text), joint_count=8)
    assert d.joints.tolist() == [[3, 5], [7, 0], [1, 2]]
    assert d.weights.tolist() == [[0.25, 0.75], [1.0, 0.0], [0.75, 0.25]]
    assert any("renormalised the weights of 3 sk lines" in n for n in d.notes)


def test_obj_ignores_other_keywords(tmp_path: Path) -> None:
    text = (
        "mtllib m.mtl\no thing\ng group\ns 1\nusemtl skin\nvp 0.5\nl 1 2\nfrobnicate 1 2 3\n"
        "v 0 0 0 # trailing comment\nv 1 0 0 1\nv 0 1 0 0.5 0.5 0.5\nf 1 2 3\ns off\n"
    )
    d = read_obj(put(tmp_path, "k.obj", text))
    assert d.positions.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


# -- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("reader", "name", "text", "line", "message"),
    [case[1:] for case in BAD],
    ids=[case[0] for case in BAD],
)
def test_bad_input_names_file_and_line(
    tmp_path: Path, reader, name: str, text: str | bytes, line: int, message: str
) -> None:
    path = put(tmp_path, name, text)
    with pytest.raises(Skin2GltfError) as info:
        reader(path)
    assert str(info.value) == f"{path}:{line}: {message}"


@pytest.mark.parametrize("reader", [_skeleton, _animations, _obj])
def test_missing_file(tmp_path: Path, reader) -> None:
    path = tmp_path / "nope.txt"
    with pytest.raises(Skin2GltfError) as info:
        reader(path)
    assert str(info.value) == f"{path}: cannot read: {os.strerror(errno.ENOENT)}"


def test_path_is_reported_as_given(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    put(tmp_path, "rel.skeleton", "-1 0 0 0 0 0 0\n")
    with pytest.raises(Skin2GltfError, match=r"^rel\.skeleton:1: expected 8 fields"):
        read_skeleton("rel.skeleton")


# -- the course rig ----------------------------------------------------------------------------


def chain_files(folder: Path, name: str = "chain", keys: bool = True) -> Path:
    """A Z-up chain of 3 joints along +z with a strip of quads around it."""
    skel = "-1 0 0 0 0 0 0 1 # root\n0 0 0 1 0 0 0 1 # mid\n1 0 0 1 0 0 0 1 # tip\n"
    put(folder, f"{name}.skeleton", skel)
    lines = []
    for k in range(5):
        z = k / 2
        lines += [f"v -0.1 0 {z}", f"v 0.1 0 {z}"]
    for k in range(5):
        w1 = min(k / 2, 1.0) if k <= 2 else 0.0
        j = (0, 1) if k <= 2 else (1, 2)
        w = (1 - w1, w1) if k <= 2 else (1 - (k - 2) / 2, (k - 2) / 2)
        lines += [f"sk {j[0]} {w[0]} {j[1]} {w[1]} 0 0 0 0 0 0 0 0"] * 2
    for k in range(4):
        a = 2 * k + 1
        lines.append(f"f {a} {a + 1} {a + 3} {a + 2}")
    put(folder, f"{name}.obj", "\n".join(lines) + "\n")
    if keys:
        rest = "0 0 0 0 0 0 1\n0 0 1 0 0 0 1\n0 0 1 0 0 0 1\n"
        bent = "0 0 0 0 0 0 1\n0 0 1 0.7071067811865476 0 0 0.7071067811865476\n0 0 1 0 0 0 1\n"
        put(folder, f"{name}.animations", rest + bent)
    return folder / f"{name}.obj"


def chain_pose(obj: Path, angle: float) -> np.ndarray:
    """The chain of :func:`chain_files` with joint 1 (and its child) turned by ``angle`` about x
    through (0, 0, 1), in closed form from the file's text: a vertex goes to
    ``(1 - w) p + w (R (p - c) + c)`` with ``w`` its weight on joints 1 and 2; then Z-up maps
    to Y-up as (x, z, -y)."""
    p, w = [], []
    for line in obj.read_text().splitlines():
        f = line.split()
        if f[0] == "v":
            p.append([float(x) for x in f[1:4]])
        elif f[0] == "sk":
            pairs = dict(zip(f[1::2], f[2::2], strict=True))
            w.append(float(pairs.get("1", 0)) + float(pairs.get("2", 0)))
    p, w = np.array(p), np.array(w)[:, None]
    c = np.array([0.0, 0.0, 1.0])
    ca, sa = np.cos(angle), np.sin(angle)
    d = p - c
    turned = c + np.column_stack([d[:, 0], ca * d[:, 1] - sa * d[:, 2],
                                  sa * d[:, 1] + ca * d[:, 2]])
    out = (1 - w) * p + w * turned
    return np.column_stack([out[:, 0], out[:, 2], -out[:, 1]])


def test_course_rig_from_sidecars(tmp_path: Path) -> None:
    obj = chain_files(tmp_path)
    rig = read_course_rig(obj)
    assert rig.name == "chain" and rig.meshes[0].name == "chain"
    assert rig.skeleton.names == ["root", "mid", "tip"]
    assert rig.skins[0].joints.tolist() == [0, 1, 2]
    assert [a.name for a in rig.animations] == ["chain"]
    assert rig.animations[0].duration == 2.0  # loop: keys 0 1 0, one second apart
    # The keys 0 (rest), 1 (90 degrees), then back to 0 for the loop: at t the angle is
    # 90 t degrees up to 1 s, then 90 (2 - t); slerp of one axis is linear in the angle.
    times = [0.0, 0.25, 1.0, 1.5]
    got = pose(rig, rig.animations[0], times)[0]
    for t, g in zip(times, got, strict=True):
        angle = np.pi / 2 * (t if t <= 1 else 2 - t)
        assert np.allclose(g, chain_pose(obj, angle), atol=1e-12), t


def test_course_rig_with_rotated_rest_joints_binds_and_poses_like_the_files(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    sk = Skeleton(["a", "b", "c"], [-1, 0, 1], rng.normal(size=(3, 3)), unit_quats(rng, 3))
    w = rng.random(size=(4, 3))
    mesh = Mesh(
        "m",
        rng.normal(size=(4, 3)),
        [[0, 1, 2], [0, 2, 3]],
        np.tile([0, 1, 2], (4, 1)),
        w / w.sum(axis=1, keepdims=True),
    )
    write_course_rig(tmp_path, "r", sk, mesh)
    rig = read_course_rig(tmp_path / "r.obj", playback="pingpong", up="y")
    assert rig.animations == []  # no .animations file: the bind pose
    # The bind inverses are the inverse rest frames, by scipy forward kinematics.
    assert np.allclose(rig.skins[0].inverse_binds, np.linalg.inv(scipy_world(sk)), atol=1e-12)
    # Keys that turn every joint away from its rotated rest: positions as an independent
    # evaluation of the files' text gives them (test_course_e2e.reference).
    keys = []
    for _ in range(3):
        kq = unit_quats(rng, 3)
        kt = sk.translations + rng.normal(scale=0.1, size=(3, 3))
        keys += [" ".join(repr(float(x)) for x in (*kt[i], *kq[i])) for i in range(3)]
    put(tmp_path, "r.animations", "\n".join(keys) + "\n")
    rig = read_course_rig(tmp_path / "r.obj", playback="pingpong", up="y")
    times = [0.0, 0.4, 1.5, 2.7, 3.5]
    want = course_reference(tmp_path / "r.obj", times, playback="pingpong", up="y")
    assert np.allclose(pose(rig, rig.animations[0], times)[0], want, atol=1e-9)


def test_write_course_rig_round_trip(tmp_path: Path) -> None:
    rig = read_course_rig(chain_files(tmp_path), up="y")
    mesh = rig.meshes[0]
    key_t, key_q = read_animations(tmp_path / "chain.animations", 3)
    out = tmp_path / "out"
    out.mkdir()
    written = write_course_rig(out, "copy", rig.skeleton, mesh, key_t, key_q)
    assert [p.name for p in written] == ["copy.obj", "copy.skeleton", "copy.animations"]
    again = read_course_rig(out / "copy.obj", up="y")
    assert np.array_equal(again.meshes[0].positions, mesh.positions)
    assert np.array_equal(again.meshes[0].weights, mesh.weights)
    assert np.array_equal(again.meshes[0].joints, mesh.joints)
    assert np.array_equal(again.skins[0].inverse_binds, rig.skins[0].inverse_binds)
    t2, q2 = read_animations(out / "copy.animations", 3)
    assert np.array_equal(t2, key_t) and np.array_equal(q2, key_q)


def test_up_z_maps_a_z_chain_to_y(tmp_path: Path) -> None:
    obj = chain_files(tmp_path)
    rig = read_course_rig(obj, up="z")
    joints_world = rest_world(rig.skeleton)[:, :3, 3]
    assert np.allclose(joints_world, [[0, 0, 0], [0, 1, 0], [0, 2, 0]], atol=1e-12)
    mesh = rig.meshes[0]
    assert np.allclose(mesh.positions[:, 2], 0.0, atol=1e-12)
    assert np.allclose(np.sort(mesh.positions[:, 1])[[0, -1]], [0.0, 2.0], atol=1e-12)
    # The rest vertices are the v lines mapped (x, z, -y); the bend about the file's x axis
    # then bends the chain in the y-z plane.
    assert np.allclose(mesh.positions, chain_pose(obj, 0.0), atol=1e-12)
    (p1,) = pose(rig, rig.animations[0], [1.0])
    assert np.allclose(p1[0], chain_pose(obj, np.pi / 2), atol=1e-12)


def test_course_rig_explicit_paths_and_options(tmp_path: Path) -> None:
    chain_files(tmp_path, "chain")
    obj = tmp_path / "chain.obj"
    walk = tmp_path / "walk.animations"
    walk.write_bytes((tmp_path / "chain.animations").read_bytes())
    rig = read_course_rig(
        obj,
        skeleton_path=tmp_path / "chain.skeleton",
        animations_path=walk,
        seconds_per_key=0.5,
        playback="once",
        interpolation="step",
        root_motion=[0, 0, 2],
        name="hero",
        up="y",
    )
    assert rig.name == "hero" and rig.meshes[0].name == "chain"
    clip = rig.animations[0]
    assert clip.name == "walk" and clip.duration == 0.5
    assert {c.interpolation for c in clip.channels} == {"STEP"}
    root_t = next(c for c in clip.channels if c.node == 0 and c.path == "translation")
    assert root_t.values.tolist() == [[0, 0, 0], [0, 0, 2]]


def test_course_rig_errors(tmp_path: Path) -> None:
    obj = chain_files(tmp_path, keys=False)
    assert read_course_rig(obj).animations == []
    with pytest.raises(Skin2GltfError) as info:
        read_course_rig(obj, animations_path=tmp_path / "walk.animations")
    assert str(info.value).startswith(f"{tmp_path / 'walk.animations'}: cannot read: ")
    with pytest.raises(Skin2GltfError, match="--up: 'x' is not one of y, z"):
        read_course_rig(obj, up="x")
    with pytest.raises(Skin2GltfError, match="--playback"):
        read_course_rig(obj, playback="bounce")
    with pytest.raises(Skin2GltfError, match="--interpolation"):
        read_course_rig(obj, interpolation="cubic")
    with pytest.raises(Skin2GltfError) as info:
        read_course_rig(tmp_path / "nothing.obj")
    assert str(info.value).startswith(f"{tmp_path / 'nothing.obj'}: cannot read: ")
    lone = put(tmp_path, "lone.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(Skin2GltfError) as info:
        read_course_rig(lone)
    assert str(info.value).startswith(f"{tmp_path / 'lone.skeleton'}: cannot read: no such file")
    put(tmp_path, "lone.skeleton", "-1 0 0 0 0 0 0 1\n")
    bare = read_course_rig(lone)  # no sk lines: no weights yet, said in the notes
    assert bare.meshes[0].weights.shape == (3, 0)
    assert f"{lone}: no sk lines: the mesh has no skinning weights" in bare.notes
    # sk joints are checked against the skeleton's joint count.
    put(tmp_path, "lone.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 0 1\nsk 0 1\nsk 1 1\nf 1 2 3\n")
    with pytest.raises(Skin2GltfError) as info:
        read_course_rig(lone)
    assert str(info.value) == f"{lone}:6: sk: joint 1 is out of range 0..0"
    # An animations file for another skeleton.
    put(tmp_path, "chain.animations", "0 0 0 0 0 0 1\n" * 4)
    with pytest.raises(Skin2GltfError, match=r"chain\.animations:4: end of file: 4 pose lines"):
        read_course_rig(obj)


def test_write_course_rig_is_all_or_nothing(tmp_path: Path) -> None:
    sk = Skeleton(["a"], [-1], [[0, 0, 0]], [[0, 0, 0, 1]])
    mesh = Mesh("m", np.eye(3), [[0, 1, 2]], np.zeros((3, 1)), np.ones((3, 1)))
    with pytest.raises(Skin2GltfError, match=r"x\.animations: cannot write: key poses"):
        write_course_rig(tmp_path, "x", sk, mesh, np.zeros((2, 2, 3)), np.zeros((2, 2, 4)))
    with pytest.raises(Skin2GltfError, match=r"x\.obj: cannot write: .* joint beyond the 1"):
        write_course_rig(tmp_path, "x", sk, Mesh("m", np.eye(3), [[0, 1, 2]], [[1]] * 3, [[1]] * 3))
    assert list(tmp_path.iterdir()) == []
    paths = write_course_rig(tmp_path, "x", sk, mesh)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.obj", "x.skeleton"]
    assert paths == [tmp_path / "x.obj", tmp_path / "x.skeleton"]
    assert quat.IDENTITY.tolist() == read_skeleton(tmp_path / "x.skeleton").rotations[0].tolist()


def test_obj_without_sk_lines_gets_heat_weights(tmp_path: Path) -> None:
    from skin2gltf.generate import cylinder
    from skin2gltf.io.load import load_rig

    rig = cylinder(segments=8, rings=9)
    mesh = rig.meshes[0]
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.positions.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces.tolist()]
    obj = put(tmp_path, "tube.obj", "\n".join(lines) + "\n")
    from skin2gltf.io.skeleton import write_skeleton

    write_skeleton(tmp_path / "tube.skeleton", rig.skeleton)
    loaded = load_rig(obj, up="y")  # the generated cylinder is already stood upright
    w = loaded.meshes[0].weights
    assert w.shape[1] >= 1 and np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    base = loaded.meshes[0].positions[:, 1] < 0.1
    top = loaded.meshes[0].positions[:, 1] > 3.9
    j = loaded.meshes[0].joints
    # The base follows joint 0's bone, the tip joint 1's (the bone from joint 1 to joint 2).
    assert np.all(j[base, 0] == 0) and np.all(j[top, 0] == 1)


def test_frame_comments_anywhere_read_the_same(tmp_path: Path) -> None:
    """`# frame N` before each key block (and comments between joints) change nothing."""
    rng = np.random.default_rng(9)
    kt = rng.normal(size=(3, 2, 3))
    kq = unit_quats(rng, 6).reshape(3, 2, 4)
    plain = put(tmp_path, "plain.animations",
                "".join(" ".join(repr(float(x)) for x in (*kt[k, j], *kq[k, j])) + "\n"
                        for k in range(3) for j in range(2)))
    lines = []
    for k in range(3):
        lines.append(f"# frame {k}")
        for j in range(2):
            lines.append(" ".join(repr(float(x)) for x in (*kt[k, j], *kq[k, j])) + f"  # j{j}")
            lines.append("   # between joints")
    commented = put(tmp_path, "commented.animations", "\n".join(lines) + "\n")
    t0, q0 = read_animations(plain, 2)
    t1, q1 = read_animations(commented, 2)
    assert np.array_equal(t0, kt) and np.array_equal(t1, t0) and np.array_equal(q1, q0)
    skel = put(tmp_path, "s.skeleton", "# header\n-1 0 0 0 0 0 0 1 # root\n\n# the arm\n"
               "0 1 0 0 0 0 0 1 # arm\n# trailer\n")
    sk = read_skeleton(skel)
    assert sk.names == ["root", "arm"] and sk.parents.tolist() == [-1, 0]


def _chain3(names=("a", "b", "c")) -> Skeleton:
    return Skeleton(list(names), [-1, 0, 1], np.zeros((3, 3)), np.tile([0, 0, 0, 1.0], (3, 1)))


def test_writers_refuse_what_the_course_formats_cannot_hold_with_these_messages() -> None:
    from skin2gltf.io.animations import format_animations
    from skin2gltf.io.skeleton import format_skeleton

    scaled = _chain3()
    scaled.scales[2] = [1, 2, 1]
    nan_t, inf_q = _chain3(), _chain3()
    nan_t.translations[1, 2] = np.nan
    inf_q.rotations[1, 2] = np.inf
    cases = [
        (scaled, "joint 2 ('c') has scale [1.0, 2.0, 1.0]: the .skeleton format has no scales"),
        (nan_t, "skeleton translations: NaN or infinity cannot be written"),
        (inf_q, "skeleton rotations: NaN or infinity cannot be written"),
        (_chain3(("a", "b\nx", "c")), "joint 1: name 'b\\nx' contains a line break"),
        (_chain3(("a", "b", "c\r")), "joint 2: name 'c\\r' contains a line break"),
    ]
    for sk, message in cases:
        with pytest.raises(Skin2GltfError) as e:
            format_skeleton(sk)
        assert str(e.value) == message
    t, q = np.zeros((2, 3, 3)), np.tile([0, 0, 0, 1.0], (2, 3, 1))
    nan_kt, inf_kq = t.copy(), q.copy()
    nan_kt[1, 1, 0], inf_kq[0, 2, 3] = np.nan, np.inf
    one_zero = q.copy()
    one_zero[1, 2] = 0.0  # one joint of one key, the others unit
    shapes = "key poses must be (K, J, 3) and (K, J, 4), not "
    cases = [
        ((t[0], q), shapes + "(3, 3) and (2, 3, 4)"),
        ((t[..., :2], q), shapes + "(2, 3, 2) and (2, 3, 4)"),
        ((t, q[:, :2]), shapes + "(2, 3, 3) and (2, 2, 4)"),
        ((np.zeros((0, 3, 3)), np.zeros((0, 3, 4))), "no keyframes to write"),
        ((np.zeros((2, 0, 3)), np.zeros((2, 0, 4))), "no keyframes to write"),
        ((t, np.zeros((2, 3, 4))), "a key rotation is a zero quaternion"),
        ((t, one_zero), "a key rotation is a zero quaternion"),
        ((nan_kt, q), "key translations: NaN or infinity cannot be written"),
        ((t, inf_kq), "key rotations: NaN or infinity cannot be written"),
    ]
    for args, message in cases:
        with pytest.raises(Skin2GltfError) as e:
            format_animations(*args)
        assert str(e.value) == message
    # Integer input is written as floats, like any other.
    assert format_animations(np.zeros((1, 1, 3), dtype=int), [[[0, 0, 0, 1]]]) == \
        "0.0 0.0 0.0 0.0 0.0 0.0 1.0\n"
    one = _chain3()
    one.rotations[:] = [0, 0, 0, 1]
    assert format_skeleton(one).splitlines()[2] == "1 0.0 0.0 0.0 0.0 0.0 0.0 1.0 # c"


def test_course_readers_one_joint_no_joint_and_bad_translation_tokens() -> None:
    from skin2gltf.io.animations import parse_animations
    from skin2gltf.io.skeleton import parse_skeleton

    t, q = parse_animations("0 0 0 0 0 0 1\n1 2 3 0 0 0 1\n", "a.animations", 1)
    assert t.tolist() == [[[0, 0, 0]], [[1, 2, 3]]] and q[:, 0, 3].tolist() == [1, 1]
    cases = [
        (lambda: parse_animations("0 0 0 0 0 0 1\n", "a.animations", 0),
         "a.animations: joint count 0 is less than 1"),
        (lambda: parse_animations("0 x 0 0 0 0 1\n", "a.animations", 1),
         "a.animations:1: py: 'x' is not a number"),
        (lambda: parse_skeleton("-1 0 y 0 0 0 0 1\n", "a.skeleton"),
         "a.skeleton:1: py: 'y' is not a number"),
    ]
    for call, message in cases:
        with pytest.raises(Skin2GltfError) as e:
            call()
        assert str(e.value) == message


# -- a Z-up rig's root rotation keys are turned with it --------------------------------------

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
