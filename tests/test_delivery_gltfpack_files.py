"""inspect, convert and bake on gltfpack's output (KHR_mesh_quantization and
EXT_meshopt_compression), judged by three.js playing the same file and by the Khronos validator.

- inspect reads every setting's output and finds no problem;
- convert writes it back as plain float32 glTF without the two extensions, which the validator
  passes with no error and no warning, and which three.js plays as it plays gltfpack's file;
- bake's vertices are three.js's vertices of gltfpack's file at the same times (within what
  three's use of not-quite-unit quaternion keys makes).

Skipped when the npm gltfpack or the samples (../shared) are absent.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.command import run
from helpers.delivery import glb_json, have_gltfpack, play_error, run_gltfpack
from helpers.oracles import replay, validate
from helpers.paths import HAVE_SAMPLES, SAMPLES

pytestmark = [
    pytest.mark.skipif(not HAVE_SAMPLES, reason="needs the samples in ../shared"),
    pytest.mark.skipif(not have_gltfpack(), reason="needs npm gltfpack in tests/js/node_modules"),
]

#: RobotExpressive (morph targets, two skins) is read in test_gltf_read_meshopt_quantized.py.
CASES = [("SimpleSkin.gltf", "default"), ("RiggedSimple.gltf", "c"), ("Fox.glb", "cc"),
         ("CesiumMan.glb", "cc")]
IDS = [f"{n}-{m}" for n, m in CASES]
DELIVERY = {"KHR_mesh_quantization", "EXT_meshopt_compression"}


@pytest.fixture(scope="module")
def packed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltfpack")
    out = {}
    for name, mode in CASES:
        out[name, mode] = folder / f"{name.split('.')[0]}.{mode}.glb"
        run_gltfpack(SAMPLES / name, out[name, mode], mode)
    return out


@pytest.fixture(scope="module")
def converted(packed, tmp_path_factory):
    folder = tmp_path_factory.mktemp("back")
    out = {}
    for case, path in packed.items():
        out[case] = folder / path.name
        r = run("convert", path, "-o", out[case])
        assert r.exit_code == 0, r.output
    return out


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_inspect_reads_it_and_finds_no_problem(packed, case):
    r = run("inspect", packed[case])
    assert r.exit_code == 0, r.output
    assert "problems: none" in r.output


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_convert_writes_it_back_plain_and_valid(packed, converted, case):
    js = glb_json(converted[case])
    assert not DELIVERY & set(js.get("extensionsUsed", []) + js.get("extensionsRequired", []))
    assert not any("extensions" in v for v in js["bufferViews"] + js["buffers"])
    for mesh in js["meshes"]:
        for prim in mesh["primitives"]:
            assert js["accessors"][prim["attributes"]["POSITION"]]["componentType"] == 5126
    (report,) = validate([converted[case]])
    assert (report["numErrors"], report["numWarnings"]) == (0, 0), report["messages"]


def test_three_plays_the_plain_copy_as_it_plays_gltfpack_s(packed, converted):
    """float32 positions where gltfpack had 14-bit integers: within float32 rounding (1e-6 of
    the diagonal: the dequantization scale is in the inverse bind matrices, kept as float32)."""
    case = ("Fox.glb", "cc")
    error = play_error(packed[case], converted[case], max_times=40)
    assert error["worst"] < 1e-6, error


@pytest.mark.parametrize("case", [("Fox.glb", "cc"), ("RiggedSimple.gltf", "c")],
                         ids=["Fox-cc", "RiggedSimple-c"])
def test_bake_gives_three_s_vertices(packed, tmp_path, case):
    """Within 1e-4 of the diagonal, not float32 rounding: gltfpack's 16-bit rotation keys are up
    to 1.7e-5 off unit length; we normalise them, three builds its matrices from them as they
    are (a scale of up to 1 + 3.4e-5 a joint, compounding down a chain). On the plain sample the
    two agree within 5e-8."""
    out = tmp_path / "baked.npz"
    r = run("bake", packed[case], "-o", out, "--fps", "10")
    assert r.exit_code == 0, r.output
    baked = np.load(out)
    three = replay(packed[case], baked["times"], clip=0)["meshes"]
    expected = np.concatenate([m["positions"] for m in three], axis=1)
    diagonal = np.linalg.norm(np.ptp(expected.reshape(-1, 3), axis=0))
    assert baked["positions"].shape == expected.shape
    assert np.abs(baked["positions"] - expected).max() / diagonal < 1e-4
