"""``convert --compress``: what the file stores, decoded without skin2gltf (meshoptimizer's own
decoder and three.js's), against the input, by the formulas of KHR_mesh_quantization,
KHR_texture_transform and the glTF 2.0 specification written here."""

from __future__ import annotations

import base64
import math
from pathlib import Path

import numpy as np
import pytest
from helpers.command import run
from helpers.gltf_files import feature_doc
from helpers.meshopt_files import (
    clip_times,
    decode_views,
    decode_views_three,
    decoded_file,
    load_file,
    summary,
)
from helpers.oracles import assert_valid
from helpers.paths import SAMPLES, needs_samples
from helpers.spec_eval import accessor, posed_positions, raw_accessor
from scipy.spatial import cKDTree

TOLERANCE = 1e-4
TRANSFORM = {"offset": [0.1, -0.2], "rotation": 0.3, "scale": [2.0, 0.5]}


def _transformed(t: dict, uv: np.ndarray) -> np.ndarray:
    """KHR_texture_transform: uv' = T(offset) R(rotation) S(scale) uv, R = [[c, s], [-s, c]]."""
    c, s = math.cos(t.get("rotation", 0.0)), math.sin(t.get("rotation", 0.0))
    scaled = uv * np.asarray(t.get("scale", [1.0, 1.0]))
    return np.asarray(t.get("offset", [0.0, 0.0])) + scaled @ np.array([[c, s], [-s, c]]).T


@pytest.fixture(scope="module")
def feature(tmp_path_factory) -> tuple[Path, Path]:
    """The feature rig (texture, two UV sets, colours, tangents, morph targets on a skinned and
    a rigid mesh, two skins, a camera, extras) and its compressed file."""
    tmp = tmp_path_factory.mktemp("feature")
    d = feature_doc(tmp)
    prim = d.js["meshes"][0]["primitives"][0]
    attrs = prim["attributes"]
    # Texture coordinates away from 0, read by a second texture through a transform of its
    # own (which the dequantization composes with); tangents of both handednesses.
    uv = d.accessor(attrs["TEXCOORD_0"]).astype(np.float64) * 0.5 + [0.25, 0.1]
    attrs["TEXCOORD_0"] = d.add(uv.astype("<f4"), "VEC2", 5126, target=34962)
    d.js["materials"][0]["emissiveTexture"] = {"index": 0, "extensions": {
        "KHR_texture_transform": TRANSFORM}}
    d.js["extensionsUsed"].append("KHR_texture_transform")
    tan = d.accessor(attrs["TANGENT"]).astype(np.float64)
    tan[::2, 3] = -1.0
    attrs["TANGENT"] = d.add(tan.astype("<f4"), "VEC4", 5126, target=34962)
    src = d.save(tmp / "feature.gltf")
    out = tmp / "feature.glb"
    result = run("convert", src, "-o", out, "--compress")
    assert result.exit_code == 0, result.output
    return src, out


def _input(src: Path) -> tuple[dict, list[bytes]]:
    return load_file(src)


def _skinned_primitive(doc: dict) -> tuple[dict, dict]:
    node = next(n for n in doc["nodes"] if "skin" in n and n.get("name") == "cylinder")
    return node, doc["meshes"][node["mesh"]]["primitives"][0]


def _matched(doc_in, buf_in, doc_out, buf_out, keys=("POSITION",)) -> tuple[np.ndarray, dict]:
    """For each vertex of the compressed skinned primitive, its input vertex (nearest in the
    rest pose and texture coordinates) and the two primitives."""
    (_, p_in), (_, p_out) = _skinned_primitive(doc_in), _skinned_primitive(doc_out)
    rest_in = _rest(doc_in, buf_in)
    rest_out = _rest(doc_out, buf_out)
    uv_in = accessor(doc_in, buf_in, p_in["attributes"]["TEXCOORD_1"])
    uv_out = accessor(doc_out, buf_out, p_out["attributes"]["TEXCOORD_1"])
    dist, match = cKDTree(np.c_[rest_in, uv_in]).query(np.c_[rest_out, uv_out])
    assert dist.max() < 1e-3
    return match, {"in": p_in, "out": p_out}


def _rest(doc, buffers) -> np.ndarray:
    node, _ = _skinned_primitive(doc)
    i = doc["nodes"].index(node)
    return posed_positions(doc, buffers, 0.0, None)[(i, 0)]


