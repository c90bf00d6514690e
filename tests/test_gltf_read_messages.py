"""gltf_read: every refusal, note and repair that no other test states in full, stated in full.

The product's messages are part of its contract (``<file>: <JSON pointer>: <what is wrong>``,
one line): each case builds the smallest file that breaks one glTF 2.0 rule (or needs one
note), following the specification, and compares the message with the text written out here.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers.gltf_build import FLOAT, TRIANGLE, UBYTE, Gltf, refusal

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.gltf_read import read_gltf

PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 8
P0 = "/meshes/0/primitives/0"


def skinned_triangle(g: Gltf, joints=((0, 0, 0, 0),) * 3, weights=((1, 0, 0, 0),) * 3,
                     joint_nodes: int = 1) -> dict:
    """Joint nodes 0..joint_nodes-1 (roots) and a skinned triangle on the next node; the
    primitive."""
    pos = g.accessor(TRIANGLE, FLOAT, "VEC3")
    j = g.accessor(joints, UBYTE, "VEC4")
    w = g.accessor(weights, FLOAT, "VEC4")
    g.js["nodes"] = [{} for _ in range(joint_nodes)] + [{"mesh": 0, "skin": 0}]
    g.js["skins"] = [{"joints": list(range(joint_nodes))}]
    prim = {"attributes": {"POSITION": pos, "JOINTS_0": j, "WEIGHTS_0": w}}
    g.js["meshes"] = [{"primitives": [prim]}]
    return prim


def rigid_triangle(g: Gltf) -> dict:
    g.js["nodes"] = [{"mesh": 0}]
    prim = {"attributes": {"POSITION": g.accessor(TRIANGLE, FLOAT, "VEC3")}}
    g.js["meshes"] = [{"primitives": [prim]}]
    return prim


def animated(g: Gltf, channels: list[dict]) -> None:
    times = g.accessor([[0.0], [1.0]], FLOAT, "SCALAR", min=[0.0], max=[1.0])
    values = g.accessor([[0.0, 0, 0], [1, 0, 0]], FLOAT, "VEC3")
    g.js["animations"] = [{"samplers": [{"input": times, "output": values}],
                           "channels": channels}]


# ---- refusals of the document ------------------------------------------------------------------

REFUSALS: dict[str, Callable[[Gltf], str]] = {}


def case(fn: Callable[[Gltf], str]) -> Callable[[Gltf], str]:
    """A refusal: the function edits a new document and returns the message expected."""
    REFUSALS[fn.__name__] = fn
    return fn


@case
def indices_too_large(g):
    prim = rigid_triangle(g)
    prim["indices"] = g.accessor([[0], [1], [3]], UBYTE, "SCALAR")
    return f"{P0}/indices: an index is not below the vertex count 3"


@case
def rest_world_too_large(g):
    g.js["nodes"] = [{"scale": [1e7] * 3, "children": [1]}, {"scale": [1e7] * 3}]
    return "/nodes/1: its transform and its ancestors' compose to a world transform beyond ±1e+12"


@case
def image_mime_not_a_string(g):
    g.js["images"] = [{"mimeType": 3, "bufferView": g.view(PNG)}]
    return "/images/0/mimeType: expected a string"


@case
def image_unknown_bytes(g):
    g.js["images"] = [{"bufferView": g.view(b"GIF89a" + b"\0" * 10)}]
    return "/images/0: has no mimeType and is not a PNG, JPEG, WebP or KTX2 image"


@case
def image_without_data(g):
    g.js["images"] = [{"mimeType": "image/png"}]
    return "/images/0: has neither a bufferView nor a uri"


@case
def material_not_an_index(g):
    rigid_triangle(g)["material"] = "red"
    return f"{P0}/material: 'red' is not a valid materials index"


@case
def mode_7(g):
    rigid_triangle(g)["mode"] = 7
    return f"{P0}/mode: 7 is not a primitive mode (0 to 6)"


@case
def no_position(g):
    prim = rigid_triangle(g)
    prim["attributes"] = {"NORMAL": prim["attributes"]["POSITION"]}
    return f"{P0}/attributes: has no POSITION"


@case
def empty_position(g):
    prim = rigid_triangle(g)
    g.js["accessors"][prim["attributes"]["POSITION"]]["count"] = 0
    return f"{P0}: has no vertices (POSITION accessor 0 is empty)"


@case
def version_1(g):
    g.js["asset"]["version"] = "1.0"
    return "/asset/version: '1.0' is not glTF 2.x"


@case
def meshopt_fallback(g):
    rigid_triangle(g)
    g.js["extensionsUsed"] = ["EXT_meshopt_compression"]
    g.save_hook = lambda js: js["buffers"][0].update(
        extensions={"EXT_meshopt_compression": {"fallback": True}})
    return "/buffers/0/extensions: is an EXT_meshopt_compression fallback buffer: only " \
        "compressed buffer views may point at it"


@case
def data_uri_not_base64(g):
    rigid_triangle(g)
    g.save_hook = lambda js: js["buffers"][0].update(uri="data:application/octet-stream,abc")
    return "/buffers/0/uri: only base64 data URIs are supported"


@case
def data_uri_bad_base64(g):
    rigid_triangle(g)
    g.save_hook = lambda js: js["buffers"][0].update(
        uri="data:application/octet-stream;base64,@@@@")
    return "/buffers/0/uri: invalid base64 data"


@case
def buffer_without_uri(g):
    rigid_triangle(g)
    g.save_hook = lambda js: js["buffers"][0].pop("uri")
    return "/buffers/0: has no uri and there is no GLB binary chunk"


@case
def buffer_uri_not_a_string(g):
    rigid_triangle(g)
    g.save_hook = lambda js: js["buffers"][0].update(uri=7)
    return "/buffers/0/uri: expected a string"


@case
def stride_below_element(g):
    prim = rigid_triangle(g)
    view = g.js["accessors"][prim["attributes"]["POSITION"]]["bufferView"]
    g.js["bufferViews"][view]["byteStride"] = 8
    return "/bufferViews/0/byteStride: 8 is less than the 12 bytes of an element of accessor 0"


@case
def misaligned_accessor(g):
    prim = rigid_triangle(g)
    g.data += b"\0" * 4
    g.js["bufferViews"][0]["byteLength"] += 4
    g.js["accessors"][prim["attributes"]["POSITION"]]["byteOffset"] = 2
    return "/accessors/0/byteOffset: 2 (at byte 2 of the buffer) is not a multiple of the " \
        "4-byte component"


@case
def shearing_matrix(g):
    g.js["nodes"] = [{"matrix": [1, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}]
    return "/nodes/0/matrix: is not a translation, rotation and scale (it shears or projects)"


@case
def cycle(g):
    g.js["nodes"] = [{"children": [1]}, {"children": [0]}]
    return "/nodes/0/children: child 1 is also an ancestor of node 0: the node hierarchy has " \
        "a cycle"


@case
def animated_twice(g):
    g.js["nodes"] = [{}]
    animated(g, [{"sampler": 0, "target": {"node": 0, "path": "translation"}}] * 2)
    return "/animations/0/channels/1/target: translation of node 0 is already animated by " \
        "channel 0"


@case
def joint_beyond_the_skin(g):
    skinned_triangle(g, joints=((0, 0, 0, 0), (0, 0, 0, 0), (0, 3, 0, 0)),
                     weights=((1, 0, 0, 0), (1, 0, 0, 0), (0.5, 0.5, 0, 0)))
    return f"{P0}/attributes/JOINTS_0: vertex 2 uses joint 3, but the skin has 1 joints"


@case
def joints_without_weights(g):
    prim = skinned_triangle(g)
    del prim["attributes"]["WEIGHTS_0"]
    return f"{P0}/attributes: has no WEIGHTS_0 (JOINTS_n and WEIGHTS_n come in pairs numbered " \
        "from 0)"


@case
def required_extension_not_a_string(g):
    g.js["extensionsRequired"] = [5]
    return "/extensionsRequired/0: expected a string"


@case
def weights_not_an_array(g):
    rigid_triangle(g)
    g.js["nodes"][0]["weights"] = 0.5
    return "/nodes/0/weights: expected an array of numbers"


def test_a_json_that_is_not_an_object_is_no_gltf(tmp_path):
    path = tmp_path / "a.gltf"
    path.write_text("[1, 2]")
    assert refusal(path) == "not a glTF file: the JSON is not an object"


# ---- GLB containers ----------------------------------------------------------------------

def chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack("<I4s", len(data), kind) + data


JSON_CHUNK = chunk(b"JSON", b'{"asset": {"version": "2.0"}}   ')


@pytest.mark.parametrize(("body", "expected"), [
    (b"glTF" + b"\2\0\0\0" + b"\0" * 8, "truncated GLB header"),
    (b"glTF" + struct.pack("<II", 1, 12 + len(JSON_CHUNK)) + JSON_CHUNK, "GLB version 1 is not 2"),
    (b"glTF" + struct.pack("<II", 2, 999) + JSON_CHUNK,
     "GLB length 999 is past the end of the file"),
    (b"glTF" + struct.pack("<II", 2, 12 + 12) + chunk(b"BIN\0", b"\0" * 4),
     "GLB has no JSON chunk"),
    (b"glTF" + struct.pack("<II", 2, 12 + 8 + 4) + struct.pack("<I4s", 64, b"JSON") + b"{}  ",
     "GLB chunk b'JSON' runs past the file end"),
])
def test_a_broken_glb_container_is_refused(tmp_path, body, expected):
    path = tmp_path / "a.glb"
    path.write_bytes(body)
    assert refusal(path) == expected


# ---- notes and repairs ---------------------------------------------------------------------

def read(g: Gltf, tmp_path: Path):
    return read_gltf(g.save(tmp_path / "a.gltf"))


def test_a_scene_of_empty_nodes_is_noted(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{}, {}]
    assert read(g, tmp_path).notes == [
        "no meshes and no skins: a skeleton or a scene of empty nodes"]


def test_a_skin_on_a_node_without_mesh_is_noted_and_kept(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{}, {"skin": 0}]
    g.js["skins"] = [{"joints": [0]}]
    rig = read(g, tmp_path)
    assert rig.notes == ["/nodes/1: has a skin but no mesh; the skin is kept"]
    assert len(rig.skins) == 1


def test_points_are_noted_and_skipped(tmp_path):
    g = Gltf()
    rigid_triangle(g)["mode"] = 0
    rig = read(g, tmp_path)
    assert rig.meshes == []
    assert rig.notes == [f"{P0}: points or lines (mode 0) are not carried over; skipped",
                         "no meshes and no skins: a skeleton or a scene of empty nodes"]


def test_joints_on_a_node_without_skin_are_noted_and_drawn_rigid(tmp_path):
    g = Gltf()
    skinned_triangle(g)
    del g.js["nodes"][1]["skin"]
    rig = read(g, tmp_path)
    assert rig.notes == [f"{P0}: has JOINTS/WEIGHTS but its node has no skin; drawn rigid"]
    assert rig.meshes[0].skin is None


def test_a_morph_target_texcoord_is_noted_and_left_out(tmp_path):
    g = Gltf()
    prim = rigid_triangle(g)
    d = g.accessor(np.full((3, 3), 0.25), FLOAT, "VEC3")
    uv = g.accessor(np.zeros((3, 2)), FLOAT, "VEC2")
    prim["targets"] = [{"POSITION": d, "TEXCOORD_0": uv}]
    rig = read(g, tmp_path)
    assert rig.notes == [f"{P0}/targets/0: morph target attribute TEXCOORD_0 is not carried over"]
    assert sorted(rig.meshes[0].targets[0]) == ["POSITION"]
    np.testing.assert_array_equal(rig.meshes[0].targets[0]["POSITION"], np.full((3, 3), 0.25))


def test_unused_joint_slots_beyond_the_skin_are_set_to_joint_0(tmp_path):
    g = Gltf()
    skinned_triangle(g, joints=((0, 7, 9, 0), (0, 0, 0, 0), (0, 0, 0, 5)))
    rig = read(g, tmp_path)
    assert rig.repairs == [f"{P0}: 3 unused joint slots named joints beyond the skin's 1; "
                           "set to joint 0"]
    np.testing.assert_array_equal(rig.meshes[0].joints, np.zeros((3, 4)))


@pytest.mark.parametrize(("bad", "expected"), [
    (1, "1 inverse bind matrix broke glTF's rule (last row not 0 0 0 1, or singular) and was "
        "recomputed from the rest pose"),
    (2, "2 inverse bind matrices broke glTF's rule (last row not 0 0 0 1, or singular) and "
        "were recomputed from the rest pose"),
])
def test_recomputed_inverse_binds_are_counted_in_the_repairs(tmp_path, bad, expected):
    g = Gltf()
    g.js["nodes"] = [{"translation": [1, 2, 3]}, {}, {}]
    ibm = np.tile(np.eye(4).reshape(16), (3, 1))  # column-major identity: valid
    ibm[:bad] = 0.0
    g.js["skins"] = [{"joints": [0, 1, 2], "inverseBindMatrices": g.accessor(ibm, FLOAT,
                                                                               "MAT4")}]
    rig = read(g, tmp_path)
    assert rig.repairs == [expected]
    np.testing.assert_array_equal(rig.skins[0].inverse_binds[0][:3, 3], [-1, -2, -3])


@pytest.mark.parametrize(("primitives", "expected"), [
    (1, "weights of 3 vertices in 1 primitive did not sum to 1 and are renormalised"),
    (2, "weights of 6 vertices in 2 primitives did not sum to 1 and are renormalised"),
])
def test_weights_that_do_not_sum_to_1_are_counted_in_the_repairs(tmp_path, primitives,
                                                                 expected):
    g = Gltf()
    prim = skinned_triangle(g, weights=((0.5, 0, 0, 0),) * 3)
    g.js["meshes"][0]["primitives"] = [dict(prim, extras={"k": k}) for k in range(primitives)]
    assert read(g, tmp_path).repairs == [expected]


def test_channels_that_cannot_be_kept_are_noted_and_skipped(tmp_path):
    g = Gltf()
    rigid_triangle(g)
    animated(g, [{"sampler": 0, "target": {"path": "pointer",
                                           "extensions": {"KHR_animation_pointer": {}}}},
                 {"sampler": 0, "target": {"node": 0, "path": "weights"}}])
    rig = read(g, tmp_path)
    assert rig.notes == [
        "/animations/0/channels/0: targets pointer through an extension; skipped",
        "/animations/0/channels/1: animates the morph weights of node 0, whose mesh has no "
        "morph targets; skipped"]
    assert rig.animations[0].channels == []


@case
def sparse_without_indices(g):
    rigid_triangle(g)
    g.js["accessors"][0]["sparse"] = {"count": 1, "values": {"bufferView": 0}}
    return "/accessors/0/sparse/indices: does not exist"


@case
def four_indices(g):
    prim = rigid_triangle(g)
    prim["indices"] = g.accessor([[0], [1], [2], [0]], UBYTE, "SCALAR")
    return f"{P0}/indices: 4 indices do not make whole triangles"


@case
def four_vertices_without_indices(g):
    prim = rigid_triangle(g)
    prim["attributes"]["POSITION"] = g.accessor([*TRIANGLE, [1, 1, 0]], FLOAT, "VEC3")
    return f"{P0}/attributes: 4 vertices do not make whole triangles"


def test_invalid_json_is_no_gltf(tmp_path):
    path = tmp_path / "a.gltf"
    path.write_text('{"asset": ')
    msg = refusal(path)
    assert msg.startswith("not a glTF file: invalid JSON (Expecting value: line 1 column 11")
    assert msg.endswith(")")


def test_json_pointers_into_the_document(tmp_path):
    from skin2gltf.io.gltf_document import GltfDocument

    path = tmp_path / "a.gltf"
    path.write_text('{"asset": {"version": "2.0"}, "nodes": [{"name": "a"}, {"name": "b"}]}')
    doc = GltfDocument(path)
    assert doc.at("/nodes/1") == {"name": "b"}
    for pointer, what in (("/nodes/2", "does not exist"), ("/nodes/x", "does not exist"),
                          ("/meshes", "does not exist"), ("/nodes/0/name/0", "does not exist"),
                          ("/asset/version", "is not an object")):
        with pytest.raises(Skin2GltfError) as info:
            doc.at(pointer)
        assert str(info.value) == f"{path}: {pointer}: {what}"


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_refusal_is_stated_in_full(tmp_path, case):
    g = Gltf()
    g.save_hook = None
    expected = REFUSALS[case](g)
    path = g.save(tmp_path / "a.gltf")
    if g.save_hook is not None:
        js = json.loads(path.read_text())
        g.save_hook(js)
        path.write_text(json.dumps(js))
    assert refusal(path) == expected


@pytest.mark.parametrize(("required", "ok"), [
    ("EXT_meshopt_compression", True), ("KHR_materials_emissive_strength", True),
    ("KHR_texture_transform", True), ("EXT_texture_webp", True), ("KHR_lights_punctual", True),
    ("KHR_materials", False), ("XKHR_materials_x", False),
])
def test_required_extensions_are_read_or_refused_by_name(tmp_path, required, ok):
    g = Gltf()
    g.js["extensionsUsed"] = g.js["extensionsRequired"] = ["KHR_mesh_quantization", required]
    path = g.save(tmp_path / "a.gltf")
    if ok:
        read_gltf(path)
    else:
        assert refusal(path) == f"/extensionsRequired/1: extension {required!r} is not supported"


def test_quantization_listed_as_used_only_allows_integer_positions(tmp_path):
    g = Gltf()
    g.js["extensionsUsed"] = ["KHR_mesh_quantization"]
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": g.accessor([[0, 0, 0], [2, 0, 0], [0, 3, 0]], UBYTE, "VEC3")}}]}]
    np.testing.assert_array_equal(read_gltf(g.save(tmp_path / "a.gltf")).meshes[0].positions,
                                  [[0, 0, 0], [2, 0, 0], [0, 3, 0]])


@pytest.mark.parametrize("length", [0, 1])
def test_a_buffer_holds_at_least_one_byte(tmp_path, length):
    g = Gltf()
    g.js["images"] = [{"bufferView": 0, "mimeType": "image/png"}]
    g.js["bufferViews"] = [{"buffer": 0, "byteLength": 1}]
    g.js["buffers"] = [{"byteLength": length, "uri": "data:application/octet-stream;base64,AA=="}]
    path = tmp_path / "a.gltf"
    path.write_text(json.dumps(g.js))
    if length:
        assert read_gltf(path).scene.images[0].data == b"\0"
    else:
        assert refusal(path) == "/buffers/0/byteLength: 0 is not an integer >= 1"


@pytest.mark.parametrize("ext", [{}, {"fallback": False}, {"other": 1}])
def test_a_meshopt_buffer_that_is_no_fallback_is_read(tmp_path, ext):
    g = Gltf()
    rigid_triangle(g)
    path = g.save(tmp_path / "a.gltf")
    js = json.loads(path.read_text())
    js["buffers"][0]["extensions"] = {"EXT_meshopt_compression": ext, "KHR_other": 3}
    path.write_text(json.dumps(js))
    np.testing.assert_array_equal(read_gltf(path).meshes[0].positions, TRIANGLE)


def test_two_influence_sets_are_read_side_by_side(tmp_path):
    """JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1: eight influences a vertex, the second set
    after the first, as the specification numbers them."""
    g = Gltf()
    prim = skinned_triangle(g, joints=((0, 1, 2, 3),) * 3, weights=((0.25, 0.25, 0.125, 0.125),)
                            * 3, joint_nodes=8)
    prim["attributes"]["JOINTS_1"] = g.accessor(((4, 5, 6, 7),) * 3, UBYTE, "VEC4")
    prim["attributes"]["WEIGHTS_1"] = g.accessor(((0.0625, 0.0625, 0.0625, 0.0625),) * 3,
                                                 FLOAT, "VEC4")
    mesh = read_gltf(g.save(tmp_path / "a.gltf")).meshes[0]
    assert mesh.joints.tolist() == [list(range(8))] * 3
    assert mesh.weights.tolist() == [[0.25, 0.25, 0.125, 0.125] + [0.0625] * 4] * 3


def test_a_morph_target_of_the_wrong_count_is_named_by_its_own_pointer(tmp_path):
    g = Gltf()
    prim = rigid_triangle(g)
    prim["targets"] = [{"POSITION": g.accessor([[0.0, 0.0, 1.0]] * 2, FLOAT, "VEC3")}]
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        f"{P0}/targets/0/POSITION: accessor 1 holds 2 values for 3 vertices")


def test_a_tangent_of_three_components_is_refused(tmp_path):
    """TANGENT is VEC4 (xyz and the bitangent's sign w)."""
    g = Gltf()
    prim = rigid_triangle(g)
    prim["attributes"]["TANGENT"] = g.accessor([[1.0, 0.0, 0.0]] * 3, FLOAT, "VEC3")
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        f"{P0}/attributes/TANGENT: accessor 1 is FLOAT VEC3; expected VEC4 of FLOAT")


