"""gltf_read: buffers and images in files beside the glTF, data URIs, node transforms given
as numbers, skins and cycles: the values read and the exact refusals."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers.gltf_build import FLOAT, TRIANGLE, Gltf, refusal

from skin2gltf.io.gltf_read import read_gltf


def external(tmp_path: Path, uri: str, file_bytes: bytes | None = None) -> Path:
    """A rigid triangle whose buffer is the file ``uri`` (holding ``file_bytes``, by default
    the triangle's 36 bytes)."""
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": g.accessor(TRIANGLE, FLOAT, "VEC3")}}]}]
    g.js["buffers"] = [{"byteLength": len(g.data), "uri": uri}]
    if file_bytes is not None or not uri.startswith("data:"):
        (tmp_path / "bin.bin").write_bytes(bytes(g.data) if file_bytes is None else file_bytes)
    path = tmp_path / "a.gltf"
    path.write_text(json.dumps(g.js))
    return path


def test_a_buffer_in_a_file_beside_is_read_up_to_its_byte_length(tmp_path):
    data = np.asarray(TRIANGLE, "<f4").tobytes()
    path = external(tmp_path, "bin.bin", data + b"\xff" * 64)
    np.testing.assert_array_equal(read_gltf(path).meshes[0].positions, TRIANGLE)


def test_only_the_byte_length_of_a_large_file_counts_as_input(tmp_path):
    """A 2 MB file of which the buffer takes 36 bytes is 36 bytes of input, so that 1.2 MB
    decoded from a buffer-less accessor is refused as a decompression bomb (it would be
    allowed against the whole file's size)."""
    data = np.asarray(TRIANGLE, "<f4").tobytes()
    path = external(tmp_path, "bin.bin", data + b"\0" * (2 << 20))
    js = json.loads(path.read_text())
    js["accessors"].append({"componentType": FLOAT, "count": 50_001, "type": "VEC3"})
    js["meshes"][0]["primitives"].append({"attributes": {"POSITION": 1}})
    path.write_text(json.dumps(js))
    input_bytes = len(path.read_bytes()) + 36
    decoded = 36 * 8 // 4 + 50_001 * 24
    assert refusal(path) == (
        f"/accessors/1/count: {input_bytes:,} bytes of input expand to {decoded:,} decoded "
        f"bytes, over 1,000 times their size (the limit is {input_bytes * 1000:,}, exceeded by "
        f"{decoded - input_bytes * 1000:,}); a decompression bomb? --allow-large reads it "
        "anyway")


def test_a_missing_buffer_file_is_refused_naming_it(tmp_path):
    path = external(tmp_path, "none%20here.bin")
    assert refusal(path) == (f"/buffers/0/uri: cannot read {tmp_path}/none here.bin: No such "
                             "file or directory")


@pytest.mark.parametrize(("uri", "what"), [
    ("%ff.bin", "'%ff.bin' is not UTF-8 once percent-decoded"),
    ("/etc/passwd", "'/etc/passwd': only relative paths and data: URIs are read"),
    ("http://x/y.bin", "'http://x/y.bin': only relative paths and data: URIs are read"),
    ("../y.bin", "'../y.bin' leaves the file's folder"),
    ("/" + "y" * 99, f"'/{'y' * 79}': only relative paths and data: URIs are read"),  # 80 shown
    ("a%00b", "'a%00b' holds a NUL or control character"),
    ("x" * 90, f"'{'x' * 80}' is too long" if os.name != "nt" else None),
])
def test_a_bad_buffer_uri_is_refused_before_the_file_system_sees_it(tmp_path, uri, what):
    if what is None:
        pytest.skip("names are shorter on Windows")
    path = external(tmp_path, uri)
    msg = refusal(path)
    if "too long" in what:  # 90 characters is not too long for a file name: read and missing
        assert msg.startswith(f"/buffers/0/uri: cannot read {tmp_path}/{'x' * 90}: "), msg
    else:
        assert msg == f"/buffers/0/uri: {what}"


@pytest.mark.parametrize(("uri", "what"), [
    ("data:application/octet-stream;base64,AAAA,AAAA", "invalid base64 data"),
    ("DATA:application/octet-stream;base64,AAAA",  # no data URI: a name with a scheme
     "'DATA:application/octet-stream;base64,AAAA': only relative paths and data: URIs are "
     "read"),
])
def test_data_uris_are_split_at_their_first_comma_and_named_in_lower_case(tmp_path, uri, what):
    assert refusal(external(tmp_path, uri)) == f"/buffers/0/uri: {what}"


# ---- node transforms given as numbers ---------------------------------------------------------

@pytest.mark.parametrize(("value", "what"), [
    ([1, 2], "expected 3 numbers"),
    ("abc", "expected 3 numbers"),
    ([1, True, 2], "expected 3 numbers"),
    ([1, "2", 3], "expected 3 numbers"),
    ([1e13, 0, 0], "a value 1e+13 is beyond ±1e+12, the bound on coordinates, scales and "
                   "weights"),
    ([99999999999999999999, 0, 0], "a value 1e+20 is beyond ±1e+12, the bound on "
                                   "coordinates, scales and weights"),
])
def test_a_translation_must_be_three_numbers_within_bounds(tmp_path, value, what):
    g = Gltf()
    g.js["nodes"] = [{"translation": value}]
    assert refusal(g.save(tmp_path / "a.gltf")) == f"/nodes/0/translation: {what}"


def test_integer_and_float_translations_are_read_as_float64(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{"translation": [1, 2.5, -3]}, {"translation": [2, 4, 6]}]
    rig = read_gltf(g.save(tmp_path / "a.gltf"))
    assert rig.skeleton.translations.dtype == np.float64
    assert rig.skeleton.translations.tolist() == [[1, 2.5, -3], [2, 4, 6]]


# ---- skins and cycles ---------------------------------------------------------------------------

def test_a_skin_without_joints_is_refused(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{}]
    g.js["skins"] = [{"joints": []}]
    assert refusal(g.save(tmp_path / "a.gltf")) == "/skins/0/joints: is empty"


def test_a_cycle_of_three_names_the_child_that_closes_it(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{"children": [1]}, {"children": [2]}, {"children": [0]}]
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/nodes/0/children: child 1 is also an ancestor of node 0: the node hierarchy has a "
        "cycle")


