"""The teaching cylinder: structure, weights, skeleton and clip."""

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder, cylinder_mesh


def test_mesh_rings_quads_and_closed_ring():
    pos, faces, nrm = cylinder_mesh(0.5, 4.0, 8, 5, caps=False)
    assert pos.shape == (40, 3) and faces.shape == (2 * 8 * 4, 3)
    assert np.allclose(np.unique(pos[:, 2]), np.linspace(0, 4, 5))
    assert np.allclose(np.hypot(pos[:, 0], pos[:, 1]), 0.5)
    # Every edge between ring points, including last-to-first, is used: the ring is closed.
    edges = {tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    assert (0, 7) in edges
    # Outward winding: each face normal points away from the axis.
    a, b, c = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
    n = np.cross(b - a, c - a)
    centre = (a + b + c) / 3
    assert np.all(np.sum(n[:, :2] * centre[:, :2], axis=1) > 0)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1)


def test_caps_close_the_surface_with_outward_winding():
    pos, faces, _ = cylinder_mesh(0.5, 4.0, 12, 6, caps=True)
    a, b, c = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
    volume = np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6
    assert volume == pytest.approx(0.5 * 12 * 0.25 * np.sin(2 * np.pi / 12) * 4, rel=1e-9)


def test_rig_is_y_up_with_a_three_joint_chain():
    rig = cylinder()
    m = rig.meshes[0]
    assert m.positions[:, 1].min() == pytest.approx(0) and m.positions[:, 1].max() == 4
    assert rig.skeleton.parents.tolist() == [-1, 0, 1]
    from skin2gltf.skinning import rest_world

    heads = rest_world(rig.skeleton)[:, :3, 3]
    assert np.allclose(heads, [[0, 0, 0], [0, 2, 0], [0, 4, 0]], atol=1e-12)


def test_weights_rigid_and_linear():
    rigid = cylinder(weights="rigid").meshes[0]
    y = rigid.positions[:, 1]
    assert np.all(rigid.joints[:, 0] == (y >= 2.0))
    assert np.all(rigid.weights[:, 0] == 1)
    lin = cylinder(weights="linear").meshes[0]
    w1 = lin.weights[lin.joints == 1]
    assert np.allclose(w1, lin.positions[:, 1] / 4)
    assert np.allclose(lin.weights.sum(axis=1), 1)


def test_clip_bends_joint_one_through_the_angles_pingpong():
    rig = cylinder(angles_deg=[0, 45], seconds_per_key=2)
    clip = rig.animations[0]
    assert clip.duration == 4.0
    assert {c.node for c in clip.channels} == {1}


def test_bad_parameters_are_named():
    for kw, opt in [({"radius": 0}, "--radius"), ({"segments": 2}, "--segments"),
                    ({"rings": 1}, "--rings"), ({"weights": "soft"}, "--weights"),
                    ({"angles_deg": []}, "--angles"), ({"playback": "x"}, "--playback"),
                    ({"seconds_per_key": 0}, "--seconds-per-key")]:
        with pytest.raises(Skin2GltfError, match=opt):
            cylinder(**kw)


def test_twist_pose_turns_about_the_bone_axis():
    from skin2gltf.evaluate import pose

    rig = cylinder(pose="twist", angles_deg=[0, 180], playback="once", weights="rigid")
    assert rig.animations[0].name == "twist"
    rest = rig.meshes[0].positions
    p = pose(rig, rig.animations[0], [1.0])[0][0]
    upper = rest[:, 1] >= 2
    # 180 degrees about the (Y-up) bone axis: x and z flip in the upper half, y stays.
    assert np.allclose(p[upper][:, 1], rest[upper][:, 1])
    assert np.allclose(p[upper][:, [0, 2]], -rest[upper][:, [0, 2]], atol=1e-12)
    assert np.allclose(p[~upper], rest[~upper])
    with pytest.raises(Skin2GltfError, match="--pose"):
        cylinder(pose="wave")


def test_heat_weights_cylinder_is_smooth_and_blends_at_the_joint():
    rig = cylinder(weights="heat", caps=False)
    m = rig.meshes[0]
    assert np.all(m.weights >= 0) and np.allclose(m.weights.sum(axis=1), 1)
    y = m.positions[:, 1]
    w1 = np.where(m.joints == 1, m.weights, 0).sum(axis=1)
    rings = np.unique(np.round(y, 9))
    per_ring = np.array([w1[np.isclose(y, r)].mean() for r in rings])
    spread = max(np.ptp(w1[np.isclose(y, r)]) for r in rings)
    assert spread < 1e-6  # the same on every point of a ring: axis-symmetric
    assert np.all(np.diff(per_ring) >= -1e-9)  # joint 1's weight grows along the axis
    assert per_ring[0] < 0.05 and per_ring[-1] > 0.95
    mid = per_ring[np.argmin(np.abs(rings - 2.0))]
    assert 0.2 < mid < 0.8  # blended at the joint, not a rigid cut
