"""Quality metrics: welding, closedness, volume, edge ratios, flips, cylinder detection."""

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import reference
from scipy.spatial.transform import Rotation

from skin2gltf import geometry, quality
from skin2gltf.generate import cylinder
from skin2gltf.monster import monster
from skin2gltf.rig import Animation, Channel


def test_weld_merges_coincident_positions_in_first_appearance_order():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1e-12], [1, 0, 0], [2, 0, 0]], dtype=float)
    index, welded = geometry.weld(p)
    assert index.tolist() == [0, 1, 0, 1, 2]
    assert np.allclose(welded, [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    index, _ = geometry.weld(p, tolerance=1.5)
    assert len(set(index.tolist())) == 1


def test_closed_needs_caps_and_consistent_winding():
    capped = cylinder(caps=True).meshes[0]
    assert geometry.is_closed(capped.positions, capped.faces)  # caps weld to the sides
    open_ = cylinder(caps=False).meshes[0]
    assert not geometry.is_closed(open_.positions, open_.faces)
    flipped = capped.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert not geometry.is_closed(capped.positions, flipped)


def test_volume_of_the_capped_cylinder():
    m = cylinder(segments=24, caps=True).meshes[0]
    prism = 0.5 * 24 * 0.25 * np.sin(2 * np.pi / 24) * 4
    assert float(geometry.signed_volume(m.positions, m.faces)) == pytest.approx(prism, rel=1e-12)


def test_segment_distance():
    p = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [3.0, 0.0, 4.0]])
    d = geometry.segment_distance(p, np.zeros(3), np.array([2.0, 0.0, 0.0]))
    assert np.allclose(d, [1.0, 1.0, np.hypot(1.0, 4.0)])


def test_cylinder_info_recognises_the_shape():
    rig = cylinder(radius=0.3, length=2.0, segments=10, rings=9)
    info = quality.cylinder_info(rig)
    assert info is not None
    assert info.radius == pytest.approx(0.3) and info.length == pytest.approx(2.0)
    assert info.ring.size == 10 and np.allclose(rig.meshes[0].positions[info.ring, 1], 1.0)
    assert quality.cylinder_info(cylinder(rings=4)).ring.size == 0  # no ring at L/2
    assert quality.cylinder_info(cylinder(caps=False)) is not None
    # float32 round trip (as through glTF) still qualifies; a renamed rig too.
    m = rig.meshes[0]
    f32 = replace(rig, name="x", meshes=[replace(m, positions=m.positions.astype(np.float32))])
    assert quality.cylinder_info(f32) is not None
    assert quality.cylinder_info(monster()) is None
    bent = replace(rig, meshes=[replace(m, positions=m.positions * [1.0, 1.0, 1.3])])
    assert quality.cylinder_info(bent) is None


def test_rigid_motion_of_everything_changes_nothing():
    rig = cylinder(angles_deg=(0, 90))
    q = Rotation.from_euler("xyz", [20, -30, 50], degrees=True).as_quat()
    root_t = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    root_q = np.array([rig.skeleton.rotations[0], q])
    moved = replace(rig, animations=[Animation("move", [
        Channel(0, "translation", [0.0, 1.0], root_t), Channel(0, "rotation", [0.0, 1.0], root_q)
    ])])
    for method in ("lbs", "dqs", "cor"):
        rep = quality.quality_report(moved, moved.animations[0], [0.0, 0.5, 1.0], method)
        w = rep["worst"]
        assert w["volume_ratio_min"] == pytest.approx(1.0) == w["volume_ratio_max"]
        assert w["edge_ratio_min"] == pytest.approx(1.0) == w["edge_ratio_max"]
        assert w["edges_outside_share"] == 0.0 and w["flipped_triangles"] == 0
        assert w["ring_ratio_min"] == pytest.approx(1.0) and w["bulge_max"] == pytest.approx(1.0)