# ---- skin joints and inverse bind matrices ------------------------------------------------

def skin_doc(tmp_path: Path, joints: list, n_nodes: int = 3, ibm_count: int | None = None,
             ibm_type: str = "MAT4") -> Path:
    g = Gltf()
    g.js["nodes"] = [{} for _ in range(n_nodes)]
    g.js["skins"] = [{"joints": joints}]
    if ibm_count is not None:
        width = {"MAT4": 16, "VEC4": 4}[ibm_type]
        eye = np.eye(4).reshape(16)[:width]
        g.js["skins"][0]["inverseBindMatrices"] = g.accessor(np.tile(eye, (ibm_count, 1)),
                                                             FLOAT, ibm_type)
    return g.save(tmp_path / "s.gltf")


@pytest.mark.parametrize(("joints", "ibm", "kind", "what"), [
    ([0, 5], None, "MAT4", "/skins/0/joints/1: 5 is not a valid nodes index"),
    ([0, 2, 0], None, "MAT4", "/skins/0/joints/2: node 0 is already joint 0"),
    ([1, 2, 2], None, "MAT4", "/skins/0/joints/2: node 2 is already joint 1"),
    ([0, 1], 1, "MAT4", "/skins/0/inverseBindMatrices: accessor 0 holds 1 MAT4 for 2 joints"),
    ([0, 1], 2, "VEC4", "/skins/0/inverseBindMatrices: accessor 0 is FLOAT VEC4; expected MAT4 "
                        "of FLOAT"),
])
def test_a_skin_s_joints_and_binds_are_checked(tmp_path, joints, ibm, kind, what):
    assert refusal(skin_doc(tmp_path, joints, ibm_count=ibm, ibm_type=kind)) == what


def test_more_inverse_binds_than_joints_are_read_for_the_joints(tmp_path):
    rig = read_gltf(skin_doc(tmp_path, list(range(20)), n_nodes=20, ibm_count=21))
    np.testing.assert_array_equal(rig.skins[0].inverse_binds, np.tile(np.eye(4), (20, 1, 1)))


