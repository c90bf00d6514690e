"""Our reader on gltfpack's output and ``convert --compress``'s (KHR_mesh_quantization,
EXT_meshopt_compression with its OCTAHEDRAL, QUATERNION and EXPONENTIAL filters, fallback
buffers): every value it reads equals
the file's own value decoded without skin2gltf (meshoptimizer's decoder, the ``meshopt`` package,
and the specification's dequantization formulas written in tests/helpers/delivery.py), and three's
meshopt decoder (``meshopt_decoder.module.js``) gives the same bytes as that decoder (within one
unit of the last place after the octahedral and quaternion filters, which renormalise in float
arithmetic: three's WebAssembly decoder rounds 16 of RobotExpressive's 7,060 normals the other
way).

gltfpack runs in well under a second a file; the tests skip when the npm package or the samples
(../shared) are absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.delivery import (
    accessor_values,
    glb_parts,
    have_gltfpack,
    run_compress,
    run_gltfpack,
    view_bytes,
)
from helpers.oracles import JS_DIR, node_executable
from helpers.paths import HAVE_SAMPLES, SAMPLES

from skin2gltf.io.gltf_document import GltfDocument
from skin2gltf.io.gltf_read import read_gltf

pytestmark = [
    pytest.mark.skipif(not HAVE_SAMPLES, reason="needs the samples in ../shared"),
    pytest.mark.skipif(not have_gltfpack(), reason="needs npm gltfpack in tests/js/node_modules"),
]

#: (sample, gltfpack setting): -cc brings the filters (octahedral normals, quaternion rotations,
#: exponential translations and scales); RobotExpressive has quantized morph targets. "ours" is
#: ``convert --compress``.
CASES = [("SimpleSkin.gltf", "c"), ("RiggedSimple.gltf", "cc"), ("Fox.glb", "c"),
         ("Fox.glb", "cc"), ("RobotExpressive.glb", "cc"),
         ("SimpleSkin.gltf", "ours"), ("RiggedSimple.gltf", "ours")]


@pytest.fixture(scope="module")
def packed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltfpack")
    out = {}
    for name, mode in CASES:
        path = folder / f"{Path(name).stem}.{mode}.glb"
        if mode == "ours":
            run_compress(SAMPLES / name, path)
        else:
            run_gltfpack(SAMPLES / name, path, mode)
        out[name, mode] = path
    return out


def _primitives(js: dict):
    """(primitive JSON) in the order the reader makes meshes: node order, each node's mesh's
    primitives in order."""
    for node in js["nodes"]:
        if "mesh" in node:
            yield from js["meshes"][node["mesh"]]["primitives"]


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{m}" for n, m in CASES])
def test_every_attribute_is_the_file_s_own_value(packed, case):
    path = packed[case]
    js, binary = glb_parts(path)
    assert "EXT_meshopt_compression" in js["extensionsRequired"]
    rig = read_gltf(path)
    prims = list(_primitives(js))
    assert len(prims) == len(rig.meshes)
    for prim, mesh in zip(prims, rig.meshes, strict=True):
        attrs = prim["attributes"]
        values = {key: accessor_values(js, binary, a) for key, a in attrs.items()}
        np.testing.assert_array_equal(mesh.positions, values["POSITION"])
        if "NORMAL" in values:
            np.testing.assert_array_equal(mesh.normals, values["NORMAL"])
        if "TEXCOORD_0" in values:
            np.testing.assert_array_equal(mesh.uvs, values["TEXCOORD_0"])
        for key in set(values) - {"POSITION", "NORMAL", "TEXCOORD_0", "JOINTS_0", "WEIGHTS_0"}:
            np.testing.assert_array_equal(mesh.attributes[key], values[key], err_msg=key)
        if "WEIGHTS_0" in values:
            w = values["WEIGHTS_0"]
            np.testing.assert_allclose(mesh.weights, w / w.sum(axis=1, keepdims=True),
                                       rtol=0, atol=1e-15)
            used = w > 0
            np.testing.assert_array_equal(mesh.joints[used], values["JOINTS_0"][used])
        faces = accessor_values(js, binary, prim["indices"]).reshape(-1, 3)
        np.testing.assert_array_equal(mesh.faces, faces)
        assert len(mesh.targets) == len(prim.get("targets", []))
        for target, delta in zip(prim.get("targets", []), mesh.targets, strict=True):
            for key, a in target.items():
                np.testing.assert_array_equal(delta[key], accessor_values(js, binary, a))


@pytest.mark.parametrize("case", CASES, ids=[f"{n}-{m}" for n, m in CASES])
def test_every_key_and_bind_is_the_file_s_own_value(packed, case):
    path = packed[case]
    js, binary = glb_parts(path)
    rig = read_gltf(path)
    for skin, ours in zip(js["skins"], rig.skins, strict=True):
        ibm = accessor_values(js, binary, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
        np.testing.assert_allclose(ours.inverse_binds[:, :3], ibm.swapaxes(1, 2)[:, :3],
                                   rtol=0, atol=0)
    for anim, ours in zip(js["animations"], rig.animations, strict=True):
        assert len(anim["channels"]) == len(ours.channels)
        for ch, mine in zip(anim["channels"], ours.channels, strict=True):
            sampler = anim["samplers"][ch["sampler"]]
            assert mine.path == ch["target"]["path"]
            np.testing.assert_array_equal(mine.times,
                                          accessor_values(js, binary, sampler["input"])[:, 0])
            values = accessor_values(js, binary, sampler["output"])
            np.testing.assert_array_equal(mine.values.reshape(values.shape), values)


def test_a_fallback_buffer_is_never_read(packed, tmp_path):
    """The compressed views' own buffer (buffer 1, no data in a GLB) made real and filled with
    garbage, in a .gltf: the reader still reads the values from the compressed range."""
    js, binary = glb_parts(packed["Fox.glb", "c"])
    (tmp_path / "data.bin").write_bytes(binary)
    fallback = js["buffers"][1]
    (tmp_path / "fallback.bin").write_bytes(b"\xff" * fallback["byteLength"])
    js["buffers"][0]["uri"] = "data.bin"
    fallback["uri"] = "fallback.bin"
    path = tmp_path / "fox.gltf"
    path.write_text(json.dumps(js))
    mesh = read_gltf(path).meshes[0]
    attrs = js["meshes"][0]["primitives"][0]["attributes"]
    np.testing.assert_array_equal(mesh.positions, accessor_values(js, binary, attrs["POSITION"]))


def test_a_plain_view_may_not_use_a_fallback_buffer(packed, tmp_path):
    js, binary = glb_parts(packed["Fox.glb", "c"])
    (tmp_path / "data.bin").write_bytes(binary)
    js["buffers"][0]["uri"] = "data.bin"
    v = js["accessors"][js["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["bufferView"]
    del js["bufferViews"][v]["extensions"]
    path = tmp_path / "fox.gltf"
    path.write_text(json.dumps(js))
    with pytest.raises(Exception, match=r"/buffers/1/extensions: is an EXT_meshopt_compression "
                       "fallback buffer: only compressed buffer views may point at it"):
        read_gltf(path)


def test_three_s_meshopt_decoder_gives_the_same_bytes(packed, tmp_path):
    """three's decoder (WebAssembly, examples/jsm/libs) against meshoptimizer's C++ one in the
    ``meshopt`` package, on every compressed view of every case; and what the reader's document
    reads from each view is those bytes."""
    import subprocess

    for case, path in packed.items():
        js, binary = glb_parts(path)
        out = subprocess.run([node_executable(), str(JS_DIR / "meshopt_views.mjs"), str(path)],
                             check=True, capture_output=True, text=True, timeout=120).stdout
        three = {int(k): bytes.fromhex(v) for k, v in json.loads(out).items()}
        compressed = [v for v, view in enumerate(js["bufferViews"])
                      if "EXT_meshopt_compression" in view.get("extensions", {})]
        assert sorted(three) == compressed, case
        doc = GltfDocument(path)
        for v in compressed:
            ext = js["bufferViews"][v]["extensions"]["EXT_meshopt_compression"]
            ours = view_bytes(js, binary, v)
            buf, off, length, _ = doc.view(v)
            assert bytes(buf[off : off + length]) == ours, (case, v)
            if ext.get("filter", "NONE") in ("OCTAHEDRAL", "QUATERNION"):
                # Both renormalise in float arithmetic (three's WebAssembly build with SIMD):
                # a component exactly between two integers may round either way.
                dt = "i1" if ext["byteStride"] == 4 else "<i2"
                a, b = (np.frombuffer(x, dtype=dt).astype(int) for x in (three[v], ours))
                assert np.abs(a - b).max() <= 1, (case, v)
            else:
                assert three[v] == ours, (case, v)
