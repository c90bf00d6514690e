"""Hostile and broken glTF: every bad file is one ``Error: <file>: <pointer>: <what>`` line.

Each case edits the cylinder as an embedded .gltf (``Doc`` from helpers.gltf_docs), then
``convert``, ``bake`` and ``inspect`` must all exit 2 with that one line and write nothing:
no traceback, no crash, no huge allocation, no silently wrong rig. Files that are unusual but
valid (quantized attributes, optional extensions, sparse accessors, skins differing by a bind
transform) are read and checked against three.js.
"""

import json

import numpy as np
import pytest
from helpers.command import run
from helpers.gltf_docs import Doc, all_positions, diag
from helpers.oracles import ENGINES, assert_valid, replay

from skin2gltf.bake import bake_cache
from skin2gltf.errors import Skin2GltfError
from skin2gltf.evaluate import pose
from skin2gltf.generate import cylinder
from skin2gltf.io import caches
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.io.gltf_write import write_gltf

POS = 1  # the cylinder's POSITION accessor, in buffer view 1 (see write_gltf)
IBM = 0


@pytest.fixture
def doc(tmp_path):
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    return Doc(src)


def prim(d: Doc) -> dict:
    return d.js["meshes"][0]["primitives"][0]


def add_view(d: Doc, arr: np.ndarray) -> int:
    """Append ``arr``'s bytes as a buffer view without an accessor; its index."""
    d.data += b"\0" * ((-len(d.data)) % 4)
    d.js["bufferViews"].append({"buffer": 0, "byteOffset": len(d.data), "byteLength": arr.nbytes})
    d.data += arr.tobytes()
    return len(d.js["bufferViews"]) - 1


def add_sparse(d: Doc, indices, values, ctype=5123) -> dict:
    dt = {5121: "u1", 5123: "<u2", 5125: "<u4", 5126: "<f4"}[ctype]
    sparse = {"count": len(indices),
              "indices": {"bufferView": add_view(d, np.asarray(indices, dt)),
                          "componentType": ctype},
              "values": {"bufferView": add_view(d, np.asarray(values, "<f4"))}}
    d.js["accessors"][POS]["sparse"] = sparse
    return sparse


