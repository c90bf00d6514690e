"""What ``inspect`` says is what the validator and the file say.

* "problems: none" holds exactly when the Khronos glTF-Validator finds no error in what
  ``convert`` writes: over every real sample, every fixture, the generated rigs and a 3ds Max-like
  export; and for each rule the validator applies, a rig made to break it gets the same issue
  codes from the validator (on the written file) as from ``inspect`` (on the rig), and a rig
  just inside the validator's tolerance gets none from either.
* ``inspect`` tells the size (the rest pose's box in the output's axes, height in metres,
  against the positions three.js reports), the guesses a reader made, and the clips by index.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers.command import run
from helpers.course import TREE, write_rig
from helpers.gltf_files import max_export, png
from helpers.oracles import replay, validate
from helpers.paths import ROOT, SAMPLES

from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_rules import written_problems
from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.rig import Animation, Channel, Image, Skin

SAMPLE_FILES = sorted([*SAMPLES.glob("*.gltf"), *SAMPLES.glob("*.glb")])


def error_codes(path: Path) -> list[str]:
    (report,) = validate([path])
    return sorted({m["code"] for m in report["messages"] if m["severity"] == 0})


def problem_codes(problems: list[str]) -> list[str]:
    return sorted({m.group(1) for p in problems for m in [re.search(r"\[([A-Z0-9_]+)\]$", p)]
                   if m})


def inputs(tmp_path: Path) -> list[Path]:
    """Every real sample, the fixtures, a generated cylinder and a 3ds Max-like export."""
    files = list(SAMPLE_FILES)
    for name in ("monster.obj", "monster.skeleton", "monster.animations"):
        shutil.copy(ROOT / "fixtures" / name, tmp_path / name)
    files.append(tmp_path / "monster.obj")
    cyl = tmp_path / "cylinder.glb"
    assert run("cylinder", "-o", cyl, "--segments", "8", "--rings", "4", "-q").exit_code == 0
    files.append(cyl)
    files.append(max_export(tmp_path))
    files.append(write_rig(tmp_path, "small", TREE[:6], keys=3, vertices=60))
    bare = write_rig(tmp_path, "bare", TREE[:6], keys=3, vertices=60)  # no sk: heat weights
    bare.write_text("".join(ln for ln in bare.read_text().splitlines(True)
                            if not ln.startswith("sk ")))
    files.append(bare)
    return files


def test_problems_none_exactly_when_the_validator_finds_no_error_in_the_output(tmp_path):
    """(validator errors on convert's output == 0) iff (inspect's problems are empty), for
    every input; and the codes agree."""
    seen = []
    for k, src in enumerate(inputs(tmp_path)):
        r = run("inspect", src, "--json")
        assert r.exit_code == 0, (src, r.output)
        problems = json.loads(r.stdout)["problems"]
        out = tmp_path / f"out{k}.glb"
        c = run("convert", src, "-o", out, "-q")
        assert c.exit_code == 0, (src, c.output)
        codes = error_codes(out)
        assert (codes == []) == (problems == []), (src.name, codes, problems)
        assert problem_codes(problems) == codes, src.name
        seen.append(src.name)
    assert {"monster.obj", "max.gltf", "small.obj", "bare.obj"} <= set(seen)


# ---- each rule: the validator on the written file, inspect on the rig -------------------------


def base():
    return cylinder(segments=6, rings=3, angles_deg=[0, 45])


def _keys(rig, scale: float):
    a = rig.animations[0]
    chans = [replace(c, values=c.values * scale) if c.path == "rotation" else c
             for c in a.channels]
    return replace(rig, animations=[replace(a, channels=chans)])


def _node_rotation(rig, length: float):
    sk = rig.skeleton
    q = sk.rotations.copy()
    q[1] = [0.6 * length, 0.0, 0.0, 0.8 * length]
    return replace(rig, skeleton=replace(sk, rotations=q))


def _weights(rig, row, joints=None):
    m = rig.meshes[0]
    w = m.weights.copy()
    w[0] = row
    j = m.joints.copy()
    if joints is not None:
        j[0] = joints
    return replace(rig, meshes=[replace(m, weights=w, joints=j), *rig.meshes[1:]])


def _ibm(rig, off: float):
    s = rig.skins[0]
    ibm = s.inverse_binds.copy()
    ibm[1, 3, 0] = off
    return replace(rig, skins=[Skin(s.joints, ibm, name=s.name)])


def _normals(rig, length: float):
    m = rig.meshes[0]
    return replace(rig, meshes=[replace(m, normals=m.normals * length)])


def _attribute(rig, key, value):
    m = rig.meshes[0]
    return replace(rig, meshes=[replace(m, attributes={key: np.tile(value, (len(m.positions),
                                                                          1))})])


def _negative_time(rig):
    c = Channel(1, "scale", [-0.5, 1.0], [[1, 1, 1], [1, 1, 1]])
    return replace(rig, animations=[Animation("a", [c])])


def webp() -> bytes:
    import io

    from PIL import Image as PilImage

    buf = io.BytesIO()
    PilImage.new("RGB", (4, 4), (9, 99, 199)).save(buf, format="WEBP")
    return buf.getvalue()


def _look(rig, material, mime="image/png", data=None):
    sc = replace(rig.scene, materials=[material], textures=[{"source": 0}],
                 images=[Image(png() if data is None else data, mime)])
    m = replace(rig.meshes[0], material=0, uvs=None)
    return replace(rig, scene=sc, meshes=[m])


def _camera(rig, cam):
    sc = replace(rig.scene, cameras=[cam], nodes={1: {"camera": 0}})
    return replace(rig, scene=sc)


def _skeleton_root(rig):
    s = rig.skins[0]
    return replace(rig, skins=[replace(s, root=2)])


def _spot(rig):
    light = {"type": "spot", "spot": {"innerConeAngle": 0.5, "outerConeAngle": 0.4}}
    sc = replace(rig.scene, extras={"root_extensions": {"KHR_lights_punctual": {
        "lights": [light]}}}, nodes={2: {"extensions": {"KHR_lights_punctual": {"light": 0}}}})
    return replace(rig, scene=sc)


def _misplaced(rig):
    mat = {"name": "m", "extensions": {"KHR_lights_punctual": {"light": 0}}}
    return replace(rig, scene=replace(rig.scene, materials=[mat]),
                   meshes=[replace(rig.meshes[0], material=0)])


CASES = {
    "clean": (lambda r: r, []),
    "rotation keys 1.005 (within 0.00769)": (lambda r: _keys(r, 1.005), []),
    "rotation keys 1.01": (lambda r: _keys(r, 1.01),
                           ["ACCESSOR_ANIMATION_SAMPLER_OUTPUT_NON_NORMALIZED_QUATERNION"]),
    "node rotation 1.005": (lambda r: _node_rotation(r, 1.005), []),
    "node rotation 1.01": (lambda r: _node_rotation(r, 1.01), ["ROTATION_NON_UNIT"]),
    "node rotation w 1.01": (lambda r: replace(r, skeleton=replace(r.skeleton, rotations=np.r_[
        r.skeleton.rotations[:1], [[0, 0, 0, 1.01]], r.skeleton.rotations[2:]])),
        ["VALUE_NOT_IN_RANGE"]),  # the validator checks the length of those in range only
    "metallic factor 2": (lambda r: replace(r, scene=replace(r.scene, materials=[
        {"pbrMetallicRoughness": {"metallicFactor": 2.0}}]), meshes=[
        replace(r.meshes[0], material=0)]), ["VALUE_NOT_IN_RANGE"]),
    "weights 0.9 (renormalised)": (lambda r: _weights(r, [0.5, 0.4]), []),
    "all-zero weights (given to joint 0)": (lambda r: _weights(r, [0.0, 0.0]), []),
    # (the writer names joint 0 in the slot of a weight that is not positive)
    "negative weight": (lambda r: _weights(r, [1.25, -0.25]),
                        ["ACCESSOR_WEIGHTS_NEGATIVE", "ACCESSOR_WEIGHTS_NON_NORMALIZED",
                         "ACCESSOR_JOINTS_INDEX_DUPLICATE"]),
    "joint twice": (lambda r: _weights(r, [0.5, 0.5], [1, 1]),
                    ["ACCESSOR_JOINTS_INDEX_DUPLICATE", "ACCESSOR_WEIGHTS_NON_NORMALIZED"]),
    "ibm last row 3e-7 (written exactly)": (lambda r: _ibm(r, 3e-7), []),
    "ibm last row 1e-3": (lambda r: _ibm(r, 1e-3), ["ACCESSOR_INVALID_IBM"]),
    "normals 1.005": (lambda r: _normals(r, 1.005), []),
    "normals 1.01": (lambda r: _normals(r, 1.01), ["ACCESSOR_VECTOR3_NON_UNIT"]),
    "tangent w 0.5": (lambda r: replace(_attribute(r, "TANGENT", [1.0, 0, 0, 0.5])),
                      ["ACCESSOR_INVALID_SIGN"]),
    "colour 1.5": (lambda r: _attribute(r, "COLOR_0", [1.5, 0.5, 0.5, 1.0]),
                   ["ACCESSOR_NON_CLAMPED"]),
    "negative key time": (_negative_time, ["ACCESSOR_ANIMATION_INPUT_NEGATIVE"]),
    "texture without uvs": (lambda r: _look(r, {"pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}}}), ["MESH_PRIMITIVE_TOO_FEW_TEXCOORDS"]),
    "PNG declared JPEG": (lambda r: _look(r, {"name": "plain"}, mime="image/jpeg"),
                          ["IMAGE_MIME_TYPE_INVALID"]),
    "zfar before znear": (lambda r: _camera(r, {"type": "perspective", "perspective": {
        "yfov": 0.7, "znear": 2.0, "zfar": 1.0}}), ["CAMERA_ZFAR_LEQUAL_ZNEAR"]),
    "skeleton not a common root": (_skeleton_root, ["SKIN_SKELETON_INVALID"]),
    "yfov 0": (lambda r: _camera(r, {"type": "perspective", "perspective": {
        "yfov": 0.0, "znear": 0.1}}), ["VALUE_NOT_IN_RANGE"]),
    "PNG declared WebP": (lambda r: _look(r, {"name": "plain"}, mime="image/webp"),
                          ["IMAGE_MIME_TYPE_INVALID", "TEXTURE_INVALID_IMAGE_MIME_TYPE"]),
    "WebP without EXT_texture_webp": (lambda r: _look(r, {"name": "plain"}, mime="image/webp",
                                                      data=webp()),
                                      ["IMAGE_NON_ENABLED_MIME_TYPE",
                                       "TEXTURE_INVALID_IMAGE_MIME_TYPE"]),
    "CUBICSPLINE of one key": (lambda r: replace(r, animations=[Animation("a", [Channel(
        1, "scale", [0.0], [[[0, 0, 0], [1, 1, 1], [0, 0, 0]]], "CUBICSPLINE")])]),
        ["ANIMATION_SAMPLER_INPUT_ACCESSOR_TOO_FEW_ELEMENTS"]),
    "spot cone angles": (_spot, ["KHR_LIGHTS_PUNCTUAL_LIGHT_SPOT_ANGLES"]),
    "light on a material": (_misplaced, ["UNEXPECTED_EXTENSION_OBJECT"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_rule_agrees_with_the_validator(case, tmp_path):
    make, expected = CASES[case]
    rig = make(base())
    out = tmp_path / "x.glb"
    write_gltf(rig, out)
    problems = written_problems(rig)
    assert (error_codes(out), problem_codes(problems)) == (sorted(expected),) * 2, problems
    assert len(problems) == len(problem_codes(problems))  # each line names its code


def test_writer_refusal_is_a_problem_and_the_rest_is_still_checked():
    rig = _node_rotation(base(), 1.01)
    a = rig.animations[0]
    c = a.channels[0]
    t = c.times.copy()
    t[1] = t[0]
    rig = replace(rig, animations=[replace(a, channels=[replace(c, times=t), *a.channels[1:]])])
    problems = written_problems(rig)
    assert problems[0].startswith("convert refuses it: animation ") and "not strictly " \
        "increasing in float32" in problems[0]
    assert problem_codes(problems) == ["ROTATION_NON_UNIT"]


# ---- size, guesses, clips -------------------------------------------------------------------


def test_size_is_the_box_three_js_shows_at_rest(tmp_path):
    src = tmp_path / "c.glb"
    assert run("cylinder", "-o", src, "--segments", "8", "--rings", "4", "-q").exit_code == 0
    info = json.loads(run("inspect", src, "--json").stdout)
    three = np.concatenate([m["positions"][0] for m in replay(src, [0.0])["meshes"]])
    size = info["size"]
    np.testing.assert_allclose(size["min"], three.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(size["max"], three.max(axis=0), atol=1e-6)
    assert size["height"] == pytest.approx(np.ptp(three[:, 1]), abs=1e-6)
    text = run("inspect", src).stdout
    assert f"size: {size['height']:.4g} m tall (y); box x " in text


def test_size_of_a_skeleton_without_mesh_is_its_joints(tmp_path):
    bvh = tmp_path / "s.bvh"
    bvh.write_text("HIERARCHY\nROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xrotation Yrotation "
                   "Zrotation\n  JOINT head\n  {\n    OFFSET 0 1.5 0\n    CHANNELS 3 Xrotation "
                   "Yrotation Zrotation\n    End Site\n    {\n      OFFSET 0 0.2 0\n    }\n  }\n"
                   "}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 0 0 0\n")
    info = json.loads(run("inspect", bvh, "--json").stdout)
    if info["size"]["of"] == "joints":
        assert info["size"]["height"] == pytest.approx(1.7, abs=1e-9)
    else:  # a reader that gives the skeleton a body: still at least the joints' extent
        assert info["size"]["height"] >= 1.5


def test_guesses_are_shown(tmp_path, monkeypatch):
    from skin2gltf import report

    src = tmp_path / "c.glb"
    assert run("cylinder", "-o", src, "--segments", "8", "--rings", "4", "-q").exit_code == 0
    from skin2gltf.io.load import load_rig

    rig = load_rig(src)
    rig.guesses.append("units: centimetres (a figure 170 units tall); --scale overrides")
    info = report.describe(rig)
    assert info["guesses"] == rig.guesses
    assert "guess: units: centimetres (a figure 170 units tall); --scale overrides" in (
        report.format_text(info).splitlines())


def test_clips_are_listed_with_their_index_and_unnamed_ones_say_so(tmp_path):
    rig = base()
    a = rig.animations[0]
    rig = replace(rig, animations=[a, replace(a, name=None)])
    out = tmp_path / "two.glb"
    write_gltf(rig, out)
    info = json.loads(run("inspect", out, "--json").stdout)
    assert [(c["index"], c["name"]) for c in info["clips"]] == [(0, a.name), (1, None)]
    lines = run("inspect", out).stdout.splitlines()
    assert any(ln.startswith(f"  0 {a.name}: ") for ln in lines)
    assert any(ln.startswith("  1 (unnamed): ") for ln in lines)


def test_strict_fails_on_repairs_too(tmp_path):
    src = max_export(tmp_path)
    r = run("inspect", src, "--strict")
    assert r.exit_code == 1
    assert "problems: none" in r.stdout
    assert "repaired on reading (convert writes the repaired rig):" in r.stdout


def test_unnamed_materials_and_images_are_told_by_index_alone(tmp_path):
    rig = _look(cylinder(), {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}})
    path = tmp_path / "look.glb"
    write_gltf(rig, path)
    r = run("inspect", path)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert "material 0: opaque" in lines
    assert any(line.startswith("image 0: image/png, 8x8, ") for line in lines), lines