def test_skin_joints_are_counted_against_the_limit(tmp_path):
    from skin2gltf.errors import Skin2GltfError
    from skin2gltf.limits import Limits

    path = skin_doc(tmp_path, [0, 1, 2])
    with pytest.raises(Skin2GltfError) as info:
        read_gltf(path, Limits(joints=2))
    assert str(info.value) == (f"{path}: /skins/0/joints: 3 skin joints in all is more than "
                               "the limit of 2 (by 1); --allow-large reads it anyway")


# ---- node order -------------------------------------------------------------------------------

def test_nodes_are_ordered_roots_in_file_order_then_each_tree_depth_first(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{"name": "a"}, {"name": "root1"}, {"name": "root2", "children": [3, 0]},
                     {"name": "b", "children": [4]}, {"name": "c"}]
    sk = read_gltf(g.save(tmp_path / "a.gltf")).skeleton
    assert list(sk.names) == ["root1", "root2", "b", "c", "a"]
    assert list(sk.parents) == [-1, -1, 1, 2, 1]


def test_a_world_transform_overflowing_float64_is_refused_without_a_warning(tmp_path):
    import warnings

    g = Gltf()
    g.js["nodes"] = [{"scale": [1e11] * 3, "children": [k + 1]} for k in range(29)] + \
        [{"scale": [1e11] * 3}]
    path = g.save(tmp_path / "a.gltf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert refusal(path) == ("/nodes/1: its transform and its ancestors' compose to a "
                                 "world transform beyond ±1e+12")


# ---- weights that do not sum to 1 ---------------------------------------------------------

def test_weight_repairs_count_skinned_primitives_after_a_rigid_one(tmp_path):
    g = Gltf()
    rigid = g.accessor(TRIANGLE, FLOAT, "VEC3")
    pos = g.accessor(TRIANGLE, FLOAT, "VEC3")
    j = g.accessor(np.zeros((3, 4)), 5121, "VEC4")
    w = g.accessor([[0.5, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]], FLOAT, "VEC4")
    g.js["nodes"] = [{"mesh": 0}, {}, {"mesh": 1, "skin": 0}]
    g.js["skins"] = [{"joints": [1]}]
    g.js["meshes"] = [{"primitives": [{"attributes": {"POSITION": rigid}}]},
                      {"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": j,
                                                      "WEIGHTS_0": w}}]}]
    rig = read_gltf(g.save(tmp_path / "a.gltf"))
    # the vertex of no weight at all is no repair: only the one of 0.5
    assert rig.repairs == ["weights of 1 vertices in 1 primitive did not sum to 1 and are "
                           "renormalised"]


# ---- float accessors: finite and within bounds, every element of them ---------------------

@pytest.mark.parametrize(("at", "value", "what"), [
    (0, np.nan, "holds NaN or infinity"),
    (-1, np.nan, "holds NaN or infinity"),  # past two pieces of 65,536 values
    (-1, -np.inf, "holds NaN or infinity"),
    (-1, 1e13, "a value 1e+13 is beyond ±1e+12, the bound on coordinates, scales and weights"),
])
def test_every_value_of_a_large_float_accessor_is_checked(tmp_path, at, value, what):
    positions = np.zeros((50_001, 3), "<f4")
    positions.reshape(-1)[at] = value
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": g.accessor(positions, FLOAT, "VEC3")}}]}]
    assert refusal(g.save(tmp_path / "a.gltf")) == f"/accessors/0: {what}"


def test_a_buffer_view_holds_at_least_one_byte(tmp_path):
    g = Gltf()
    g.js["images"] = [{"bufferView": g.view(b"\x89PNG"), "mimeType": "image/png"}]
    g.js["bufferViews"][0]["byteLength"] = 0
    assert refusal(g.save(tmp_path / "a.gltf")) == \
        "/bufferViews/0/byteLength: 0 is not an integer >= 1"