def test_report_layout_is_json_with_nulls_where_not_applicable():
    rig = cylinder(caps=False, angles_deg=(0, 60))
    rep = quality.quality_report(rig, rig.animations[0], [0.0, 0.5, 1.0], "DQS")
    text = json.dumps(rep)
    back = json.loads(text)
    assert back["method"] == "dqs" and len(back["frames"]) == 3
    assert set(back["worst"]) == set(quality.WORST_KEYS)
    assert set(back["frames"][0]) == set(quality.FRAME_KEYS)
    assert back["worst"]["volume_ratio_min"] is None  # open mesh
    assert back["frames"][1]["volume_ratio"] is None
    assert back["worst"]["ring_ratio_min"] is not None
    no_cyl = quality.quality_report(rig, rig.animations[0], [1.0], "lbs", cylinder=None)
    assert no_cyl["worst"]["ring_ratio_min"] is None and no_cyl["worst"]["bulge_max"] is None
    assert isinstance(no_cyl["worst"]["flipped_triangles"], int)


def test_flipped_triangles_are_counted():
    # A flat fan (normals +z) bound to joint 0; moving the centre out across the rim turns
    # the triangles on the far side inside out.
    ang = np.arange(6) * np.pi / 3
    p = np.vstack([[0.0, 0.0, 0.0], np.column_stack([np.cos(ang), np.sin(ang), 0 * ang])])
    faces = np.array([[0, 1 + k, 1 + (k + 1) % 6] for k in range(6)])
    joints, weights = np.zeros((7, 1), int), np.ones((7, 1))
    data = quality._MeshData(p, faces, joints, weights)
    posed = p.copy()
    posed[0] = [2.0, 0.3, 0.0]
    q = np.array([[[0.0, 0.0, 0.0, 1.0]]])
    got = quality._frame_metrics([data], [np.stack([p, posed])], np.repeat(q, 2, axis=0))
    tri = posed[faces]
    expect = np.count_nonzero(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2] < 0)
    assert expect >= 1
    assert got["flipped_triangles"].tolist() == [0, expect]
    # The reference turns with the joint: a rigid half turn about x flips nothing.
    half = np.array([[[1.0, 0.0, 0.0, 0.0]]])
    turned = p * [1.0, -1.0, -1.0]
    assert quality._frame_metrics([data], [turned[None]], half)["flipped_triangles"][0] == 0
    assert quality._frame_metrics([data], [turned[None]], q)["flipped_triangles"][0] == 6


def test_monster_volume_ratio_is_that_of_the_independently_posed_triangles():
    rig = monster()
    m, skin, anim = rig.meshes[0], rig.skins[0], rig.animations[0]
    times = [0.0, 0.75, 1.3]
    rep = quality.quality_report(rig, anim, times, "lbs")
    # scipy forward kinematics, the bind pose from the rest frames, LBS vertex by vertex
    # (tests/helpers/reference.py), and the divergence theorem over the triangles written here.
    rest = reference.world_frames(rig.skeleton, None, [0.0])[0]
    mats = reference.skin_matrices(reference.world_frames(rig.skeleton, anim, times),
                                   skin.joints, np.linalg.inv(rest[np.asarray(skin.joints)]))
    posed = reference.lbs(m.positions, m.joints, m.weights, mats)
    f = m.faces

    def volume(p):
        return np.sum(p[f[:, 0]] * np.cross(p[f[:, 1]], p[f[:, 2]])) / 6.0

    want = [volume(p) / volume(m.positions) for p in posed]
    assert abs(want[1] - 1.0) > 1e-4  # the walk really changes the volume
    got = [fr["volume_ratio"] for fr in rep["frames"]]
    assert got == pytest.approx(want, abs=1e-9)
    w = rep["worst"]
    assert (w["volume_ratio_min"], w["volume_ratio_max"]) == pytest.approx((min(want), max(want)))
    assert w["ring_ratio_min"] is None and w["bulge_max"] is None