def refused(src, tmp_path, pointer: str, message: str) -> None:
    before = sorted(p.name for p in tmp_path.iterdir())
    for cmd in (["convert", src, "-o", tmp_path / "o.glb"],
                ["bake", src, "-o", tmp_path / "o.npz"], ["inspect", src]):
        r = run(*cmd)
        assert r.exit_code == 2, (cmd[0], r.output, r.exception)
        errors = r.stderr.splitlines()  # exactly one line, the Error: line
        assert len(errors) == 1 and errors[0].startswith("Error: "), r.stderr
        assert src.name in errors[0], r.stderr
        assert "Traceback" not in r.output
        assert f": {pointer}" in errors[0] and message in errors[0], errors[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# ---- the cases: each edits the document and returns (pointer, message) ---------------------

CASES = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


# 1. accessor decoding never reads memory it does not own


@case
def huge_negative_stride(d):
    d.js["bufferViews"][1]["byteStride"] = -100000000
    return "/bufferViews/1/byteStride", "-100000000 is not an integer >= 4"


@case
def stride_too_large(d):
    d.js["bufferViews"][1]["byteStride"] = 100000000
    return "/bufferViews/1/byteStride", "is not a multiple of 4 from 4 to 252"


@case
def stride_not_multiple_of_4(d):
    d.js["bufferViews"][1]["byteStride"] = 14
    return "/bufferViews/1/byteStride", "14 is not a multiple of 4"


@case
def stride_smaller_than_element(d):
    d.js["bufferViews"][1]["byteStride"] = 4
    return "/bufferViews/1/byteStride", "less than the 12 bytes"


@case
def stride_as_string(d):
    d.js["bufferViews"][1]["byteStride"] = "12"
    return "/bufferViews/1/byteStride", "'12' is not an integer"


@case
def negative_accessor_offset(d):
    d.js["accessors"][POS]["byteOffset"] = -64
    return f"/accessors/{POS}/byteOffset", "-64 is not an integer >= 0"


@case
def string_accessor_offset(d):
    d.js["accessors"][POS]["byteOffset"] = "abc"
    return f"/accessors/{POS}/byteOffset", "'abc' is not an integer"


@case
def misaligned_accessor_offset(d):
    d.js["accessors"][POS]["byteOffset"] = 2
    return f"/accessors/{POS}/byteOffset", "not a multiple of the 4-byte component"


@case
def misaligned_view_offset(d):
    d.js["bufferViews"][1]["byteOffset"] += 2
    d.js["bufferViews"][1]["byteLength"] -= 4
    d.js["accessors"][POS]["count"] -= 1
    return f"/accessors/{POS}/byteOffset", "at byte 194 of the buffer"


@case
def accessor_offset_past_view(d):
    d.js["accessors"][POS]["byteOffset"] = d.js["bufferViews"][1]["byteLength"]
    return f"/accessors/{POS}", "reaches past the end of buffer view 1"


@case
def negative_view_offset(d):
    d.js["bufferViews"][1]["byteOffset"] = -4
    return "/bufferViews/1/byteOffset", "-4 is not an integer >= 0"


@case
def view_past_buffer(d):
    d.js["bufferViews"][1]["byteLength"] += 10**6
    return "/bufferViews/1", "reach past the end of buffer 0"


@case
def boolean_view_length(d):
    d.js["bufferViews"][1]["byteLength"] = True
    return "/bufferViews/1/byteLength", "True is not an integer >= 1"


@case
def view_of_a_missing_buffer(d):
    d.js["bufferViews"][1]["buffer"] = 3
    return "/bufferViews/1/buffer", "3 is not a valid buffers index"


@case
def terabyte_count(d):
    d.js["accessors"][POS]["count"] = 10**12
    return f"/accessors/{POS}", "reaches past the end of buffer view 1"


@case
def terabyte_count_without_data(d):
    del d.js["accessors"][POS]["bufferView"]
    d.js["accessors"][POS]["count"] = 10**12
    return f"/accessors/{POS}/count", "decoded bytes in all is more than the limit"


@case
def boolean_count(d):
    d.js["accessors"][POS]["count"] = True
    return f"/accessors/{POS}/count", "True is not an integer >= 1"


@case
def float_component_type(d):
    d.js["accessors"][POS]["componentType"] = 5126.0
    return f"/accessors/{POS}/componentType", "5126.0 is not a component type"


@case
def list_accessor_type(d):
    d.js["accessors"][POS]["type"] = ["VEC3"]
    return f"/accessors/{POS}/type", "['VEC3'] is not an accessor type"


@case
def string_normalized(d):
    d.js["accessors"][3]["normalized"] = "yes"
    return "/accessors/3/normalized", "expected true or false"


@case
def normalized_float(d):
    d.js["accessors"][POS]["normalized"] = True
    return f"/accessors/{POS}/normalized", "FLOAT cannot be normalized"


@case
def sparse_float_indices(d):
    add_sparse(d, [3, 10], [[9, 9, 9], [8, 8, 8]], ctype=5126)
    return f"/accessors/{POS}/sparse/indices/componentType", "5126 is not UNSIGNED_BYTE"


@case
def sparse_negative_count(d):
    add_sparse(d, [3, 10], [[9, 9, 9], [8, 8, 8]])["count"] = -1
    return f"/accessors/{POS}/sparse/count", "-1 is not an integer >= 1"


@case
def sparse_count_above_accessor_count(d):
    add_sparse(d, [3, 10], [[9, 9, 9], [8, 8, 8]])["count"] = 59
    return f"/accessors/{POS}/sparse/count", "59 is more than the accessor's count 58"


@case
def sparse_index_out_of_range(d):
    add_sparse(d, [3, 58], [[9, 9, 9], [8, 8, 8]])
    return f"/accessors/{POS}/sparse/indices", "index 58 is not below the accessor's count 58"


@case
def sparse_indices_not_increasing(d):
    add_sparse(d, [10, 3], [[9, 9, 9], [8, 8, 8]])
    return f"/accessors/{POS}/sparse/indices", "are not strictly increasing"


@case
def sparse_negative_offset(d):
    add_sparse(d, [3, 10], [[9, 9, 9], [8, 8, 8]])["indices"]["byteOffset"] = -2
    return f"/accessors/{POS}/sparse/indices/byteOffset", "-2 is not an integer >= 0"


@case
def sparse_values_past_their_view(d):
    add_sparse(d, [3, 10], [[9, 9, 9], [8, 8, 8]])["values"]["byteOffset"] = 4
    return f"/accessors/{POS}/sparse/values", "reaches past the end of buffer view"


@case
def sparse_that_is_not_an_object(d):
    d.js["accessors"][POS]["sparse"] = [1]
    return f"/accessors/{POS}/sparse", "is not an object"


# 2. required extensions that change decoding are refused


@case
def pointer_animation_required_after_an_ignorable_one(d):
    d.js["extensionsRequired"] = ["KHR_materials_unlit", "KHR_animation_pointer"]
    return "/extensionsRequired/1", "extension 'KHR_animation_pointer' is not supported"


@case
def instancing_required(d):
    d.js["extensionsRequired"] = ["EXT_mesh_gpu_instancing"]
    return "/extensionsRequired/0", "'EXT_mesh_gpu_instancing' is not supported"


@case
def required_extensions_not_an_array(d):
    d.js["extensionsRequired"] = "KHR_draco_mesh_compression"
    return "/extensionsRequired", "expected an array"


@case
def optional_draco_without_fallback(d):
    d.js["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    prim(d)["extensions"] = {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {
        "POSITION": 0}}}
    del d.js["accessors"][POS]["bufferView"]
    return ("/meshes/0/primitives/0/extensions/KHR_draco_mesh_compression",
            "cannot decode the Draco data")