def test_every_compressed_view_decodes_the_same_in_three_and_meshoptimizer(feature):
    doc, buffers = load_file(feature[1])
    ours, three = decode_views(doc, buffers), decode_views_three(doc, buffers)
    assert len(ours) >= 8 and ours == three
    modes = {v["extensions"]["EXT_meshopt_compression"]["mode"] for v in doc["bufferViews"]
             if "extensions" in v}
    filters = {v["extensions"]["EXT_meshopt_compression"].get("filter")
               for v in doc["bufferViews"] if "extensions" in v}
    assert modes == {"ATTRIBUTES", "TRIANGLES"}
    assert {"OCTAHEDRAL", "QUATERNION"} <= filters


def test_buffers_and_extensions_follow_the_fallback_rules(feature):
    doc, buffers = load_file(feature[1])
    first, fallback = doc["buffers"]
    assert "uri" not in first and "uri" not in fallback
    assert fallback["extensions"] == {"EXT_meshopt_compression": {"fallback": True}}
    assert first["byteLength"] == len(buffers[0])
    for v in doc["bufferViews"]:
        ext = v.get("extensions", {}).get("EXT_meshopt_compression")
        if ext is None:
            assert v["buffer"] == 0  # images stay as they are, in the first buffer
            continue
        assert v["buffer"] == 1 and ext["buffer"] == 0
        assert ext["byteOffset"] + ext["byteLength"] <= first["byteLength"]
        assert v["byteLength"] == ext["count"] * ext["byteStride"]
        assert v["byteOffset"] + v["byteLength"] <= fallback["byteLength"]
    for name in ("KHR_mesh_quantization", "EXT_meshopt_compression", "KHR_texture_transform"):
        assert name in doc["extensionsUsed"] and name in doc["extensionsRequired"]


def test_positions_dequantize_through_the_inverse_bind_matrices(feature):
    src, out = feature
    doc_in, buf_in = _input(src)
    doc_out, buf_out = decoded_file(out)
    match, prims = _matched(doc_in, buf_in, doc_out, buf_out)
    q = raw_accessor(doc_out, buf_out, prims["out"]["attributes"]["POSITION"])
    assert q.dtype == np.uint16 and doc_out["accessors"][prims["out"]["attributes"][
        "POSITION"]]["componentType"] == 5123
    # The grid D = IBM^-1 @ IBM' (the file's inverse binds over the input's): a uniform scale
    # and an offset, whatever the joint.
    ibm_in = accessor(doc_in, buf_in, doc_in["skins"][0]["inverseBindMatrices"]).reshape(-1, 4, 4)
    ibm_out = accessor(doc_out, buf_out, doc_out["skins"][0]["inverseBindMatrices"]
                       ).reshape(-1, 4, 4)
    d = np.linalg.inv(ibm_in[0].T) @ ibm_out[0].T
    for k in range(1, len(ibm_in)):
        np.testing.assert_allclose(np.linalg.inv(ibm_in[k].T) @ ibm_out[k].T, d, atol=1e-6)
    scale = d[0, 0]
    np.testing.assert_allclose(np.diag(d)[:3], scale, rtol=1e-6)
    p_in = accessor(doc_in, buf_in, prims["in"]["attributes"]["POSITION"])[match]
    p_out = q.astype(np.float64) * scale + d[:3, 3]
    assert np.abs(p_out - p_in).max() <= 0.5 * scale * (1 + 1e-3) + 1e-7
    # Morph position deltas: whole steps of the same grid.
    for t_in, t_out in zip(prims["in"]["targets"], prims["out"]["targets"], strict=True):
        steps = raw_accessor(doc_out, buf_out, t_out["POSITION"])
        assert steps.dtype == np.int16
        delta = accessor(doc_in, buf_in, t_in["POSITION"])[match]
        assert np.abs(steps * scale - delta).max() <= 0.5 * scale * (1 + 1e-3) + 1e-7


