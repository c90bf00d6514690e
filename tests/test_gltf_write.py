"""The skinned glTF writer, judged by the Khronos validator and a reader of our own tests."""

import numpy as np
import pytest
from helpers.gltf_raw import Raw
from helpers.oracles import assert_valid, validate
from helpers.rigs import star_rig
from scipy.spatial.transform import Rotation

from skin2gltf import __version__
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_write import write_gltf


@pytest.mark.parametrize(
    "name,kwargs,write",
    [
        ("linear.glb", {"weights": "linear"}, {}),
        ("rigid.glb", {"weights": "rigid"}, {"color_weights": True}),
        ("ext.gltf", {}, {}),
        ("embed.gltf", {"interpolation": "step", "playback": "once"}, {"embed": True}),
        ("nocaps.glb", {"caps": False, "playback": "loop", "segments": 5, "rings": 2}, {}),
    ],
)
def test_cylinder_variants_are_validator_clean(tmp_path, name, kwargs, write):
    out = tmp_path / name
    write_gltf(cylinder(**kwargs), out, **write)
    report = assert_valid(out)
    assert report["info"]["hasSkins"] and report["info"]["animationCount"] == 1


def test_many_joints_use_unsigned_short_and_eight_influences_a_second_set(tmp_path):
    out = tmp_path / "star.glb"
    write_gltf(star_rig(300, 7), out, max_influences=8)
    assert_valid(out)
    raw = Raw(out)
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    assert raw.json["accessors"][attrs["JOINTS_0"]]["componentType"] == 5123
    assert "JOINTS_1" in attrs and "WEIGHTS_1" in attrs
    w = np.hstack([raw.accessor(attrs["WEIGHTS_0"]), raw.accessor(attrs["WEIGHTS_1"])])
    assert np.all(np.abs(w.astype(np.float64).sum(axis=1) - 1) < 2e-7)
    out4 = tmp_path / "star4.glb"
    write_gltf(star_rig(300, 7), out4)
    attrs4 = Raw(out4).json["meshes"][0]["primitives"][0]["attributes"]
    assert "JOINTS_1" not in attrs4
    assert_valid(out4)


@pytest.mark.parametrize(("joints", "component"), [(256, 5121), (257, 5123)])
def test_joint_indices_take_eight_bits_up_to_256_joints(tmp_path, joints, component):
    """UNSIGNED_BYTE holds joint indices 0 to 255 (the restart value rule is for indices
    only), so 256 joints still fit in 8 bits and 257 need 16; the last joint reads back."""
    rig = star_rig(joints, 4)
    rig.meshes[0].joints[0, 0] = joints - 1
    out = tmp_path / "s.glb"
    write_gltf(rig, out)
    raw = Raw(out)
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    assert raw.json["accessors"][attrs["JOINTS_0"]]["componentType"] == component
    assert int(raw.accessor(attrs["JOINTS_0"]).max()) == joints - 1
    if joints == 256:
        assert_valid(out)


def test_few_joints_use_unsigned_byte_and_unused_slots_are_zero(tmp_path):
    out = tmp_path / "c.glb"
    write_gltf(cylinder(weights="rigid"), out)
    raw = Raw(out)
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    assert raw.json["accessors"][attrs["JOINTS_0"]]["componentType"] == 5121
    j, w = raw.accessor(attrs["JOINTS_0"]), raw.accessor(attrs["WEIGHTS_0"])
    assert np.all(j[:, 1:] == 0) and np.all(w[:, 1:] == 0) and np.all(w[:, 0] == 1)


def test_inverse_bind_matrices_are_column_major_inverses_of_the_joint_frames(tmp_path):
    out = tmp_path / "s.glb"
    rig = star_rig(6, 3, seed=4)
    write_gltf(rig, out)
    raw = Raw(out)
    skin = raw.json["skins"][0]
    ibm = raw.accessor(skin["inverseBindMatrices"]).astype(np.float64)
    nodes = raw.json["nodes"]

    def local(n):
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(n.get("rotation", [0, 0, 0, 1])).as_matrix()
        m[:3, 3] = n.get("translation", [0, 0, 0])
        return m

    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    for k, j in enumerate(skin["joints"]):
        world, i = np.eye(4), j
        while True:
            world = local(nodes[i]) @ world
            if i not in parent:
                break
            i = parent[i]
        m = ibm[k].reshape(4, 4).T  # glTF stores columns
        assert np.allclose(m @ world, np.eye(4), atol=1e-5)
    assert skin["skeleton"] == 0


