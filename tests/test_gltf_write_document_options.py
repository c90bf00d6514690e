"""skin2gltf.io.gltf_write: build_document's defaults and options (the GLB container is
tested in test_glb_container.py)."""

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.gltf_write import build_document
from skin2gltf.rig import Mesh, Rig, Skeleton, Skin


def six_joint_rig() -> Rig:
    """A root and five children at rest; vertex i is bound to all six joints, the heaviest
    first, so limiting to 4 drops two influences and 5 or more keep a second set."""
    sk = Skeleton([f"j{j}" for j in range(6)], [-1, 0, 0, 0, 0, 0],
                  np.eye(6, 3), np.tile([0.0, 0.0, 0.0, 1.0], (6, 1)))
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    joints = np.tile(np.arange(6), (3, 1))
    weights = np.tile([0.3, 0.25, 0.2, 0.1, 0.1, 0.05], (3, 1))
    ibm = np.tile(np.eye(4), (6, 1, 1))
    ibm[:, :3, 3] = -np.eye(6, 3)
    mesh = Mesh("tri", pos, np.array([[0, 1, 2]]), joints, weights)
    return Rig("six", sk, Skin(np.arange(6), ibm), [mesh])


def attributes(doc: dict) -> set[str]:
    return set(doc["meshes"][0]["primitives"][0]["attributes"])


def test_build_document_defaults_to_four_influences_and_no_colours():
    doc, _ = build_document(six_joint_rig())
    assert attributes(doc) == {"POSITION", "JOINTS_0", "WEIGHTS_0"}


@pytest.mark.parametrize("count", [5, 8])
def test_build_document_passes_max_influences_on(count):
    doc, data = build_document(six_joint_rig(), max_influences=count)
    assert attributes(doc) == {"POSITION", "JOINTS_0", "WEIGHTS_0", "JOINTS_1", "WEIGHTS_1"}
    prim = doc["meshes"][0]["primitives"][0]["attributes"]
    acc = doc["accessors"][prim["WEIGHTS_1"]]
    view = doc["bufferViews"][acc["bufferView"]]
    w1 = np.frombuffer(data, "<f4", acc["count"] * 4, view["byteOffset"]).reshape(-1, 4)
    want = {5: [0.1, 0.0, 0.0, 0.0], 8: [0.1, 0.05, 0.0, 0.0]}[count]
    # The kept weights are renormalised to sum 1: 0.1 of 0.95 with five, of 1 with six.
    scale = {5: 0.95, 8: 1.0}[count]
    assert np.allclose(w1, np.array(want) / scale, atol=1e-7)


def test_build_document_passes_color_weights_on():
    doc, _ = build_document(six_joint_rig(), color_weights=True)
    assert attributes(doc) == {"POSITION", "COLOR_0", "JOINTS_0", "WEIGHTS_0"}


def branching_rig(skin_joints: list[int]) -> Rig:
    """Two trees: 0 -> 1 -> 2 -> 3 with 1 -> 4, and 5 -> 6; one vertex on each skin joint."""
    parents = [-1, 0, 1, 2, 1, -1, 5]
    sk = Skeleton([f"n{j}" for j in range(7)], parents, np.zeros((7, 3)),
                  np.tile([0.0, 0.0, 0.0, 1.0], (7, 1)))
    k = len(skin_joints)
    mesh = Mesh("pts", np.eye(k, 3), np.zeros((0, 3), int), np.arange(k)[:, None],
                np.ones((k, 1)))
    return Rig("branch", sk, Skin(np.array(skin_joints), np.tile(np.eye(4), (k, 1, 1))), [mesh])


@pytest.mark.parametrize("joints, root", [
    ([3, 4], 1), ([2, 3], 2), ([3], 3), ([4, 3, 2], 1), ([3, 1], 1), ([0, 3], 0), ([3, 4, 0], 0),
    ([3, 6], None), ([6], 6),
])
def test_skin_skeleton_is_the_lowest_common_ancestor_of_its_joints(joints, root):
    doc, _ = build_document(branching_rig(joints))
    assert doc["skins"][0].get("skeleton") == root


@pytest.mark.filterwarnings("error")  # the overflow is caught and reported, not warned
def test_a_position_too_large_for_float32_is_refused_by_name():
    rig = six_joint_rig()
    rig.meshes[0].positions[1, 0] = 1e39
    with pytest.raises(Skin2GltfError) as e:
        build_document(rig)
    assert str(e.value) == "mesh 'tri': positions: a value is too large for float32 (or not finite)"


def test_a_skinned_mesh_on_an_inner_node_moves_to_a_root_of_its_name():
    """glTF ignores a skinned mesh node's transform and the validator wants it a root
    (NODE_SKINNED_MESH_NON_ROOT): on a node with children, the mesh goes to a new root node
    named as that node, which keeps its children and loses the mesh."""
    sk = Skeleton(["hip", "knee", "foot"], [-1, 0, 1], [[0, 0, 0], [0, 1, 0], [0, 1, 0]],
                  np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[:, 1, 3] = [0.0, -1.0, -2.0]
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    mesh = Mesh("leg", pos, np.array([[0, 1, 2]]), np.zeros((3, 1), np.int64), np.ones((3, 1)),
                skin=0, node=1)
    doc, _ = build_document(Rig("leg", sk, Skin(np.arange(3), ibm), [mesh]))
    nodes = doc["nodes"]
    holder = [i for i, n in enumerate(nodes) if "mesh" in n]
    assert len(holder) == 1 and holder[0] not in (0, 1, 2)
    assert nodes[holder[0]] == {"name": "knee", "mesh": 0, "skin": 0}
    assert nodes[1]["children"] == [2] and "mesh" not in nodes[1]
    assert holder[0] in doc["scenes"][0]["nodes"] and 0 in doc["scenes"][0]["nodes"]
