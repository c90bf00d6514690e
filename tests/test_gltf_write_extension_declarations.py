"""What the output says it uses: every extension object written is declared (and required only
while used), extensions the output does not carry over are left out with a note, and inverse
bind matrices that end in float rounding (``0.99999994``) are written ending in exactly
``0 0 0 1``. Judged by the Khronos glTF-Validator and by the JSON and bytes of the files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.command import run
from helpers.gltf_docs import Doc
from helpers.gltf_files import ONE_BELOW, gltf_json, max_export
from helpers.oracles import validate

from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.io.gltf_write import build_document, write_gltf
from skin2gltf.rig import Skin


def errors(report: dict) -> list[str]:
    return [f"{m['code']} at {m['pointer']}" for m in report["messages"] if m["severity"] == 0]


@pytest.fixture
def max_file(tmp_path):
    return max_export(tmp_path)


def test_the_max_export_breaks_the_validator_as_the_issue_says(max_file):
    (report,) = validate([max_file])
    assert sorted(m["code"] for m in report["messages"] if m["severity"] == 0) == [
        "ACCESSOR_INVALID_IBM"] * 3


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_convert_output_of_a_max_export_validates(max_file, tmp_path, ext):
    out = tmp_path / f"out{ext}"
    r = run("convert", max_file, "-o", out)
    assert r.exit_code == 0, r.output
    (report,) = validate([out])
    assert errors(report) == []
    js, binary = gltf_json(out)
    assert js["extensionsUsed"] == ["KHR_lights_punctual"]
    assert "extensionsRequired" not in js
    assert js["extensions"] == {"KHR_lights_punctual": {"lights": [
        {"type": "point", "color": [1, 0.9, 0.8], "intensity": 20.0}]}}
    assert "extensions" not in js["scenes"][0]
    omni = next(n for n in js["nodes"] if n.get("name") == "Omni001")
    assert omni["extensions"] == {"KHR_lights_punctual": {"light": 0}}
    assert "repaired: 3 inverse bind matrices ended in a last row within 1e-05 of 0 0 0 1 " \
           "but not exactly it" in r.stderr


def test_max_export_ibm_last_rows_are_written_exactly(max_file, tmp_path):
    out = tmp_path / "out.gltf"
    assert run("convert", max_file, "-o", out, "--embed").exit_code == 0
    d = Doc(out)
    ibm = d.accessor(d.js["skins"][0]["inverseBindMatrices"])  # float32, column-major
    assert ibm.dtype == np.dtype("<f4")
    assert ibm[:, [3, 7, 11, 15]].tolist() == [[0.0, 0.0, 0.0, 1.0]] * ibm.shape[0]


def test_punctual_light_on_the_scene_is_left_out_with_a_note(tmp_path):
    src = max_export(tmp_path, punctual_on_scene=True)
    (before,) = validate([src])
    assert "UNEXPECTED_EXTENSION_OBJECT at /scenes/0/extensions/KHR_lights_punctual" in errors(
        before)
    rig = read_gltf(src)
    assert "extension KHR_lights_punctual is not carried over: its objects on the scene are " \
           "left out" in rig.notes
    out = tmp_path / "out.glb"
    assert run("convert", src, "-o", out).exit_code == 0
    (report,) = validate([out])
    assert errors(report) == []
    js, _ = gltf_json(out)
    omni = next(n for n in js["nodes"] if n.get("name") == "Omni001")
    assert omni["extensions"] == {"KHR_lights_punctual": {"light": 0}}  # kept where allowed


def test_writer_declares_every_extension_object_it_writes(tmp_path):
    """A rig made in code whose look carries extension objects nobody declared: the writer
    declares them, and requires only what is used."""
    rig = cylinder(segments=6, rings=3)
    rig.scene.nodes[1] = {"extensions": {"KHR_xmp_json_ld": {"packet": 0}}}
    rig.scene.materials = [{"name": "m", "extensions": {
        "KHR_materials_emissive_strength": {"emissiveStrength": 3.0}}}]
    rig.meshes[0].material = 0
    rig.scene.extras = {"root_extensions": {"KHR_xmp_json_ld": {"packets": [{}]}}}
    rig.scene.extensions_required = ["KHR_materials_unlit", "KHR_materials_emissive_strength"]
    doc, _ = build_document(rig)
    assert doc["extensionsUsed"] == ["KHR_materials_emissive_strength", "KHR_xmp_json_ld"]
    assert doc["extensionsRequired"] == ["KHR_materials_emissive_strength"]
    out = tmp_path / "x.glb"
    write_gltf(rig, out)
    (report,) = validate([out])
    assert errors(report) == []


def test_writer_writes_near_affine_last_rows_exactly(tmp_path):
    rig = cylinder(segments=6, rings=3)
    ibm = rig.skins[0].inverse_binds.copy()
    ibm[:, 3, 3] = ONE_BELOW
    ibm[0, 3, 1] = 3e-7
    rig.skins = [Skin(rig.skins[0].joints, ibm, name="s")]
    out = tmp_path / "x.glb"
    write_gltf(rig, out)
    (report,) = validate([out])
    assert errors(report) == []
    doc, data = build_document(rig)
    acc = doc["accessors"][doc["skins"][0]["inverseBindMatrices"]]
    view = doc["bufferViews"][acc["bufferView"]]
    m = np.frombuffer(data, "<f4", acc["count"] * 16, view["byteOffset"]).reshape(-1, 16)
    assert m[:, [3, 7, 11, 15]].tolist() == [[0.0, 0.0, 0.0, 1.0]] * acc["count"]
def test_inspect_tells_the_dropped_extension_and_the_ibm_repair(max_file):
    info = json.loads(run("inspect", max_file, "--json").stdout)
    assert "extension KHR_lights is not carried over: its objects on the node, root, scene " \
           "are left out" in info["notes"]
    assert any("ended in a last row within 1e-05 of 0 0 0 1" in p for p in info["repairs"])


