"""gltf_read: the parts few tests reach, read back exactly: images (bufferView, data URI, a
file beside the glTF; the MIME type given, from the URI or sniffed from the magic bytes), the
default morph weights, texture references, and what a Draco primitive is charged against
the limits before it is decoded.

Files are built by hand from the glTF 2.0 specification; image bytes are a few magic bytes
(the reader keeps them untouched and never decodes them).
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest
from helpers.gltf_build import FLOAT, TRIANGLE, Gltf, refusal

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.limits import Limits

MAGIC = {"image/png": b"\x89PNG\r\n\x1a\n", "image/jpeg": b"\xff\xd8\xff\xe0",
         "image/webp": b"RIFF\0\0\0\0WEBP", "image/ktx2": b"\xabKTX 20\xbb\r\n\x1a\n"}


# ---- images ---------------------------------------------------------------------------------

@pytest.mark.parametrize("mime", sorted(MAGIC))
def test_an_image_without_mime_type_is_sniffed_from_its_magic_bytes(tmp_path, mime):
    g = Gltf()
    data = MAGIC[mime] + b"rest of the image"
    g.js["images"] = [{"bufferView": g.view(data), "name": "pic", "extras": {"a": 1},
                       "extensions": {"KHR_xmp_json_ld": {"packet": 0}, "EXT_x": {}}}]
    rig = read_gltf(g.save(tmp_path / "a.gltf"))
    img = rig.scene.images[0]
    # An extension the output carries over is kept; one it does not (EXT_x) is left out.
    assert (img.data, img.mime_type, img.name, img.extras) == (
        data, mime, "pic", {"extras": {"a": 1}, "extensions": {"KHR_xmp_json_ld": {"packet": 0}}})
    assert "extension EXT_x is not carried over: its objects on the image are left out" in (
        rig.notes)


def test_an_image_s_mime_type_comes_from_the_image_then_the_data_uri_then_the_bytes(tmp_path):
    g = Gltf()
    png = MAGIC["image/png"] + b"..."
    b64 = base64.b64encode(png).decode()
    g.js["images"] = [
        {"uri": f"data:image/x-mine;base64,{b64}", "mimeType": "image/png", "name": 5},
        {"uri": f"data:image/jpeg;base64,{b64}"},  # the URI's type wins over the bytes
        {"uri": f"data:;base64,{b64}"},  # no type in the URI: sniffed
        {"uri": "pic%201.png"},  # a file beside the glTF, percent-encoded
    ]
    (tmp_path / "pic 1.png").write_bytes(png)
    images = read_gltf(g.save(tmp_path / "a.gltf")).scene.images
    assert [(i.data, i.mime_type, i.name, i.extras) for i in images] == [
        (png, "image/png", None, {}), (png, "image/jpeg", None, {}), (png, "image/png", None, {}),
        (png, "image/png", None, {})]


def test_an_image_s_view_is_read_at_its_offset_and_length_only(tmp_path):
    g = Gltf()
    g.view(b"\xff" * 8)
    data = MAGIC["image/jpeg"] + b"abcd"
    g.js["images"] = [{"bufferView": g.view(data + b"zz")}]
    g.js["bufferViews"][1]["byteLength"] = len(data)
    assert read_gltf(g.save(tmp_path / "a.gltf")).scene.images[0].data == data


def test_an_image_s_buffer_view_index_is_checked(tmp_path):
    g = Gltf()
    g.js["images"] = [{"bufferView": 3}]
    assert refusal(g.save(tmp_path / "a.gltf")) == \
        "/images/0/bufferView: 3 is not a valid bufferViews index"


# ---- default morph weights --------------------------------------------------------------------

def morphing(g: Gltf, targets: int, node_weights=None, mesh_weights=None) -> None:
    pos = g.accessor(TRIANGLE, FLOAT, "VEC3")
    deltas = [g.accessor(np.full((3, 3), k + 1.0), FLOAT, "VEC3") for k in range(targets)]
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos},
                                       "targets": [{"POSITION": d} for d in deltas]}]}]
    if node_weights is not None:
        g.js["nodes"][0]["weights"] = node_weights
    if mesh_weights is not None:
        g.js["meshes"][0]["weights"] = mesh_weights


@pytest.mark.parametrize(("targets", "node_w", "mesh_w", "expected"), [
    (2, None, None, [0.0, 0.0]),
    (2, None, [0.25], [0.25, 0.0]),  # fewer weights than targets: the rest are 0
    (2, None, [0.25, 0.5, 0.75], [0.25, 0.5]),  # more: the extra ones are dropped
    (3, [0.5, 0.125], [0.25, 0.25, 0.25], [0.5, 0.125, 0.0]),  # the node's weights win
])
def test_default_morph_weights(tmp_path, targets, node_w, mesh_w, expected):
    g = Gltf()
    morphing(g, targets, node_w, mesh_w)
    mesh = read_gltf(g.save(tmp_path / "a.gltf")).meshes[0]
    assert mesh.morph_weights.tolist() == expected
    assert [t["POSITION"][0, 0] for t in mesh.targets] == [k + 1.0 for k in range(targets)]


@pytest.mark.parametrize("where", ["nodes", "meshes"])
def test_empty_default_morph_weights_are_refused(tmp_path, where):
    """glTF asks for at least one weight; an empty array was a traceback (the bound check
    took the least of no values)."""
    g = Gltf()
    morphing(g, 1, [] if where == "nodes" else None, [] if where == "meshes" else None)
    assert refusal(g.save(tmp_path / "a.gltf")) == f"/{where}/0/weights: is empty"


# ---- texture references -----------------------------------------------------------------------

@pytest.mark.parametrize(("material", "pointer"), [
    ({"pbrMetallicRoughness": {"baseColorTexture": {"index": 1}}},
     "/materials/0/pbrMetallicRoughness/baseColorTexture/index: 1"),
    ({"normalTexture": {"index": -1, "scale": 2}}, "/materials/0/normalTexture/index: -1"),
    ({"occlusionTexture": {}}, "/materials/0/occlusionTexture/index: None"),
    ({"extensions": {"KHR_materials_x": {"layers": [{}, {"xTexture": {"index": 2}}]}}},
     "/materials/0/extensions/KHR_materials_x/layers/1/xTexture/index: 2"),
])
def test_a_texture_reference_must_name_a_texture(tmp_path, material, pointer):
    g = Gltf()
    g.js["textures"] = [{}]
    g.js["materials"] = [{"emissiveTexture": {"index": 0}}, material]
    pointer = pointer.replace("/materials/0/", "/materials/1/")
    assert refusal(g.save(tmp_path / "a.gltf")) == f"{pointer} is not a valid textures index"


def test_valid_texture_references_are_read(tmp_path):
    g = Gltf()
    g.js["textures"] = [{}, {}]
    material = {"pbrMetallicRoughness": {"baseColorTexture": {"index": 1}},
                "extensions": {"KHR_materials_x": {"layers": [{"xTexture": {"index": 0}}]}},
                "someTexture": 3}  # not an object: no reference
    g.js["materials"] = [material]
    assert read_gltf(g.save(tmp_path / "a.gltf")).scene.materials == [material]


@pytest.mark.parametrize(("texture", "pointer", "what"), [
    ({"source": 1}, "/textures/0/source", "1 is not a valid images index"),
    ({"sampler": 0}, "/textures/0/sampler", "0 is not a valid samplers index"),
    ({"extensions": {"EXT_texture_webp": {"source": 4}}},
     "/textures/0/extensions/EXT_texture_webp/source", "4 is not a valid images index"),
])
def test_a_texture_must_name_its_image_and_sampler(tmp_path, texture, pointer, what):
    g = Gltf()
    g.js["images"] = [{"bufferView": g.view(MAGIC["image/png"])}]
    g.js["textures"] = [texture]
    assert refusal(g.save(tmp_path / "a.gltf")) == f"{pointer}: {what}"


# ---- Draco primitives, charged before decoding ----------------------------------------------

QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)


def draco_quad(tmp_path: Path) -> Path:
    """A quad (4 vertices, 2 triangles) whose POSITION and NORMAL are Draco-compressed."""
    dracopy = pytest.importorskip("DracoPy")
    blob = dracopy.encode(QUAD, np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
                          preserve_order=True, normals=np.tile([0.0, 0.0, 1.0], (4, 1)))
    uid = {a["attribute_type"]: a["unique_id"] for a in dracopy.decode(blob).attributes}
    g = Gltf()
    g.js["extensionsUsed"] = g.js["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    g.js["accessors"] = [{"componentType": FLOAT, "count": 4, "type": "VEC3"},
                         {"componentType": FLOAT, "count": 4, "type": "VEC3"},
                         {"componentType": 5123, "count": 6, "type": "SCALAR"}]
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{
        "attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2,
        "extensions": {"KHR_draco_mesh_compression": {
            "bufferView": g.view(blob), "attributes": {"POSITION": uid[0], "NORMAL": uid[1]}}}}]}]
    return g.save(tmp_path / "d.gltf")


def test_a_draco_quad_is_decoded(tmp_path):
    mesh = read_gltf(draco_quad(tmp_path)).meshes[0]
    np.testing.assert_allclose(mesh.positions, QUAD, atol=1e-3)
    assert sorted(map(tuple, mesh.faces.tolist())) == [(0, 1, 2), (0, 2, 3)]


P0 = "/meshes/0/primitives/0"


@pytest.mark.parametrize(("limits", "expected"), [
    (Limits(vertices=3), f"{P0}/attributes/POSITION: 4 vertices in all is more than the limit "
                         "of 3 (by 1)"),
    # 4 vertices x 8 bytes x 4 components x 2 attributes, before anything is decoded
    (Limits(decoded_bytes=255), f"{P0}/attributes/POSITION: 256 decoded bytes in all is more "
                                "than the limit of 255 (by 1)"),
    (Limits(triangles=1), f"{P0}/indices: 2 triangles in all is more than the limit of 1 "
                          "(by 1)"),
    # then 6 indices x 8 bytes
    (Limits(decoded_bytes=256 + 47), f"{P0}/indices: 304 decoded bytes in all is more than the "
                                     "limit of 303 (by 1)"),
])
def test_a_draco_primitive_is_charged_what_its_accessors_declare(tmp_path, limits, expected):
    path = draco_quad(tmp_path)
    with pytest.raises(Skin2GltfError) as info:
        read_gltf(path, limits)
    assert str(info.value) == f"{path}: {expected}; --allow-large reads it anyway"


def test_a_draco_primitive_declaring_a_20_digit_index_count_is_refused_counted_exactly(tmp_path):
    """The count is an integer of 20 digits, 10**20 - 1: its triangles are counted in integers
    (a float division would round them to 33,333,333,333,333,331,968)."""
    path = draco_quad(tmp_path)
    js = json.loads(path.read_text())
    js["accessors"][2]["count"] = 10**20 - 1
    path.write_text(json.dumps(js))
    with pytest.raises(Skin2GltfError) as info:
        read_gltf(path)
    assert str(info.value) == (
        f"{path}: {P0}/indices: 33,333,333,333,333,333,333 triangles in all is more than the "
        "limit of 32,000,000 (by 33,333,333,333,301,333,333); --allow-large reads it anyway")


@pytest.mark.parametrize("triangles", [1, 2])
def test_an_indexed_primitive_is_charged_its_triangles_not_its_indices(tmp_path, triangles):
    """Six indices make two triangles: a limit of two reads the quad, a limit of one refuses
    it naming 2 (not the 6 indices)."""
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{
        "attributes": {"POSITION": g.accessor(QUAD, FLOAT, "VEC3")},
        "indices": g.accessor([0, 1, 2, 0, 2, 3], 5123, "SCALAR")}]}]
    path = g.save(tmp_path / "q.gltf")
    if triangles == 2:
        assert read_gltf(path, Limits(triangles=2)).meshes[0].faces.shape == (2, 3)
        return
    with pytest.raises(Skin2GltfError) as info:
        read_gltf(path, Limits(triangles=1))
    assert str(info.value) == (f"{path}: {P0}/indices: 2 triangles in all is more than the "
                               "limit of 1 (by 1); --allow-large reads it anyway")


def test_a_valid_material_index_is_kept(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["materials"] = [{"name": "a"}, {"name": "b"}]
    g.js["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": g.accessor(TRIANGLE, FLOAT, "VEC3")}, "material": 1}]}]
    assert read_gltf(g.save(tmp_path / "a.gltf")).meshes[0].material == 1


@pytest.mark.parametrize(("uri", "what"), [
    ("data:image/png;base64,@@", "invalid base64 data"),
    ("missing.png", "cannot read "),
])
def test_an_image_s_bad_uri_is_refused_at_the_image(tmp_path, uri, what):
    g = Gltf()
    g.js["images"] = [{"uri": uri}]
    assert refusal(g.save(tmp_path / "a.gltf")).startswith(f"/images/0/uri: {what}")
