"""Bone heat weights: validity, smoothness and symmetry on the cylinder, fallback, monster."""

from dataclasses import replace

import numpy as np
import pytest

from skin2gltf import heat, skinning
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.geometry import unique_edges
from skin2gltf.monster import INFLUENCES, monster


@pytest.fixture(scope="module")
def cyl():
    rig = cylinder(radius=0.5, length=4.0, segments=24, rings=17, caps=True)
    return rig, heat.rig_heat_weights(rig)


def joint_weight(mesh, j: int) -> np.ndarray:
    return np.where(mesh.joints == j, mesh.weights, 0.0).sum(axis=1)


def test_rig_bones_follow_the_parent():
    rig = cylinder()
    heads, tails, joint = heat.rig_bones(rig)
    assert np.allclose(heads, [[0, 0, 0], [0, 2, 0]], atol=1e-12)
    assert np.allclose(tails, [[0, 2, 0], [0, 4, 0]], atol=1e-12)
    assert joint.tolist() == [0, 1]  # joint 2 is a leaf: no bone of its own


def test_weights_are_valid(cyl):
    _, hot = cyl
    m = hot.meshes[0]
    assert m.joints.shape == m.weights.shape == (m.positions.shape[0], 4)
    assert np.all(m.weights >= 0.0)
    assert np.allclose(m.weights.sum(axis=1), 1.0, atol=1e-12)
    assert set(np.unique(m.joints[m.weights > 0])) == {0, 1}
    assert np.all(np.diff(m.weights, axis=1) <= 0)  # heaviest first
    assert "bone heat" in hot.notes[-1]


def test_smooth_symmetric_falloff_around_the_joint(cyl):
    rig, hot = cyl
    m = hot.meshes[0]
    p = m.positions
    side = np.abs(np.hypot(p[:, 0], p[:, 2]) - 0.5) < 1e-9
    w1 = joint_weight(m, 1)
    heights = np.unique(np.round(p[side, 1], 9))
    rings = [side & np.isclose(p[:, 1], y) for y in heights]
    # Axis symmetric: one weight per ring.
    for r in rings:
        assert np.ptp(w1[r]) < 1e-9
    prof = np.array([w1[r].mean() for r in rings])
    # Smooth, monotonic falloff from joint 0's end to joint 1's, half-half at the joint,
    # mirror symmetric about it.
    assert np.all(np.diff(prof) > 0)
    assert prof[len(prof) // 2] == pytest.approx(0.5, abs=1e-9)
    assert np.allclose(prof + prof[::-1], 1.0, atol=1e-9)
    assert prof[0] < 0.05 and prof[-1] > 0.95
    # No kink: second differences are small next to the jump across the joint.
    assert np.max(np.abs(np.diff(prof, 2))) < 0.5 * np.max(np.diff(prof))


def test_isolated_pieces_fall_back_to_the_nearest_bone():
    rig = cylinder(rings=9, segments=12)
    m = rig.meshes[0]
    # A closed box floating beside the upper bone, outside the cylinder, and a lone vertex
    # near the lower bone that no triangle uses.
    box = np.array([[x, y, z] for x in (2.0, 2.4) for y in (2.9, 3.3) for z in (-0.2, 0.2)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    v0 = m.positions.shape[0]
    pos = np.vstack([m.positions, box, [[0.0, 0.7, 3.0]]])
    faces = np.vstack([m.faces, tris + v0])
    heads, tails, joint = heat.rig_bones(rig)
    j, w = heat.heat_weights(pos, faces, heads, tails, joint)
    assert np.all(j[v0:v0 + 8, 0] == 1) and np.all(w[v0:v0 + 8, 0] == 1.0)
    assert j[-1, 0] == 0 and w[-1, 0] == 1.0
    # The cylinder itself is unaffected by the extra pieces.
    j_ref, w_ref = heat.heat_weights(m.positions, m.faces, heads, tails, joint)
    for k in (0, 1):
        got = np.where(j[:v0] == k, w[:v0], 0).sum(axis=1)
        assert np.allclose(got, np.where(j_ref == k, w_ref, 0).sum(axis=1), atol=1e-9)


def test_bones_outside_the_surface_carry_no_heat():
    rig = cylinder(rings=9, segments=12)
    m = rig.meshes[0]
    heads, tails, joint = heat.rig_bones(rig)
    # A bone along the outside of the cylinder, closer to the near side than the axis is.
    heads = np.vstack([heads, [[0.7, 0.0, 0.0]]])
    tails = np.vstack([tails, [[0.7, 4.0, 0.0]]])
    joint = np.append(joint, 2)
    j, w = heat.heat_weights(m.positions, m.faces, heads, tails, joint)
    assert not np.any((j == 2) & (w > 0))
    j, w = heat.heat_weights(m.positions, m.faces, heads, tails, joint, visibility=False)
    assert np.any((j == 2) & (w > 0.5))


def test_without_visibility_and_errors():
    rig = cylinder(rings=9, segments=12)
    m = rig.meshes[0]
    heads, tails, joint = heat.rig_bones(rig)
    j, w = heat.heat_weights(m.positions, m.faces, heads, tails, joint, max_influences=2,
                             visibility=False)
    assert j.shape == (m.positions.shape[0], 2) and np.allclose(w.sum(axis=1), 1)
    with pytest.raises(Skin2GltfError, match="max_influences"):
        heat.heat_weights(m.positions, m.faces, heads, tails, joint, max_influences=0)
    with pytest.raises(Skin2GltfError, match="bone"):
        heat.heat_weights(m.positions, m.faces, heads[:0], tails[:0], joint[:0])


def worst_edges(rig) -> tuple[float, float]:
    """(largest, smallest) posed / rest edge length over the walk at 12 fps."""
    anim = rig.animations[0]
    t = skinning.sample_times(anim.duration, 12)
    s = skinning.skinning_matrices(rig, skinning.world_matrices(rig.skeleton, anim, t))
    m = rig.meshes[0]
    e = unique_edges(m.faces)
    rest = np.linalg.norm(m.positions[e[:, 1]] - m.positions[e[:, 0]], axis=1)
    p = skinning.linear_blend(m.positions, m.joints, m.weights, s)
    r = np.linalg.norm(p[:, e[:, 1]] - p[:, e[:, 0]], axis=-1) / rest
    return float(r.max()), float(r.min())


def limited(rig, mesh, k: int):
    j, w = skinning.limit_influences(mesh.joints, mesh.weights, k)
    return replace(rig, meshes=[replace(mesh, joints=j, weights=w)])


def test_monster_heat_weights_stretch_no_worse_than_bundled():
    rig = monster()
    m = rig.meshes[0]
    hot = heat.rig_heat_weights(rig, max_influences=8)
    hm = hot.meshes[0]
    assert np.all(hm.weights >= 0) and np.allclose(hm.weights.sum(axis=1), 1, atol=1e-12)
    # Same influence budget on both sides: the bundled six, and four (glTF's JOINTS_0).
    for k in (INFLUENCES, 4):
        b, h = limited(rig, m, k), limited(rig, hm, k)
        b_max, b_min = worst_edges(b)
        h_max, h_min = worst_edges(h)
        # Worst stretch: the longest edge; and either way, max(longest, 1 / shortest).
        assert h_max <= 1.25 * b_max, (k, h_max, b_max)
        assert max(h_max, 1 / h_min) <= 1.25 * max(b_max, 1 / b_min), (k, h_min, b_min)