def test_document_structure_names_and_generator(tmp_path):
    out = tmp_path / "c.gltf"
    write_gltf(cylinder(), out)
    js = Raw(out).json
    assert js["asset"] == {"version": "2.0", "generator": f"skin2gltf {__version__}"}
    assert [n["name"] for n in js["nodes"]] == ["joint_0", "joint_1", "joint_2", "cylinder"]
    assert js["nodes"][0]["children"] == [1] and js["nodes"][1]["children"] == [2]
    assert js["scenes"][0]["nodes"] == [0, 3]  # skeleton root and mesh node at the root
    assert js["nodes"][3] == {"name": "cylinder", "mesh": 0, "skin": 0}
    assert js["skins"][0]["name"] and js["meshes"][0]["name"] == "cylinder"
    assert js["animations"][0]["name"] == "bend"
    paths = sorted(c["target"]["path"] for c in js["animations"][0]["channels"])
    assert paths == ["rotation", "translation"]
    pos = js["accessors"][js["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    assert pos["min"][1] == 0 and pos["max"][1] == 4


def test_generated_clip_keys_are_unit_increasing_continuous_and_valid(tmp_path):
    # Keys of a generated clip (already continuous from playback; the writer's own sign
    # continuity is tested with alternating signs in test_gltf_write_indices_keys_weights).
    out = tmp_path / "c.glb"
    write_gltf(cylinder(angles_deg=[0, 170, 340, 180, 10]), out)
    raw = Raw(out)
    for s in raw.json["animations"][0]["samplers"]:
        t = raw.accessor(s["input"])[:, 0]
        assert t[0] == 0 and np.all(np.diff(t) > 0)
        v = raw.accessor(s["output"]).astype(np.float64)
        if v.shape[1] == 4:
            assert np.allclose(np.linalg.norm(v, axis=1), 1, atol=1e-6)
            assert np.all(np.sum(v[1:] * v[:-1], axis=1) >= 0)
    assert_valid(out)


def test_same_input_gives_byte_identical_files(tmp_path):
    for name in ("a.glb", "b.glb", "a.gltf", "b.gltf"):
        write_gltf(cylinder(), tmp_path / name)
    assert (tmp_path / "a.glb").read_bytes() == (tmp_path / "b.glb").read_bytes()
    (a_bin,), (b_bin,) = tmp_path.glob("a.*.bin"), tmp_path.glob("b.*.bin")
    assert a_bin.read_bytes() == b_bin.read_bytes()
    assert a_bin.name[2:] == b_bin.name[2:]  # <stem>.<hash8>.bin: the same content hash
    assert (tmp_path / "a.gltf").read_text().replace(a_bin.name, b_bin.name) == (
        tmp_path / "b.gltf"
    ).read_text()


def test_validator_catches_a_broken_file(tmp_path):
    """The oracle is not a rubber stamp: a row-major IBM is flagged."""
    out = tmp_path / "c.glb"
    rig = cylinder()
    rig.skins[0].inverse_binds = np.swapaxes(rig.skins[0].inverse_binds, 1, 2)  # wrong on purpose
    write_gltf(rig, out)
    codes = {m["code"] for m in validate([out])[0]["messages"]}
    assert "ACCESSOR_INVALID_IBM" in codes


def test_bad_output_names(tmp_path):
    with pytest.raises(Skin2GltfError, match="must end in .glb or .gltf"):
        write_gltf(cylinder(), tmp_path / "x.obj")
    with pytest.raises(Skin2GltfError, match="--embed"):
        write_gltf(cylinder(), tmp_path / "x.glb", embed=True)
    assert list(tmp_path.iterdir()) == []


def test_color_weights_in_the_file_follow_equation_17(tmp_path):
    rigid, linear = tmp_path / "rigid.glb", tmp_path / "linear.glb"
    write_gltf(cylinder(weights="rigid"), rigid, color_weights=True)
    write_gltf(cylinder(weights="linear", caps=False), linear, color_weights=True)
    raw = Raw(rigid)
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    assert np.all(raw.accessor(attrs["COLOR_0"]) == [0, 0, 1])
    raw = Raw(linear)
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    ring = np.isclose(raw.accessor(attrs["POSITION"])[:, 1], 1.0)  # z = L/4 of the Z-up rig
    assert ring.sum() == 24
    assert np.allclose(raw.accessor(attrs["COLOR_0"])[ring], [0.75, 0.25, 0], atol=1e-7)
    assert_valid(linear)


def test_every_vertex_attribute_and_the_indices_name_their_buffer_target(tmp_path):
    """The specification's bufferView.target: ARRAY_BUFFER (34962) for vertex attributes,
    ELEMENT_ARRAY_BUFFER (34963) for indices; colours and a second influence set too."""
    out = tmp_path / "c.glb"
    write_gltf(star_rig(300, 7), out, color_weights=True, max_influences=8)
    raw = Raw(out)
    views, accessors = raw.json["bufferViews"], raw.json["accessors"]
    prim = raw.json["meshes"][0]["primitives"][0]
    assert {"COLOR_0", "JOINTS_1", "WEIGHTS_1"} <= set(prim["attributes"])
    for key, a in prim["attributes"].items():
        assert views[accessors[a]["bufferView"]].get("target") == 34962, key
    assert views[accessors[prim["indices"]]["bufferView"]].get("target") == 34963
