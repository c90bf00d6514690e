"""The rig made around a bare skeleton (skin2gltf.body.rig_with_body): a skin over every node
with the rest pose's inverse binds, the capsule body or no mesh, the clip and the notes."""

from __future__ import annotations

import numpy as np
import pytest

from skin2gltf.body import BODIES, rig_with_body
from skin2gltf.errors import Skin2GltfError
from skin2gltf.rig import Animation, Skeleton

SK = Skeleton(["a", "b", "c"], [-1, 0, 1], [[1.0, 0, 0], [0, 2.0, 0], [0, 2.0, 0]],
              np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))


def test_the_skin_covers_every_node_with_inverse_binds_of_the_rest_pose():
    rig = rig_with_body("fig", SK, None, "capsules", ["read"])
    (skin,) = rig.skins
    assert skin.name == "fig_skin" and skin.joints.tolist() == [0, 1, 2]
    # Unrotated rest: each inverse bind is a translation by minus the joint's world position.
    world = np.array([[1.0, 0, 0], [1.0, 2.0, 0], [1.0, 4.0, 0]])
    for k in range(3):
        want = np.eye(4)
        want[:3, 3] = -world[k]
        np.testing.assert_allclose(skin.inverse_binds[k], want, atol=1e-12)
    (mesh,) = rig.meshes
    assert mesh.name == "fig_body" and rig.notes == ["read"] and rig.animations == []
    # Two bones (a-b, b-c), each a capsule of 8 rings of 10 points and two poles, moved by
    # their head joints (c, a leaf, moves no vertex).
    assert mesh.positions.shape == (2 * (8 * 10 + 2), 3)
    assert set(np.unique(mesh.joints[mesh.weights > 0]).tolist()) == {0, 1}


def test_no_body_is_the_skeleton_and_the_clip_only():
    clip = Animation("walk", [])
    rig = rig_with_body("fig", SK, clip, "none")
    assert rig.meshes == [] and rig.animations == [clip] and rig.notes == []
    assert BODIES == ("capsules", "none")


def test_a_skeleton_without_bones_has_no_body_to_make():
    one = Skeleton(["a"], [-1], [[0.0, 0, 0]], [[0.0, 0.0, 0.0, 1.0]])
    with pytest.raises(Skin2GltfError, match="no bone to build a body around"):
        rig_with_body("dot", one, None, "capsules")
    assert rig_with_body("dot", one, None, "none").meshes == []