@case
def meshopt_fallback_buffer(d):
    d.js["extensionsUsed"] = ["EXT_meshopt_compression"]
    d.js["buffers"].append({"byteLength": 4096,
                            "extensions": {"EXT_meshopt_compression": {"fallback": True}}})
    d.js["bufferViews"][1]["buffer"] = 1
    return "/buffers/1/extensions", "only compressed buffer views may point at it"


@case
def quantized_position_without_the_extension(d):
    p = np.round(d.accessor(POS) * 1000).astype("<i2")
    prim(d)["attributes"]["POSITION"] = d.add(p, "VEC3", 5122)
    return "/meshes/0/primitives/0/attributes/POSITION", "is SHORT VEC3; expected VEC3 of FLOAT"


# 3. skins that share joints but not inverse bind matrices


def second_skinned_node(d, ibm_t: np.ndarray) -> None:
    """A second node showing mesh 0 through skin 1: the same joints, IBMs (J, 4, 4) given
    transposed (as glTF stores them)."""
    acc = d.add(ibm_t.reshape(-1, 16).astype("<f4"), "MAT4", 5126)
    d.js["skins"].append({"joints": list(d.js["skins"][0]["joints"]), "inverseBindMatrices": acc})
    d.js["nodes"].append({"name": "second", "mesh": 0, "skin": 1})
    d.js["scenes"][0]["nodes"].append(len(d.js["nodes"]) - 1)


@case
def skin_with_a_joint_twice(d):
    d.js["skins"][0]["joints"] = [0, 1, 1]
    return "/skins/0/joints/2", "node 1 is already joint 1"


@case
def skin_with_boolean_joint(d):
    d.js["skins"][0]["joints"] = [0, True, 2]
    return "/skins/0/joints/1", "True is not a valid nodes index"


