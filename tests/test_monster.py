"""The bundled monster: structure, mesh, weights, determinism and the walk cycle."""

import re

import numpy as np
import pytest
from helpers import reference
from helpers.reference import scipy_world
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skin2gltf.errors import Skin2GltfError
from skin2gltf.monster import DUTY, KEYS, LEGS, WALK_DISTANCE, monster, monster_parts

SPK = 0.25
FPS = 64


@pytest.fixture(scope="module")
def parts():
    return monster_parts()


@pytest.fixture(scope="module")
def rig():
    return monster(seconds_per_key=SPK)


@pytest.fixture(scope="module")
def walk(rig):
    """Skinned positions (F, V, 3) of one loop sampled at FPS, and the sample times."""
    t = np.arange(round(rig.animations[0].duration * FPS) + 1) / FPS
    return t, independent_pose(rig, rig.animations[0], t)


def independent_pose(rig, clip, t):
    """(F, V, 3) by tests/helpers/reference.py (scipy FK and slerp, the bind pose from the rest
    frames, LBS vertex by vertex): the walk's design is judged without our own skinning."""
    skin, m = rig.skins[0], rig.meshes[0]
    joints = np.asarray(skin.joints)
    rest = reference.world_frames(rig.skeleton, None, [0.0])[0]
    mats = reference.skin_matrices(reference.world_frames(rig.skeleton, clip, t), joints,
                                   np.linalg.inv(rest[joints]))
    return reference.lbs(m.positions, m.joints, m.weights, mats)


def _paw_vertices(rig, leg):
    names = np.array(rig.skeleton.names)
    heaviest = names[rig.meshes[0].joints[:, 0]]
    return np.isin(heaviest, [f"leg_{leg}_foot", f"leg_{leg}_toe"])


def test_counts(parts):
    sk, mesh, kt, kq = parts
    n = len(sk)
    assert n >= 20
    assert 5000 <= mesh.positions.shape[0] < 20000
    assert kt.shape == (KEYS, n, 3) and kq.shape == (KEYS, n, 4) and KEYS >= 8
    assert mesh.joints.shape == mesh.weights.shape == (mesh.positions.shape[0], 6)
    influences = np.count_nonzero(mesh.weights, axis=1)
    assert mesh.max_influences == 6
    assert np.count_nonzero(influences >= 4) > 100
    # Rigid pieces and mid-bone vertices have fewer: the count rises near joints.
    assert np.count_nonzero(influences <= 2) > 1000


def test_names_are_descriptive_and_make_a_monster(parts):
    sk = parts[0]
    names = sk.names
    assert len(set(names)) == len(names)
    assert all(re.fullmatch(r"[a-z0-9_]+", n) for n in names)
    parent = {n: (names[p] if p >= 0 else None) for n, p in zip(names, sk.parents, strict=True)}
    assert parent["jaw"] == "head"
    assert sum(n.startswith("neck") for n in names) >= 1
    assert sum(n.startswith("spine") for n in names) >= 2
    tail = [n for n in names if n.startswith("tail_")]
    assert len(tail) >= 4
    for a, b in zip(tail[:-1], tail[1:], strict=True):
        assert parent[b] == a
    legs = {n.rsplit("_", 1)[0] for n in names if n.startswith("leg_")}
    assert len(legs) >= 4
    for leg in legs:
        assert sum(n.startswith(leg + "_") for n in names) >= 3
    assert legs == {f"leg_{leg}" for leg in LEGS}


def test_parts_are_z_up_standing_on_the_ground_facing_minus_y(parts):
    """The course files' convention: z up, facing -y, left +x."""
    sk, mesh = parts[0], parts[1]
    world = scipy_world(sk)[:, :3, 3]
    p = mesh.positions
    assert p[:, 2].min() >= 0.0
    assert p[:, 2].min() < 0.005
    length = np.ptp(p[:, 1])
    assert 1.0 <= length <= 3.0
    assert np.ptp(p[:, 1]) > np.ptp(p[:, 0]) and np.ptp(p[:, 1]) > np.ptp(p[:, 2])
    ji = {n: i for i, n in enumerate(sk.names)}
    assert world[ji["head"], 1] < world[ji["hips"], 1] < world[ji["tail_4"], 1]
    assert world[ji["head"], 2] > world[ji["hips"], 2]
    assert world[ji["leg_front_left_foot"], 0] > 0 > world[ji["leg_front_right_foot"], 0]