def test_normalized_texture_coordinates_are_divided_as_the_specification_says(tmp_path):
    """glTF 2.0, 3.11: unsigned byte c is c / 255; signed byte c is max(c / 127, -1)."""
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    uv = g.accessor([[255, 0], [128, 51], [0, 255]], 5121, "VEC2", normalized=True)
    col = g.accessor([[127, -128, -127], [0, 64, 1], [-1, 0, 127]], 5120, "VEC3",
                     normalized=True)
    g.js["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": g.accessor(TRIANGLE, FLOAT, "VEC3"), "TEXCOORD_0": uv, "_DATA": col}}]}]
    mesh = read_gltf(g.save(tmp_path / "a.gltf")).meshes[0]
    assert mesh.uvs.dtype == np.float64
    np.testing.assert_array_equal(mesh.uvs, [[1, 0], [128 / 255, 51 / 255], [0, 1]])
    np.testing.assert_array_equal(mesh.attributes["_DATA"], [[1, -1, -1], [0, 64 / 127, 1 / 127],
                                                             [-1 / 127, 0, 1]])


def test_a_view_past_its_buffer_is_refused_naming_its_bytes(tmp_path):
    g = Gltf()
    g.js["images"] = [{"bufferView": g.view(b"\x89PNG" + b"\0" * 8), "mimeType": "image/png"}]
    g.js["bufferViews"][0].update(byteOffset=4, byteLength=12)
    assert refusal(g.save(tmp_path / "a.gltf")) == \
        "/bufferViews/0: bytes 4 to 16 reach past the end of buffer 0 (12 bytes)"


# ---- node transforms ------------------------------------------------------------------------

def test_a_node_without_transform_is_at_rest_and_a_trs_is_kept(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{}, {"translation": [1, 2, 3], "rotation": [0, 0.6, 0, 0.8],
                          "scale": [2, 3, 4]}]
    sk = read_gltf(g.save(tmp_path / "a.gltf")).skeleton
    assert np.asarray(sk.translations).tolist() == [[0, 0, 0], [1, 2, 3]]
    assert np.asarray(sk.rotations).tolist() == [[0, 0, 0, 1], [0, 0.6, 0, 0.8]]
    assert np.asarray(sk.scales).tolist() == [[1, 1, 1], [2, 3, 4]]


def test_a_matrix_is_decomposed_into_translation_rotation_and_scale(tmp_path):
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler("xyz", [30, 45, 60], degrees=True)
    m = np.eye(4)
    m[:3, :3] = rot.as_matrix() @ np.diag([2.0, 3.0, 4.0])
    m[:3, 3] = [1, -2, 3]
    g = Gltf()
    g.js["nodes"] = [{"matrix": m.T.reshape(16).tolist()}, {"matrix": np.diag(
        [0.0, 1, 1, 1]).reshape(16).tolist()}]  # a zero scale: no rotation to check
    sk = read_gltf(g.save(tmp_path / "a.gltf")).skeleton
    np.testing.assert_allclose(sk.translations[0], [1, -2, 3], atol=1e-12)
    np.testing.assert_allclose(sk.scales[0], [2, 3, 4], atol=1e-12)
    q = rot.as_quat()  # x y z w, as glTF
    assert min(np.abs(sk.rotations[0] - q).max(), np.abs(sk.rotations[0] + q).max()) < 1e-12
    np.testing.assert_allclose(np.abs(sk.scales[1]), [0, 1, 1], atol=1e-12)


@pytest.mark.parametrize("last", [[0, 0, 0, 2], [1e-3, 0, 0, 1], [0, 1e-3, 0, 1],
                                  [0, 0, -1e-3, 1], [0, 0, 0, 0.5]])
def test_a_projecting_matrix_is_refused(tmp_path, last):
    m = np.eye(4)
    m[3] = last
    g = Gltf()
    g.js["nodes"] = [{"matrix": m.T.reshape(16).tolist()}]
    assert refusal(g.save(tmp_path / "a.gltf")) == \
        "/nodes/0/matrix: is not a translation, rotation and scale (it shears or projects)"


@pytest.mark.parametrize(("shear", "ok"), [(5e-4, True), (5e-3, False)])
def test_a_matrix_that_shears_beyond_1e_3_is_refused(tmp_path, shear, ok):
    m = np.eye(4)
    m[0, 1] = shear
    m[:3, 3] = [100, 200, 300]  # the translation does not scale the tolerance
    g = Gltf()
    g.js["nodes"] = [{"matrix": m.T.reshape(16).tolist()}]
    path = g.save(tmp_path / "a.gltf")
    if ok:
        read_gltf(path)
    else:
        assert refusal(path) == "/nodes/0/matrix: is not a translation, rotation and scale " \
            "(it shears or projects)"