@case
def too_few_inverse_binds(d):
    d.js["accessors"][IBM]["count"] = 2
    return "/skins/0/inverseBindMatrices", "holds 2 MAT4 for 3 joints"


# 4. what used to traceback


@case
def node_cycle(d):
    d.js["nodes"][0]["children"] = [1]
    d.js["nodes"][1]["children"] = [0]
    return "/nodes/0/children", "the node hierarchy has a cycle"


@case
def node_is_its_own_child(d):
    d.js["nodes"][1]["children"] = []
    d.js["nodes"][2]["children"] = [2]
    return "/nodes/2/children", "child 2 is also an ancestor of node 2"


@case
def node_with_two_parents(d):
    d.js["nodes"][3]["children"] = [2]
    return "/nodes/2", "has more than one parent"


@case
def matrix_as_string(d):
    del d.js["nodes"][1]["translation"]
    d.js["nodes"][1]["matrix"] = "abc"
    return "/nodes/1/matrix", "expected 16 numbers"


@case
def matrix_with_booleans(d):
    d.js["nodes"][1]["matrix"] = [True] + [0] * 15
    return "/nodes/1/matrix", "expected 16 numbers"


@case
def matrix_with_shear(d):
    m = np.eye(4)
    m[0, 1] = 0.5
    d.js["nodes"][1]["matrix"] = m.T.reshape(-1).tolist()
    return "/nodes/1/matrix", "shears"


@case
def translation_with_a_string(d):
    d.js["nodes"][1]["translation"] = [0, "2", 0]
    return "/nodes/1/translation", "expected 3 numbers"


@case
def translation_overflowing(d):
    d.js["nodes"][1]["translation"] = [0, 10**400, 0]
    return "/nodes/1/translation/1", "the number 100000000000...(401 characters) is out of range"


@case
def sampler_not_an_object(d):
    d.js["animations"][0]["samplers"][0] = 5
    return "/animations/0/samplers/0", "is not an object"


@case
def channel_not_an_object(d):
    d.js["animations"][0]["channels"][1] = "x"
    return "/animations/0/channels/1", "is not an object"


@case
def node_that_is_a_number(d):
    d.js["nodes"].append(7)
    return "/nodes/4", "is not an object"


@case
def primitive_that_is_a_string(d):
    d.js["meshes"][0]["primitives"][0] = "x"
    return "/meshes/0/primitives/0", "is not an object"


@case
def no_primitives(d):
    d.js["meshes"][0]["primitives"] = []
    return "/meshes/0/primitives", "is empty"


@case
def animations_object(d):
    d.js["animations"] = {"0": d.js["animations"][0]}
    return "/animations", "expected an array"


@case
def accessors_object(d):
    d.js["accessors"] = dict(enumerate(d.js["accessors"]))
    return "/accessors", "expected an array"


@case
def no_vertices(d):
    d.js["accessors"][POS]["count"] = 0
    return "/meshes/0/primitives/0", "has no vertices"


@case
def position_vec2(d):
    d.js["accessors"][POS]["type"] = "VEC2"
    return "/meshes/0/primitives/0/attributes/POSITION", "is FLOAT VEC2; expected VEC3"


@case
def position_unsigned_bytes(d):
    d.js["accessors"][POS]["componentType"] = 5121
    return "/meshes/0/primitives/0/attributes/POSITION", "is UNSIGNED_BYTE VEC3"


@case
def normals_count_differs(d):
    d.js["accessors"][2]["count"] = 57
    return "/meshes/0/primitives/0/attributes/NORMAL", "holds 57 values for 58 vertices"


@case
def float_joints(d):
    j = d.accessor(3).astype("<f4")
    prim(d)["attributes"]["JOINTS_0"] = d.add(j, "VEC4", 5126)
    return "/meshes/0/primitives/0/attributes/JOINTS_0", "is FLOAT VEC4"