def test_a_mesh_keeps_its_name_and_default_morph_weights(tmp_path):
    g = Gltf()
    prim = rigid_triangle(g)
    prim["targets"] = [{"POSITION": g.accessor([[0.0, 0.0, 1.0]] * 3, FLOAT, "VEC3")}]
    g.js["meshes"][0].update(name="body", weights=[0.5])
    g.js["meshes"].append({"name": 7, "weights": "x", "primitives": []})  # neither is kept
    info = read_gltf(g.save(tmp_path / "a.gltf")).scene.meshes
    assert [(m.name, m.weights) for m in info] == [("body", [0.5]), (None, None)]


@pytest.mark.parametrize(("where", "key"), [("/animations/0/samplers/0", "input"),
                                          ("/bufferViews/0", "buffer")])
def test_a_required_index_left_out_is_named(tmp_path, where, key):
    """glTF requires a sampler's input and a buffer view's buffer."""
    g = Gltf()
    rigid_triangle(g)
    animated(g, [{"sampler": 0, "target": {"node": 0, "path": "translation"}}])
    path = g.save(tmp_path / "a.gltf")
    js = json.loads(path.read_text())
    obj = js
    for part in where.strip("/").split("/"):
        obj = obj[int(part)] if part.isdigit() else obj[part]
    del obj[key]
    path.write_text(json.dumps(js))
    assert refusal(path) == f"{where}: has no {key!r}"


def test_a_skin_keeps_its_extras(tmp_path):
    g = Gltf()
    skinned_triangle(g)
    g.js["skins"][0]["extras"] = {"rig": "arm"}
    assert read_gltf(g.save(tmp_path / "a.gltf")).skins[0].extras == {"extras": {"rig": "arm"}}
