"""Skinned glTF written by other tools: read, evaluate, re-export.

Judged by three.js replaying the original and our output, and by the Khronos validator.
"""

import base64
import copy
import json

import numpy as np
import pytest
from helpers.command import run
from helpers.gltf_docs import Doc, all_positions, diag
from helpers.oracles import assert_valid, replay, replay_info
from helpers.paths import SAMPLES, needs_samples

from skin2gltf.errors import Skin2GltfError
from skin2gltf.evaluate import pose
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.io.gltf_write import write_gltf

SAMPLE_FILES = sorted(SAMPLES.glob("*.gltf")) or [pytest.param(None, marks=needs_samples)]


def clip_times(path, n=9):
    info = replay_info(path)
    return [(a["index"], np.linspace(0, a["duration"], n)) for a in info["animations"]]


@pytest.mark.parametrize("sample", SAMPLE_FILES, ids=lambda p: getattr(p, "name", "none"))
@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_reexport_plays_like_the_original_in_three(sample, ext, tmp_path, engine):
    out = tmp_path / f"out{ext}"
    r = run("convert", sample, "-o", out)
    assert r.exit_code == 0, r.output
    assert_valid(out)
    for index, times in clip_times(sample):
        a = all_positions(replay(sample, times, clip=index, engine=engine))
        b = all_positions(replay(out, times, clip=index, engine=engine))
        assert a.shape == b.shape
        err = np.abs(a - b).max()
        assert err <= 1e-5 * diag(a), f"clip {index}: {err:.3g}"
        assert np.abs(a - a[:1]).max() > 1e-3 * diag(a)  # the clip moves something


@pytest.mark.parametrize("sample", SAMPLE_FILES, ids=lambda p: getattr(p, "name", "none"))
def test_our_evaluation_of_samples_equals_three(sample, engine):
    rig = read_gltf(sample)
    for index, times in clip_times(sample):
        ours = np.concatenate(pose(rig, rig.animations[index], times), axis=1)
        theirs = all_positions(replay(sample, times, clip=index, engine=engine))
        err = np.abs(ours - theirs).max() / diag(theirs)
        if engine == "babylon" and sample.name == "SimpleSkin.gltf":
            # Babylon's slerp rescales rotation keys that are not unit length (SimpleSkin's
            # are not); three.js and we use them as stored. See the test below.
            assert 1e-5 < err <= 1e-4, f"{err:.3g}"
        else:
            assert err <= 1e-5, f"{engine}: {err:.3g}"