def test_rig_stands_on_the_ground_facing_plus_z(parts):
    """monster() is the parts stood upright in glTF's Y-up frame, facing +z."""
    rig = monster()
    world = scipy_world(rig.skeleton)[:, :3, 3]
    p = rig.meshes[0].positions
    assert p[:, 1].min() >= 0.0
    assert p[:, 1].min() < 0.005
    assert np.ptp(p[:, 2]) > np.ptp(p[:, 0]) and np.ptp(p[:, 2]) > np.ptp(p[:, 1])
    ji = {n: i for i, n in enumerate(rig.skeleton.names)}
    assert world[ji["head"], 2] > world[ji["hips"], 2] > world[ji["tail_4"], 2]
    # Left is +x when facing +z with y up.
    assert world[ji["leg_front_left_foot"], 0] > 0 > world[ji["leg_front_right_foot"], 0]
    for leg in LEGS:
        assert p[_paw_vertices(rig, leg), 1].min() < 0.005
    # The rest mesh is the Z-up mesh turned: (x, y, z) -> (x, z, -y).
    z_up = parts[1].positions
    assert np.array_equal(p, np.column_stack([z_up[:, 0], z_up[:, 2], -z_up[:, 1]]))


def test_weights_normalised_sorted_and_bounded(parts):
    sk, mesh = parts[0], parts[1]
    w, j = mesh.weights, mesh.joints
    assert np.all(w >= 0.0)
    assert np.all(w.sum(axis=1) == 1.0)
    assert np.all(w.astype(np.float32).sum(axis=1, dtype=np.float32) == 1.0)
    assert np.all(np.diff(w, axis=1) <= 0.0)
    assert np.all(j[w == 0.0] == 0)
    assert np.all(w[w > 0.0] >= 1e-3)
    assert j.min() >= 0 and j.max() < len(sk)
    # Nothing is bound to the ground root.
    assert not np.any((j == 0) & (w > 0.0))


def test_weights_blend_across_a_knee(parts):
    sk, mesh = parts[0], parts[1]
    ji = {n: i for i, n in enumerate(sk.names)}
    upper, lower = ji["leg_hind_left_upper"], ji["leg_hind_left_lower"]
    knee = scipy_world(sk)[lower, :3, 3]
    near = np.linalg.norm(mesh.positions - knee, axis=1) < 0.12
    near &= np.isin(mesh.joints[:, 0], [upper, lower])
    w_upper = np.where(mesh.joints == upper, mesh.weights, 0.0).sum(axis=1)[near]
    w_lower = np.where(mesh.joints == lower, mesh.weights, 0.0).sum(axis=1)[near]
    assert near.sum() > 20
    assert np.all((w_upper > 0.05) & (w_lower > 0.05))


def test_deterministic_and_snapped(parts):
    again = monster_parts()
    sk, mesh, kt, kq = parts
    sk2, mesh2, kt2, kq2 = again
    assert sk.names == sk2.names
    for a, b in [
        (sk.parents, sk2.parents), (sk.translations, sk2.translations),
        (mesh.positions, mesh2.positions), (mesh.faces, mesh2.faces),
        (mesh.joints, mesh2.joints), (mesh.weights, mesh2.weights),
        (mesh.normals, mesh2.normals), (mesh.uvs, mesh2.uvs), (kt, kt2), (kq, kq2),
    ]:
        assert a.dtype == b.dtype and np.array_equal(a, b)
    # Values sit on binary grids, so they survive float32 export exactly.
    for a in (mesh.positions, mesh.uvs, kt):
        assert np.array_equal(a, a.astype(np.float32))
        assert np.array_equal(a * 2.0**20, np.round(a * 2.0**20))
    assert np.array_equal(mesh.weights * 2.0**16, np.round(mesh.weights * 2.0**16))


def test_faces_closed_outward_and_not_degenerate(parts):
    mesh = parts[1]
    p, f = mesh.positions, mesh.faces
    v = p.shape[0]
    assert f.min() >= 0 and f.max() < v
    assert np.array_equal(np.unique(f), np.arange(v))
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    cross = np.cross(b - a, c - a)
    assert np.linalg.norm(cross, axis=1).min() > 1e-9
    # Welded by position, every piece is closed and consistently oriented: each directed edge
    # appears once and its reverse once.
    _, weld = np.unique(p, axis=0, return_inverse=True)
    wf = weld.reshape(-1)[f]
    edges = np.concatenate([wf[:, [0, 1]], wf[:, [1, 2]], wf[:, [2, 0]]])
    key = edges[:, 0] * v + edges[:, 1]
    assert np.unique(key).size == key.size
    assert np.all(np.isin(edges[:, 1] * v + edges[:, 0], key))
    # Each connected piece encloses a positive volume: the winding is outward.
    src = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    dst = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    count, label = connected_components(coo_matrix((np.ones(src.size), (src, dst)), (v, v)))
    assert count >= 10
    tetra = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    volume = np.bincount(label[f[:, 0]], tetra, minlength=count)
    assert np.all(volume > 0.0)


def test_normals_unit_and_outward_and_uvs_in_range(parts):
    mesh = parts[1]
    n = mesh.normals
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    f = mesh.faces
    p = mesh.positions
    fn = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    vn = n[f[:, 0]] + n[f[:, 1]] + n[f[:, 2]]
    assert np.all(np.sum(fn * vn, axis=1) > 0.0)
    assert mesh.uvs.min() >= 0.0 and mesh.uvs.max() <= 1.0