@case
def unnormalized_integer_weights(d):
    w = np.round(d.accessor(4) * 255).astype("u1")
    prim(d)["attributes"]["WEIGHTS_0"] = d.add(w, "VEC4", 5121)
    return "/meshes/0/primitives/0/attributes/WEIGHTS_0", "is UNSIGNED_BYTE VEC4"


@case
def joints_1_without_weights_1(d):
    prim(d)["attributes"]["JOINTS_1"] = 3
    return "/meshes/0/primitives/0/attributes", "has no WEIGHTS_1"


@case
def joints_2_without_joints_1(d):
    prim(d)["attributes"]["JOINTS_2"] = 3
    prim(d)["attributes"]["WEIGHTS_2"] = 4
    return "/meshes/0/primitives/0/attributes", "has no JOINTS_1"


@case
def float_indices(d):
    d.js["accessors"][5]["componentType"] = 5126
    d.js["accessors"][5]["count"] = 120
    return "/meshes/0/primitives/0/indices", "is FLOAT SCALAR"


@case
def mode_as_string(d):
    prim(d)["mode"] = "4"
    return "/meshes/0/primitives/0/mode", "'4' is not a primitive mode"


@case
def attribute_index_not_an_int(d):
    prim(d)["attributes"]["TANGENT"] = "2"
    return "/meshes/0/primitives/0/attributes/TANGENT", "'2' is not a valid accessors index"


@case
def integer_key_times(d):
    d.js["accessors"][7]["componentType"] = 5125
    return "/animations/0/samplers/0/input", "is UNSIGNED_INT SCALAR"


@case
def unnormalized_integer_rotations(d):
    d.js["accessors"][8]["componentType"] = 5122
    return "/animations/0/samplers/1/output", "is SHORT VEC4"


@case
def unknown_interpolation(d):
    d.js["animations"][0]["samplers"][0]["interpolation"] = "CUBIC"
    return "/animations/0/samplers/0/interpolation", "'CUBIC' is not one of"


@case
def unknown_target_path(d):
    d.js["animations"][0]["channels"][0]["target"]["path"] = "position"
    return "/animations/0/channels/0/target/path", "'position' is not an animation path"


@case
def two_channels_on_one_target(d):
    d.js["animations"][0]["channels"].append(d.js["animations"][0]["channels"][0])
    return "/animations/0/channels/2/target", "translation of node 1 is already animated by " \
        "channel 0"


@case
def sampler_index_is_a_string(d):
    d.js["animations"][0]["channels"][0]["sampler"] = "0"
    return "/animations/0/channels/0/sampler", "'0' is not a valid sampler index"


# 5. channels on nodes that do not exist are refused, not skipped


@case
def channel_on_node_99(d):
    d.js["animations"][0]["channels"].append({"sampler": 0,
                                              "target": {"node": 99, "path": "translation"}})
    return "/animations/0/channels/2/target/node", "99 is not a valid nodes index"


@case
def channel_on_a_string_node(d):
    d.js["animations"][0]["channels"][1]["target"]["node"] = "1"
    return "/animations/0/channels/1/target/node", "'1' is not a valid nodes index"


@case
def channel_on_a_boolean_node(d):
    d.js["animations"][0]["channels"][1]["target"]["node"] = True
    return "/animations/0/channels/1/target/node", "True is not a valid nodes index"


@pytest.mark.parametrize("name", list(CASES))
def test_bad_gltf_gives_one_error_line_with_a_pointer(name, doc, tmp_path):
    pointer, message = CASES[name](doc)
    src = doc.save(tmp_path / f"{name}.gltf")
    refused(src, tmp_path, pointer, message)


@pytest.mark.parametrize(("text", "message"), [
    ('{"asset": {"version": "2.0"}, "x": ' + "[" * 100000 + "]" * 100000 + "}",
     "/x" + "/0" * 63 + ": nested deeper than 64 levels"),
    ('{"asset": {"version": "2.0"}', "not a glTF file: invalid JSON")])