def test_normals_tangents_uvs_and_colours_round_trip(feature):
    src, out = feature
    doc_in, buf_in = _input(src)
    doc_out, buf_out = decoded_file(out)
    match, prims = _matched(doc_in, buf_in, doc_out, buf_out)
    a_in, a_out = prims["in"]["attributes"], prims["out"]["attributes"]
    get_in = lambda k: accessor(doc_in, buf_in, a_in[k])[match]  # noqa: E731
    get_out = lambda k: accessor(doc_out, buf_out, a_out[k])  # noqa: E731
    for key in ("NORMAL", "TANGENT"):
        acc = doc_out["accessors"][a_out[key]]
        assert acc["componentType"] == 5120 and acc["normalized"]
        n_out, n_in = get_out(key), get_in(key)
        cos = np.einsum("vi,vi->v", n_out[:, :3], n_in[:, :3]) / np.linalg.norm(
            n_out[:, :3], axis=1) / np.linalg.norm(n_in[:, :3], axis=1)
        assert np.arccos(np.clip(cos, -1, 1)).max() < math.radians(1.5)  # 8-bit octahedral
    np.testing.assert_array_equal(np.sign(get_out("TANGENT")[:, 3]),
                                  np.sign(get_in("TANGENT")[:, 3]))
    # TEXCOORD_0 is read by the base colour and the emissive texture: normalized unsigned
    # shorts, dequantized by each textureInfo's KHR_texture_transform (the emissive one
    # composed with the transform it had).
    acc = doc_out["accessors"][a_out["TEXCOORD_0"]]
    assert acc["componentType"] == 5123 and acc["normalized"]
    uv_in = get_in("TEXCOORD_0")
    step = (uv_in.max(axis=0) - uv_in.min(axis=0)) / 4095
    base = doc_out["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
    uv = _transformed(base["extensions"]["KHR_texture_transform"], get_out("TEXCOORD_0"))
    assert np.all(np.abs(uv - uv_in).max(axis=0) <= 0.5 * step + 1e-6)
    emissive = doc_out["materials"][0]["emissiveTexture"]["extensions"]["KHR_texture_transform"]
    uv = _transformed(emissive, get_out("TEXCOORD_0"))
    assert np.abs(uv - _transformed(TRANSFORM, uv_in)).max() <= 2.0 * step.max() + 1e-6
    # No texture reads TEXCOORD_1, and colours move nothing: float32 as they were.
    for key in ("TEXCOORD_1", "COLOR_0"):
        assert doc_out["accessors"][a_out[key]]["componentType"] == 5126
        np.testing.assert_array_equal(get_out(key), get_in(key))


def test_weights_sum_to_exactly_one_and_joints_are_kept(feature):
    src, out = feature
    doc_in, buf_in = _input(src)
    doc_out, buf_out = decoded_file(out)
    match, prims = _matched(doc_in, buf_in, doc_out, buf_out)
    a_in, a_out = prims["in"]["attributes"], prims["out"]["attributes"]
    w = raw_accessor(doc_out, buf_out, a_out["WEIGHTS_0"]).astype(np.int64)
    top = np.iinfo(raw_accessor(doc_out, buf_out, a_out["WEIGHTS_0"]).dtype).max
    assert doc_out["accessors"][a_out["WEIGHTS_0"]]["normalized"]
    np.testing.assert_array_equal(w.sum(axis=1), top)  # so c / max sums to 1
    w_in = accessor(doc_in, buf_in, a_in["WEIGHTS_0"])[match]
    assert np.abs(w / top - w_in).max() <= 2.0 / top
    j_out = raw_accessor(doc_out, buf_out, a_out["JOINTS_0"])
    j_in = raw_accessor(doc_in, buf_in, a_in["JOINTS_0"])[match]
    np.testing.assert_array_equal(np.where(w > 0, j_out, 0), np.where(w > 0, j_in, 0))


def test_nothing_is_lost(feature):
    src, out = feature
    doc_in, buf_in = _input(src)
    doc_out, buf_out = load_file(out)
    assert summary(doc_out) == summary(doc_in)
    assert doc_out["materials"][0]["extras"] == {"note": "kept"}
    assert doc_out["cameras"] == doc_in["cameras"]
    image = doc_out["images"][0]
    view = doc_out["bufferViews"][image["bufferView"]]
    stored = buf_out[view["buffer"]][view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    assert stored == base64.b64decode(doc_in["images"][0]["uri"].split(",", 1)[1])


def test_the_validator_finds_no_error_and_no_warning(feature):
    assert_valid(feature[1])


def _error_against_input(src: Path, out: Path) -> float:
    """The worst distance of any vertex of any mesh, over every clip at every key time and
    midpoint of the input, between the decoded file and the input (both evaluated here), as a
    fraction of the input clip's bounding-box diagonal; vertices paired by their rest pose."""
    doc_in, buf_in = load_file(src)
    doc_out, buf_out = decoded_file(out)
    rest_in = posed_positions(doc_in, buf_in, 0.0, None)
    rest_out = posed_positions(doc_out, buf_out, 0.0, None)
    pairs = _pairs(doc_in, doc_out, rest_in, rest_out)
    worst = 0.0
    for a in range(len(doc_in.get("animations", []))):
        times = clip_times(doc_in, buf_in, a)
        lo, hi, err = np.full(3, np.inf), np.full(3, -np.inf), 0.0
        for t in times:
            p_in = posed_positions(doc_in, buf_in, t, a)
            p_out = posed_positions(doc_out, buf_out, t, a)
            for key_in, (key_out, match) in pairs.items():
                x = p_in[key_in]
                lo, hi = np.minimum(lo, x.min(axis=0)), np.maximum(hi, x.max(axis=0))
                err = max(err, float(np.linalg.norm(p_out[key_out][match] - x, axis=1).max()))
        worst = max(worst, err / np.linalg.norm(hi - lo))
    return worst


def _pairs(doc_in, doc_out, rest_in, rest_out) -> dict:
    """Input (node, primitive) -> (compressed (node, primitive), each input vertex's vertex
    there): the same mesh and skin, nearest at rest."""
    def mesh_of(doc, key):
        nd = doc["nodes"][key[0]]
        return nd["mesh"], key[1], nd.get("skin")

    out = {}
    for key_in, x in rest_in.items():
        key_out = next(k for k in rest_out if mesh_of(doc_out, k) == mesh_of(doc_in, key_in))
        dist, match = cKDTree(rest_out[key_out]).query(x)
        assert dist.max() <= TOLERANCE * np.linalg.norm(x.max(axis=0) - x.min(axis=0))
        out[key_in] = (key_out, match)
    return out


def test_the_error_against_the_input_stays_within_the_tolerance(feature):
    assert _error_against_input(*feature) <= TOLERANCE


@needs_samples
@pytest.mark.parametrize("name", ["RiggedSimple.gltf", "CesiumMan.glb"])
def test_samples_stay_within_the_tolerance_and_keep_everything(tmp_path, name):
    src = SAMPLES / name
    out = tmp_path / "out.glb"
    result = run("convert", src, "-o", out, "--compress")
    assert result.exit_code == 0, result.output
    assert _error_against_input(src, out) <= TOLERANCE
    doc_in, buf_in = load_file(src)
    doc_out, buf_out = load_file(out)
    assert summary(doc_out) == summary(doc_in)
    assert_valid(out)
    assert "compressed: bytes geometry" in result.output


def test_each_view_decodes_to_exactly_the_rows_written(feature):
    """meshoptimizer's codec is lossless: every compressed view decodes (in meshoptimizer and
    in three.js) to the very rows the writer gave it (filters aside, which are lossy by
    design and checked above against the input)."""
    from skin2gltf import deliver
    from skin2gltf.io.load import load_rig

    rig = load_rig(feature[0])
    made = deliver.encode(deliver.prepare(rig), rig)
    doc, blob = made.document
    buffers = [blob.data(), b""]
    ours, three = decode_views(doc, buffers), decode_views_three(doc, buffers)
    for (target, _, filter_name), (view, rows) in blob.pools.items():
        if filter_name:
            continue
        written = np.concatenate(rows)
        if target == 34963:  # TRIANGLES may turn a triangle's corners, keeping its winding
            dt = written.dtype
            for got in (ours[view], three[view]):
                np.testing.assert_array_equal(_turned(np.frombuffer(got, dt)), _turned(written))
            continue
        assert ours[view] == written.tobytes() and three[view] == written.tobytes(), view


def _turned(indices: np.ndarray) -> np.ndarray:
    """Each triangle turned (winding kept) to start at its smallest index."""
    t = indices.reshape(-1, 3).astype(np.int64)
    k = np.argmin(t, axis=1)
    return np.stack([np.roll(row, -s) for row, s in zip(t, k, strict=True)])