def test_rig_skin_and_clip(rig, parts):
    sk = rig.skeleton
    assert np.array_equal(rig.skins[0].joints, np.arange(len(sk)))
    # Bound at rest: the inverse of the rest frames, composed here with scipy.
    assert np.allclose(rig.skins[0].inverse_binds, np.linalg.inv(scipy_world(sk)), atol=1e-12)
    clip = rig.animations[0]
    assert clip.name == "walk"
    assert clip.key_count == KEYS + 1
    assert clip.duration == pytest.approx(KEYS * SPK)
    # The last key is a pose of its own, not a copy of the first.
    kq = parts[3]
    assert not np.allclose(np.abs(np.sum(kq[0] * kq[-1], axis=-1)), 1.0)
    assert np.allclose(np.linalg.norm(kq, axis=-1), 1.0, atol=1e-12)
    ping = monster(seconds_per_key=0.5, playback="pingpong", interpolation="step")
    assert ping.animations[0].duration == pytest.approx(2 * (KEYS - 1) * 0.5)
    assert {c.interpolation for c in ping.animations[0].channels} == {"STEP"}
    with pytest.raises(Skin2GltfError, match="--playback"):
        monster(playback="backwards")


def test_walk_loops_without_a_pop(rig, walk):
    t, p = walk
    step = np.linalg.norm(np.diff(p, axis=0), axis=2).max(axis=1)
    segment = np.minimum((t[:-1] / SPK + 1e-9).astype(int), KEYS - 1)
    per_segment = np.array([step[segment == k].max() for k in range(KEYS)])
    # The wrap (last key blending into the first) moves no more than other segments do.
    assert per_segment[-1] <= 2.0 * np.median(per_segment)
    # Pose-to-pose at the keys themselves, wrap included.
    keys = p[:: int(SPK * FPS)]
    assert keys.shape[0] == KEYS + 1
    key_step = np.linalg.norm(np.diff(keys, axis=0), axis=2).max(axis=1)
    assert key_step[-1] <= 2.0 * np.median(key_step)
    assert np.allclose(p[0], p[-1], atol=1e-9)  # the loop closes
    assert np.median(key_step) > 0.02  # and it does move


def test_walk_feet_touch_the_ground_and_alternate(rig, walk):
    _, p = walk
    assert p[:, :, 1].min() > -0.005
    low = {leg: p[:, _paw_vertices(rig, leg), 1].min(axis=1) for leg in LEGS}
    down = {leg: low[leg] < 0.005 for leg in LEGS}
    lifted = {leg: low[leg] > 0.02 for leg in LEGS}
    for leg in LEGS:
        assert down[leg].mean() > 0.5 * DUTY and lifted[leg].mean() > 0.5 * (1.0 - DUTY)
        assert low[leg].max() > 0.04
    # A trot: the diagonal pairs move together, the two pairs alternate.
    assert np.mean(lifted["front_left"] == lifted["hind_right"]) > 0.95
    assert np.mean(lifted["front_right"] == lifted["hind_left"]) > 0.95
    assert not np.any(lifted["front_left"] & lifted["front_right"])
    assert np.all(sum(down[leg].astype(int) for leg in LEGS) >= 2)


def test_walk_moves_tail_head_and_jaw(rig):
    sk = rig.skeleton
    ji = {n: i for i, n in enumerate(sk.names)}
    t = np.arange(KEYS) * SPK
    world = reference.world_frames(sk, rig.animations[0], t)[:, :, :3, 3]
    assert np.ptp(world[:, ji["tail_6"], 0]) > 0.1  # the tail sways
    assert np.ptp(world[:, ji["head"], 1]) > 0.01  # the head bobs
    head = reference.world_frames(sk, rig.animations[0], t)[:, ji["head"]]
    jaw = reference.world_frames(sk, rig.animations[0], t)[:, ji["jaw"]]
    jaw_in_head = np.linalg.inv(head) @ jaw
    opening = np.degrees(np.arccos(np.clip(jaw_in_head[:, 1, 1], -1, 1)))
    assert opening.min() < 1.0 and opening.max() > 15.0


def test_root_motion_keeps_planted_feet_still():
    rig = monster(seconds_per_key=SPK, root_motion=(0.0, 0.0, WALK_DISTANCE))
    clip = rig.animations[0]
    t = np.arange(round(clip.duration * FPS) + 1) / FPS
    p = independent_pose(rig, clip, t)
    assert p[-1, :, 2].mean() - p[0, :, 2].mean() == pytest.approx(WALK_DISTANCE)
    for leg in LEGS:
        paw = p[:, _paw_vertices(rig, leg)]
        planted = paw[:, :, 1].min(axis=1) < 0.002
        z = paw[planted, :, 2].min(axis=1)
        # Within one stance (one run of planted samples) the paw stays put.
        runs = np.split(z, np.flatnonzero(np.diff(np.flatnonzero(planted)) > 1) + 1)
        assert max(np.ptp(r) for r in runs if r.size) < 0.03