def test_deep_or_broken_json(text, message, tmp_path):
    src = tmp_path / "deep.gltf"
    src.write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    r = run("convert", src, "-o", tmp_path / "o.glb")
    assert r.exit_code == 2 and message in r.stderr, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# ---- unusual but valid: read, and read as three.js reads it -----------------------------------


def _three_agrees(src, rig, tol_of_diag=1e-5):
    """three.js and Babylon.js both play ``src`` as our evaluation of ``rig`` says."""
    times = np.linspace(0.0, rig.animations[0].duration, 7)
    ours = np.concatenate(pose(rig, rig.animations[0], times), axis=1)
    for engine in ENGINES:
        theirs = all_positions(replay(src, times, clip=0, engine=engine))
        assert ours.shape == theirs.shape, engine
        err = np.abs(ours - theirs).max()
        assert err <= tol_of_diag * diag(theirs), f"{engine}: {err:.3g}"
    return ours


def test_ignorable_required_extensions_are_read(doc, tmp_path):
    names = ["KHR_materials_unlit", "KHR_texture_transform", "KHR_lights_punctual",
             "KHR_mesh_quantization"]
    doc.js["extensionsUsed"] = doc.js["extensionsRequired"] = names
    src = doc.save(tmp_path / "ext.gltf")
    r = run("convert", src, "-o", tmp_path / "o.glb")
    assert r.exit_code == 0, r.output


def test_quantized_attributes_decode_as_khr_mesh_quantization_says(doc, tmp_path):
    base = doc.save(tmp_path / "plain.gltf")
    p = doc.accessor(POS).astype(np.float64)
    n = doc.accessor(2).astype(np.float64)
    # Positions as raw int16 millimetres; the inverse binds scale them back to metres.
    q = np.zeros((p.shape[0], 4), "<i2")
    q[:, :3] = np.round(p * 1000)
    view = add_view(doc, q)
    doc.js["bufferViews"][view].update(byteStride=8, target=34962)
    doc.js["accessors"].append({"bufferView": view, "componentType": 5122, "count": q.shape[0],
                                "type": "VEC3", "min": q[:, :3].min(0).tolist(),
                                "max": q[:, :3].max(0).tolist()})
    prim(doc)["attributes"]["POSITION"] = len(doc.js["accessors"]) - 1
    # Normals as normalised int8, padded to 4 bytes.
    qn = np.zeros((n.shape[0], 4), "i1")
    qn[:, :3] = np.round(n * 127)
    view = add_view(doc, qn)
    doc.js["bufferViews"][view].update(byteStride=4, target=34962)
    doc.js["accessors"].append({"bufferView": view, "componentType": 5120, "normalized": True,
                                "count": n.shape[0], "type": "VEC3"})
    prim(doc)["attributes"]["NORMAL"] = len(doc.js["accessors"]) - 1
    # Texture coordinates as normalised uint16.
    uv = np.column_stack([np.linspace(0, 1, p.shape[0]), np.linspace(1, 0, p.shape[0])])
    quv = np.round(uv * 65535).astype("<u2")
    prim(doc)["attributes"]["TEXCOORD_0"] = doc.add(quv, "VEC2", 5123, normalized=True,
                                                    target=34962)
    ibm_t = doc.accessor(IBM).reshape(-1, 4, 4).astype(np.float64)
    ibm_t[:, :3, :] *= 1e-3  # (IBM @ S)^T = S @ IBM^T
    doc.js["skins"][0]["inverseBindMatrices"] = doc.add(ibm_t.reshape(-1, 16).astype("<f4"),
                                                        "MAT4", 5126)
    doc.js["extensionsUsed"] = doc.js["extensionsRequired"] = ["KHR_mesh_quantization"]
    src = doc.save(tmp_path / "quantized.gltf")
    assert_valid(src)

    mesh = read_gltf(src).meshes[0]
    assert np.array_equal(mesh.positions, q[:, :3])  # raw values, not normalised
    assert np.abs(mesh.normals - qn[:, :3] / 127.0).max() < 1e-12
    assert np.abs(mesh.uvs - uv).max() <= 0.5 / 65535 + 1e-12
    ours = _three_agrees(src, read_gltf(src))
    plain = _three_agrees(base, read_gltf(base))
    assert np.abs(ours - plain).max() <= 1e-3 * diag(plain)  # millimetre quantization