def test_babylon_differs_on_simple_skin_only_by_its_non_unit_keys(samples, tmp_path):
    """With SimpleSkin's rotation keys normalised, Babylon.js plays it as we evaluate it."""
    sample = next(p for p in samples if p.name == "SimpleSkin.gltf")
    js = json.loads(sample.read_text())
    anim = js["animations"][0]
    outputs = [anim["samplers"][c["sampler"]]["output"] for c in anim["channels"]
               if c["target"]["path"] == "rotation"]
    assert outputs
    for i in outputs:  # float32 VEC4, tightly packed (as in SimpleSkin), edited in place
        acc = js["accessors"][i]
        view = js["bufferViews"][acc["bufferView"]]
        buf = js["buffers"][view["buffer"]]
        data = bytearray(base64.b64decode(buf["uri"].split(",", 1)[1]))
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        q = np.frombuffer(bytes(data), "<f4", acc["count"] * 4, start).reshape(-1, 4)
        norm = np.linalg.norm(q.astype(np.float64), axis=1, keepdims=True)
        assert np.abs(norm - 1).max() > 1e-4  # not unit as shipped
        data[start:start + q.nbytes] = (q / norm).astype("<f4").tobytes()
        buf["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    src = tmp_path / "unit.gltf"
    src.write_text(json.dumps(js))
    rig = read_gltf(src)
    for index, times in clip_times(src):
        ours = np.concatenate(pose(rig, rig.animations[index], times), axis=1)
        theirs = all_positions(replay(src, times, clip=index, engine="babylon"))
        assert np.abs(ours - theirs).max() <= 1e-5 * diag(theirs)


# ---- files with the features other exporters use, made by editing one of ours -------------


@pytest.fixture
def base_doc(tmp_path):
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    return Doc(src)


def edit_matrix_nodes_and_deep_mesh(d: Doc):
    """Joint nodes as matrices; the skinned mesh under a transformed parent (ignored)."""
    from scipy.spatial.transform import Rotation

    for n in d.js["nodes"][:3]:
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(n.pop("rotation", [0, 0, 0, 1])).as_matrix()
        m[:3, 3] = n.pop("translation", [0, 0, 0])
        n["matrix"] = m.T.reshape(-1).tolist()
    # Matrix nodes cannot be animated: keep only channels on nodes that keep TRS.
    d.js["animations"] = []
    d.js["nodes"].append({"name": "holder", "translation": [5, 0, 0], "scale": [2, 2, 2],
                          "children": [3]})
    d.js["scenes"][0]["nodes"] = [0, 4]


def edit_normalized_weights_and_no_ibm(d: Doc):
    prim = d.js["meshes"][0]["primitives"][0]
    w = d.accessor(prim["attributes"]["WEIGHTS_0"]).astype(np.float64)
    q = np.round(w * 255).astype(np.int64)
    q[:, 0] += 255 - q.sum(axis=1)  # normalised integers must sum to 255
    prim["attributes"]["WEIGHTS_0"] = d.add(q.astype("u1"), "VEC4", 5121, normalized=True,
                                            target=34962)
    # Without inverse bind matrices, they are identities: the mesh is bound at the origin.
    del d.js["skins"][0]["inverseBindMatrices"]


def edit_cubic_and_step_and_two_primitives(d: Doc):
    anim = d.js["animations"][0]
    for s in anim["samplers"]:
        v = d.accessor(s["output"]).astype(np.float64)
        if v.shape[1] == 4:
            s["interpolation"] = "STEP"
            continue
        tangents = np.zeros_like(v)
        tangents[:, 0] = 0.3  # some non-zero tangent: the path bulges between keys
        cubic = np.stack([tangents, v, -tangents], axis=1).reshape(-1, 3).astype("<f4")
        s["output"] = d.add(cubic, "VEC3", 5126)
        s["interpolation"] = "CUBICSPLINE"
    mesh = d.js["meshes"][0]
    prim = mesh["primitives"][0]
    idx = d.accessor(prim["indices"])[:, 0]
    half = (idx.size // 6) * 3
    p0, p1 = copy.deepcopy(prim), copy.deepcopy(prim)
    p0["indices"] = d.add(idx[:half].copy(), "SCALAR", 5123, target=34963)
    p1["indices"] = d.add(idx[half:].copy(), "SCALAR", 5123, target=34963)
    mesh["primitives"] = [p0, p1]


def _renumber_nodes(js: dict, new_of_old: dict[int, int]) -> None:
    for n in js["nodes"]:
        if "children" in n:
            n["children"] = [new_of_old[c] for c in n["children"]]
    for s in js.get("skins", []):
        s["joints"] = [new_of_old[j] for j in s["joints"]]
        if "skeleton" in s:
            s["skeleton"] = new_of_old[s["skeleton"]]
    for a in js.get("animations", []):
        for c in a["channels"]:
            c["target"]["node"] = new_of_old[c["target"]["node"]]
    for sc in js["scenes"]:
        sc["nodes"] = [new_of_old[i] for i in sc["nodes"]]


def edit_sample_twin(d: Doc):
    """What the samples exercise, made here so that a clone alone still tests it: skin joints
    that are not the first nodes and not in order (RiggedSimple, CesiumMan), the skinned mesh
    node under a parent with a matrix (RiggedSimple), samplers without an interpolation key
    (Fox), and rotation keys a little off unit length (SimpleSkin)."""
    js = d.js
    old = js["nodes"]
    order = [3, 2, 0, 1]  # the mesh node first, the joints after it and out of order
    js["nodes"] = [old[i] for i in order]
    _renumber_nodes(js, {o: k for k, o in enumerate(order)})
    mesh_node = 0
    js["nodes"].insert(0, {"name": "armature", "matrix": [1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0,
                                                            0.5, 0, 0, 1]})
    _renumber_nodes(js, {k: k + 1 for k in range(len(order))})
    js["nodes"][0]["children"] = [mesh_node + 1]
    js["scenes"][0]["nodes"] = [0 if i == mesh_node + 1 else i for i in js["scenes"][0]["nodes"]]
    for s in js["animations"][0]["samplers"]:
        s.pop("interpolation", None)
        v = d.accessor(s["output"]).astype(np.float64)
        if v.shape[1] == 4:
            s["output"] = d.add((v * 1.0002).astype("<f4"), "VEC4", 5126)


EDITS = [edit_matrix_nodes_and_deep_mesh, edit_normalized_weights_and_no_ibm,
         edit_cubic_and_step_and_two_primitives, edit_sample_twin]


@pytest.mark.parametrize("edit", EDITS, ids=lambda f: f.__name__[5:])
def test_foreign_features_read_evaluate_and_reexport(edit, base_doc, tmp_path, engine):
    edit(base_doc)
    src = base_doc.save(tmp_path / "foreign.gltf")
    rig = read_gltf(src)
    info = replay_info(src)
    runs = [(a["index"], np.linspace(0, a["duration"], 11)) for a in info["animations"]] or [
        (None, np.array([0.0]))
    ]
    out = tmp_path / "again.glb"
    r = run("convert", src, "-o", out)
    assert r.exit_code == 0, r.output
    assert_valid(out)
    for index, times in runs:
        theirs = all_positions(replay(src, times, clip=index, engine=engine))
        anim = rig.animations[index] if index is not None else None
        ours = np.concatenate(pose(rig, anim, times), axis=1)
        tol = 1e-5 * diag(theirs)
        assert np.abs(ours - theirs).max() <= tol
        again = all_positions(replay(out, times, clip=index, engine=engine))
        assert np.abs(again - theirs).max() <= tol


# ---- bad glTF input: file and JSON pointer named, exit 2, nothing written -----------------


def _break(d: Doc, what: str, tmp_path):
    js = d.js
    prim = js["meshes"][0]["primitives"][0]
    if what == "accessor past its buffer view":
        js["accessors"][prim["attributes"]["POSITION"]]["count"] += 10
        return "/accessors/1", "reaches past the end"
    if what == "joint index out of range":
        j = d.accessor(prim["attributes"]["JOINTS_0"]).copy()
        j[5, 0] = 9
        prim["attributes"]["JOINTS_0"] = d.add(j, "VEC4", 5121, target=34962)
        return "JOINTS_0", "uses joint 9"
    if what == "NaN position":
        p = d.accessor(prim["attributes"]["POSITION"]).copy()
        p[3, 1] = np.nan
        prim["attributes"]["POSITION"] = d.add(p, "VEC3", 5126, target=34962)
        return f"/accessors/{len(js['accessors']) - 1}", "NaN"
    if what == "skinned without weights":
        del prim["attributes"]["JOINTS_0"], prim["attributes"]["WEIGHTS_0"]
        return "/attributes", "has no JOINTS_0/WEIGHTS_0"
    if what == "bad node index":
        js["nodes"][0]["children"] = [17]
        return "/nodes/0/children", "17"
    raise AssertionError(what)


@pytest.mark.parametrize("what", ["accessor past its buffer view", "joint index out of range",
                                  "NaN position", "skinned without weights",
                                  "bad node index"])
def test_bad_gltf_is_refused_with_a_pointer(what, base_doc, tmp_path):
    pointer, message = _break(base_doc, what, tmp_path)
    src = base_doc.save(tmp_path / "bad.gltf")
    for cmd in (["convert", src, "-o", tmp_path / "o.glb"], ["bake", src, "-o",
                tmp_path / "o.npz"], ["inspect", src]):
        r = run(*cmd)
        assert r.exit_code == 2, r.output
        errors = r.stderr.splitlines()  # exactly one line, the Error: line
        assert len(errors) == 1 and errors[0].startswith("Error: "), r.stderr
        assert "bad.gltf" in errors[0], r.stderr
        assert pointer in errors[0] and message in errors[0], errors[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.gltf", "base.gltf"]


@pytest.mark.parametrize("uri,needle", [("/etc/passwd", "only relative"),
                                        ("../secret.bin", "leaves the file's folder"),
                                        ("http://example.com/a.bin", "only relative"),
                                        ("file:///etc/passwd", "only relative")])
def test_external_buffers_only_from_the_files_folder(uri, needle, tmp_path):
    src = tmp_path / "x.gltf"
    write_gltf(cylinder(), src)
    js = json.loads(src.read_text())
    js["buffers"][0]["uri"] = uri
    src.write_text(json.dumps(js))
    with pytest.raises(Skin2GltfError, match=needle) as e:
        read_gltf(src)
    assert "/buffers/0/uri" in str(e.value)


def test_external_bin_beside_the_file_is_read(tmp_path):
    src = tmp_path / "x.gltf"
    write_gltf(cylinder(), src)
    assert read_gltf(src).meshes[0].positions.shape == (458, 3)


def test_inspect_lists_every_rule_a_file_breaks(base_doc, tmp_path):
    d = base_doc
    prim = d.js["meshes"][0]["primitives"][0]
    w = d.accessor(prim["attributes"]["WEIGHTS_0"]).copy()
    w[3] *= 0.9  # does not sum to 1
    w[7, 1] = -0.25  # negative
    prim["attributes"]["WEIGHTS_0"] = d.add(w, "VEC4", 5126, target=34962)
    d.js["nodes"][1]["rotation"] = [0, 0, 0, 1.01]  # not unit
    s = d.js["animations"][0]["samplers"][0]
    t = d.accessor(s["input"]).copy()
    t[2, 0] = t[1, 0]  # not strictly increasing
    s["input"] = d.add(t, "SCALAR", 5126, minmax=True)
    src = d.save(tmp_path / "rules.gltf")
    r = run("inspect", src, "--json")
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    text = "\n".join(info["problems"])
    assert "with a negative weight [ACCESSOR_WEIGHTS_NEGATIVE]" in text
    assert "/nodes/1/rotation: a component is outside -1 to 1 [VALUE_NOT_IN_RANGE]" in text
    assert "not strictly increasing" in text
    assert "did not sum to 1 and are renormalised" in "\n".join(info["repairs"])
    clean = run("inspect", tmp_path / "base.gltf", "--json")
    assert json.loads(clean.stdout)["problems"] == json.loads(clean.stdout)["repairs"] == []