def test_sparse_positions_are_applied(doc, tmp_path):
    add_sparse(doc, [3, 10], [[9, 9, 9], [8, 8, 8]])
    src = doc.save(tmp_path / "sparse.gltf")
    before = doc.accessor(POS)
    got = read_gltf(src).meshes[0].positions
    assert np.array_equal(got[[3, 10]], [[9, 9, 9], [8, 8, 8]])
    keep = np.setdiff1d(np.arange(before.shape[0]), [3, 10])
    assert np.array_equal(got[keep], before[keep])


def test_strided_positions_are_read(doc, tmp_path):
    p = doc.accessor(POS)
    padded = np.zeros((p.shape[0], 5), "<f4")
    padded[:, 1:4] = p
    view = add_view(doc, padded)
    doc.js["bufferViews"][view]["byteStride"] = 20
    doc.js["accessors"].append({"bufferView": view, "byteOffset": 4, "componentType": 5126,
                                "count": p.shape[0], "type": "VEC3"})
    prim(doc)["attributes"]["POSITION"] = len(doc.js["accessors"]) - 1
    src = doc.save(tmp_path / "strided.gltf")
    assert np.array_equal(read_gltf(src).meshes[0].positions, p)


@pytest.mark.parametrize("kind", ["one_bind_transform", "unrelated", "other_joints"])
def test_several_skins_are_kept_and_play_as_in_three(kind, doc, tmp_path):
    from scipy.spatial.transform import Rotation

    ibm_t = doc.accessor(IBM).reshape(-1, 4, 4).astype(np.float64)
    if kind == "one_bind_transform":
        x = np.eye(4)
        x[:3, :3] = Rotation.from_euler("y", 40, degrees=True).as_matrix()
        x[:3, 3] = [1.5, 0.0, -0.5]
        ibm_t = x.T @ ibm_t  # (IBM @ X)^T = X^T @ IBM^T
    elif kind == "unrelated":
        ibm_t[1, 3, :3] += [0.0, 1.0, 0.0]  # one joint bound elsewhere
    second_skinned_node(doc, ibm_t)
    if kind == "other_joints":
        doc.js["skins"][1]["joints"] = [0, 2, 1]
    src = doc.save(tmp_path / "two_skins.gltf")
    rig = read_gltf(src)
    assert len(rig.skins) == 2 and [m.skin for m in rig.meshes] == [0, 1]
    assert np.array_equal(rig.meshes[0].positions, rig.meshes[1].positions)
    _three_agrees(src, rig)
    out = tmp_path / "again.glb"
    r = run("convert", src, "-o", out)
    assert r.exit_code == 0, r.output
    times = np.linspace(0.0, rig.animations[0].duration, 9)
    a = all_positions(replay(src, times, clip=0))
    b = all_positions(replay(out, times, clip=0))
    assert np.abs(a - b).max() <= 1e-5 * diag(a)


def test_lines_and_points_are_noted_not_refused(doc, tmp_path):
    doc.js["meshes"][0]["primitives"].append(dict(prim(doc), mode=1))
    src = doc.save(tmp_path / "lines.gltf")
    rig = read_gltf(src)
    assert len(rig.meshes) == 1
    assert any("/meshes/0/primitives/1: points or lines (mode 1)" in n for n in rig.notes)


def test_channel_on_a_node_off_the_skin_is_kept(doc, tmp_path):
    doc.js["nodes"].append({"name": "prop"})
    doc.js["scenes"][0]["nodes"].append(4)
    doc.js["animations"][0]["channels"].append({"sampler": 0,
                                                "target": {"node": 4, "path": "translation"}})
    src = doc.save(tmp_path / "prop.gltf")
    rig = read_gltf(src)
    assert len(rig.animations[0].channels) == 3
    prop = rig.skeleton.names.index("prop")
    assert any(c.node == prop for c in rig.animations[0].channels)
    out = tmp_path / "o.gltf"
    assert run("convert", src, "-o", out, "--embed").exit_code == 0
    js = json.loads(out.read_text())
    node = [n.get("name") for n in js["nodes"]].index("prop")
    assert {"node": node, "path": "translation"} in [c["target"] for c in
                                                    js["animations"][0]["channels"]]


# ---- the vertex-animation cache reader uses the same checked parser ---------------------------


@pytest.fixture
def morph(tmp_path):
    rig = cylinder(weights="linear", segments=8, rings=5)
    path = tmp_path / "m.gltf"
    bake_cache(rig, rig.animation(None), np.arange(4) / 30.0, path, normals=True)
    return path


def _edit_json(path, edit):
    js = json.loads(path.read_text())
    edit(js)
    path.write_text(json.dumps(js))


@pytest.mark.parametrize("edit,pointer,message", [
    (lambda js: js["buffers"][0].update(uri="../m.bin"), "/buffers/0/uri", "leaves the file's"),
    (lambda js: js["buffers"][0].update(uri="gone.bin"), "/buffers/0/uri", "cannot read"),
    (lambda js: js["accessors"][0].update(count=10**12), "/accessors/0", "reaches past"),
    (lambda js: js["bufferViews"][0].update(byteOffset=-12), "/bufferViews/0/byteOffset",
     "is not an integer >= 0"),
    (lambda js: js["animations"][0]["channels"][0]["target"].update(node=9),
     "/animations/0/channels/0/target/node", "9 is not a valid nodes index"),
    (lambda js: js["meshes"][0]["primitives"][0]["targets"].pop(),
     "/meshes/0/primitives/0/targets", "3 morph targets for 4 frames"),
    (lambda js: js.update(extensionsRequired=["EXT_mesh_gpu_instancing"]),
     "/extensionsRequired/0", "is not supported"),
])
def test_bad_morph_cache_is_refused_with_a_pointer(morph, edit, pointer, message):
    _edit_json(morph, edit)
    with pytest.raises(Skin2GltfError) as e:
        caches.read_cache(morph)
    assert str(e.value).startswith(f"{morph}: {pointer}: ") and message in str(e.value)


def test_skinned_gltf_is_not_a_morph_cache(doc, tmp_path):
    src = doc.save(tmp_path / "skinned.gltf")
    with pytest.raises(Skin2GltfError, match="target/path: is not 'weights'"):
        caches.read_cache(src)


def test_missing_morph_bin_beside_a_cache(morph):
    (morph.parent / json.loads(morph.read_bytes())["buffers"][0]["uri"]).unlink()
    with pytest.raises(Skin2GltfError, match=r"/buffers/0/uri: cannot read"):
        caches.read_cache(morph)


def test_triangle_list_with_a_partial_triangle_is_refused(tmp_path):
    from helpers.gltf_docs import Doc

    from skin2gltf.generate import cylinder
    from skin2gltf.io.gltf_read import read_gltf
    from skin2gltf.io.gltf_write import write_gltf

    src = tmp_path / "base.gltf"
    write_gltf(cylinder(segments=4, rings=2, caps=False), src, embed=True)
    d = Doc(src)
    prim = d.js["meshes"][0]["primitives"][0]
    idx = d.accessor(prim["indices"])[:, 0]
    prim["indices"] = d.add(idx[:-1].copy(), "SCALAR", 5123, target=34963)
    bad = d.save(tmp_path / "partial.gltf")
    with pytest.raises(Skin2GltfError, match="/meshes/0/primitives/0/indices: 23 indices do "
                                             "not make whole triangles"):
        read_gltf(bad)
