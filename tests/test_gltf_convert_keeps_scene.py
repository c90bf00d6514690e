"""Nothing lost: a conversion keeps the look, the morph targets, every mesh and skin, and the
structure of the scene; and our evaluation of all of it is what three.js plays.

The judges are independent: the Khronos glTF-Validator, three.js replaying input and output,
the JSON of the files read by ``json``/``struct`` here, and (for pictures) the texture's own
pixels decoded by Pillow.
"""

from __future__ import annotations

import base64
import io
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from helpers.arrays import read_npz
from helpers.command import run
from helpers.gltf_docs import Doc, all_positions, diag
from helpers.gltf_files import PNG_RGBA, feature_doc, gltf_json, png
from helpers.oracles import replay, replay_info, validate
from helpers.paths import SAMPLES

from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_write import write_gltf

ALL_SAMPLES = sorted([*SAMPLES.glob("*.gltf"), *SAMPLES.glob("*.glb")])
needs_samples = pytest.mark.skipif(not ALL_SAMPLES, reason=f"no sample files in {SAMPLES}")


def _buffer(path: Path, buf: dict, binary: bytes | None) -> bytes:
    if "uri" not in buf:
        assert binary is not None
        return binary
    if buf["uri"].startswith("data:"):
        return base64.b64decode(buf["uri"].split(",", 1)[1])
    return (path.parent / buf["uri"]).read_bytes()


def image_bytes(path: Path) -> list[bytes]:
    js, binary = gltf_json(path)
    out = []
    for img in js.get("images", []):
        if "bufferView" in img:
            v = js["bufferViews"][img["bufferView"]]
            data = _buffer(path, js["buffers"][v["buffer"]], binary)
            out.append(bytes(data[v.get("byteOffset", 0):v.get("byteOffset", 0)
                                  + v["byteLength"]]))
        else:
            out.append(base64.b64decode(img["uri"].split(",", 1)[1]))
    return out


def counts(path: Path) -> dict:
    js, _ = gltf_json(path)
    meshes = js.get("meshes", [])
    return {
        **{k: len(js.get(k, [])) for k in ("materials", "textures", "samplers", "images",
                                             "meshes", "skins", "animations", "cameras")},
        "primitives": sum(len(m["primitives"]) for m in meshes),
        "morph_targets": sum(len(p.get("targets", [])) for m in meshes for p in m["primitives"]),
        "nodes_with_meshes": sum(1 for n in js.get("nodes", []) if "mesh" in n),
        "clip_names": [a.get("name") for a in js.get("animations", [])],
        "node_names": sorted(n.get("name", "") for n in js.get("nodes", [])),
        "scene_name": js["scenes"][js.get("scene", 0)].get("name") if js.get("scenes") else None,
        "materials_json": [{k: v for k, v in m.items()} for m in js.get("materials", [])],
    }


def codes(report: dict) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in report["messages"]:
        out[m["code"]] = min(out.get(m["code"], 9), m["severity"])
    return out


def assert_kept(src: Path, out: Path) -> None:
    """Counts, names, image bytes and validator messages of ``out`` match ``src``."""
    a, b = counts(src), counts(out)
    assert a == b
    assert image_bytes(src) == image_bytes(out)
    rin, rout = validate([src, out])
    assert rout["numErrors"] == 0 and rout["numWarnings"] == 0, rout
    if rin["numErrors"] == 0 and rin["numWarnings"] == 0:
        new = set(codes(rout)) - set(codes(rin))
        assert not new, f"new validator messages: {sorted(new)}"


def assert_plays_alike(src: Path, out: Path, n: int = 9) -> None:
    info = replay_info(src)
    clips = [(a["index"], np.linspace(0.0, a["duration"], n)) for a in info["animations"]]
    for index, times in clips or [(None, np.zeros(1))]:
        a = all_positions(replay(src, times, clip=index))
        b = all_positions(replay(out, times, clip=index))
        assert a.shape == b.shape
        err = np.abs(a - b).max()
        assert err <= 1e-5 * diag(a), f"clip {index}: {err:.3g} of diagonal {diag(a):.3g}"


@needs_samples
@pytest.mark.parametrize("sample", ALL_SAMPLES, ids=lambda p: p.name)
def test_samples_keep_everything_and_play_alike(sample, tmp_path):
    out = tmp_path / "out.glb"
    r = run("convert", sample, "-o", out)
    assert r.exit_code == 0, r.output
    assert_kept(sample, out)
    assert_plays_alike(sample, out)


# ---- a generated scene with every feature, made by editing the cylinder's JSON -------------


def jpeg(rgb=(30, 90, 200), size=(16, 16)) -> bytes:
    """A JPEG Pillow would not write again: quality 93, a comment, and an APP15 segment of our
    own after the SOI marker (Pillow drops unknown APP segments when it saves)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", size, rgb).save(buf, format="JPEG", quality=93, comment=b"copied")
    raw = buf.getvalue()
    app = b"skin2gltf: copied, never re-encoded"
    return raw[:2] + b"\xff\xef" + struct.pack(">H", len(app) + 2) + app + raw[2:]


def test_the_test_images_are_ones_pillow_would_not_write():
    """The premise of the texture-bytes tests: decoding and saving again changes the bytes."""
    from PIL import Image

    for raw, fmt in ((jpeg(), "JPEG"), (png(), "PNG")):
        with Image.open(io.BytesIO(raw)) as im:
            again = io.BytesIO()
            im.save(again, format=fmt)
        assert again.getvalue() != raw, fmt


def test_course_rig_with_a_jpeg_texture_copies_its_bytes(tmp_path):
    obj = course_rig(tmp_path)
    obj.write_text("mtllib rig.mtl\nusemtl skin\n" + obj.read_text())
    (tmp_path / "rig.mtl").write_text("newmtl skin\nmap_Kd tex.jpg\n")
    (tmp_path / "tex.jpg").write_bytes(jpeg())
    out = tmp_path / "rig.glb"
    r = run("convert", obj, "-o", out)
    assert r.exit_code == 0, r.output
    assert image_bytes(out) == [jpeg()]
    assert gltf_json(out)[0]["images"][0]["mimeType"] == "image/jpeg"


def test_the_test_png_is_one_pillow_would_not_write():
    """The premise of the texture-bytes tests: decoding and saving again changes the bytes."""
    from PIL import Image

    raw = png()
    with Image.open(io.BytesIO(raw)) as im:
        assert im.size == (8, 8) and im.getpixel((3, 5)) == PNG_RGBA
        again = io.BytesIO()
        im.save(again, format="PNG")
    assert again.getvalue() != raw


@pytest.fixture
def feature_file(tmp_path) -> Path:
    return feature_doc(tmp_path).save(tmp_path / "features.gltf")


def test_feature_scene_input_is_valid(feature_file):
    (report,) = validate([feature_file])
    assert report["numErrors"] == 0, report["messages"][:5]


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_feature_scene_keeps_everything_and_plays_alike(feature_file, ext, tmp_path):
    out = tmp_path / f"out{ext}"
    r = run("convert", feature_file, "-o", out)
    assert r.exit_code == 0, r.output
    assert_kept(feature_file, out)
    assert_plays_alike(feature_file, out)
    js, _ = gltf_json(out)
    assert js["materials"][0]["extensions"] == {
        "KHR_materials_emissive_strength": {"emissiveStrength": 2.0}}
    assert js["extensionsUsed"] == ["KHR_materials_emissive_strength"]
    assert "name" not in js["animations"][0] and "name" not in js["scenes"][0]
    assert js["meshes"][0]["extras"] == {"targetNames": ["bulge", "shift"]}
    prop = next(n for n in js["nodes"] if n.get("name") == "prop")
    assert prop["extras"] == {"tag": 7}
    attrs = js["meshes"][0]["primitives"][0]["attributes"]
    assert {"COLOR_0", "TEXCOORD_0", "TEXCOORD_1", "TANGENT"} <= set(attrs)
    # The prop still hangs under joint 1.
    parent = next(n for n in js["nodes"] if js["nodes"].index(prop) in n.get("children", []))
    assert parent["name"] == "joint_1"


def test_bake_evaluates_morphs_rigid_meshes_and_every_skin_as_three(feature_file, tmp_path):
    info = replay_info(feature_file)
    duration = info["animations"][0]["duration"]
    out = tmp_path / "b.npz"
    r = run("bake", feature_file, "-o", out, "--fps", "4")
    assert r.exit_code == 0, r.output
    baked = read_npz(out)
    # A cache lists the meshes in glTF node order, each node's primitives in order.
    meshes = replay(feature_file, baked["times"], clip=0)["meshes"]
    meshes.sort(key=lambda m: (m["node"], m["primitive"]))
    three = np.concatenate([m["positions"] for m in meshes], axis=1)
    assert baked["times"][-1] == pytest.approx(duration)
    assert three.shape == baked["positions"].shape
    assert np.abs(three - baked["positions"]).max() <= 1e-5 * diag(three)
    # The morph weights do move things (else this would pass on a rig without targets).
    assert np.abs(three[1] - three[0]).max() > 0.05


def test_morph_cache_keeps_the_look_and_reads_back(feature_file, tmp_path):
    out = tmp_path / "cache.glb"
    assert run("bake", feature_file, "-o", out, "--fps", "2").exit_code == 0
    js, _ = gltf_json(out)
    assert len(js["materials"]) == 1 and image_bytes(out) == [png()]
    # One primitive per input primitive (the mesh shown by two nodes twice), each with its
    # material: the cylinder's is 0, the prop has none.
    assert [p.get("material") for p in js["meshes"][0]["primitives"]] == [0, None, 0]
    (report,) = validate([out])
    assert report["numErrors"] == 0 and report["numWarnings"] == 0
    r = run("inspect", out, "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["meshes"][0]["morph_targets"] > 0
    png_out = tmp_path / "cache.png"
    r = run("preview", out, "-o", png_out, "--size", "64x64", "--quiet")
    assert r.exit_code == 0, r.output


def test_inspect_describes_the_scene(feature_file):
    r = run("inspect", feature_file, "--json")
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    assert [m["skinned"] for m in info["meshes"]] == [True, False, True]
    assert info["meshes"][0]["target_names"] == ["bulge", "shift"]
    assert info["images"] == [{"name": "red", "mime_type": "image/png", "bytes": len(png()),
                               "size": [8, 8]}]
    assert info["cameras"] == 1 and len(info["skins"]) == 2
    assert info["extensions"] == ["KHR_materials_emissive_strength"]
    text = run("inspect", feature_file).stdout
    assert "rigid on prop" in text and "2 morph targets (bulge, shift)" in text


# ---- rule breaks: found, repaired, reported ------------------------------------------------


def broken_ibm_doc(tmp_path: Path) -> Path:
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    d = Doc(src)
    ibm = d.accessor(d.js["skins"][0]["inverseBindMatrices"]).astype("<f4").copy()
    ibm[1, 3] = 0.5  # the last row of matrix 1 (column-major element 3) is no longer 0 0 0 1
    d.js["skins"][0]["inverseBindMatrices"] = d.add(ibm, "MAT4", 5126)
    return d.save(tmp_path / "bad_ibm.gltf")


def test_invalid_inverse_bind_is_repaired_and_reported(tmp_path):
    bad = broken_ibm_doc(tmp_path)
    (report,) = validate([bad])
    assert "ACCESSOR_INVALID_IBM" in codes(report)  # the validator agrees it is broken
    r = run("inspect", bad, "--strict")
    assert r.exit_code == 1 and "recomputed from the rest pose" in r.stdout
    out = tmp_path / "fixed.glb"
    r = run("convert", bad, "-o", out)
    assert r.exit_code == 0, r.output
    repaired = [ln for ln in r.stderr.splitlines() if ln.startswith("repaired:")]
    assert len(repaired) == 1 and "inverse bind matri" in repaired[0]
    (fixed,) = validate([out])
    assert fixed["numErrors"] == 0 and fixed["numWarnings"] == 0
    # Repaired from the rest pose: it plays like the unbroken cylinder.
    assert_plays_alike(tmp_path / "base.gltf", out)
    clean = run("inspect", out, "--strict")
    assert clean.exit_code == 0, clean.output


# ---- Draco ---------------------------------------------------------------------------------


def test_draco_compressed_skinned_file_converts_and_plays_like_the_original(tmp_path):
    import DracoPy

    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=12, rings=7), src, embed=True)
    d = Doc(src)
    prim = d.js["meshes"][0]["primitives"][0]
    a = prim["attributes"]
    pos = d.accessor(a["POSITION"]).astype(np.float32)
    faces = d.accessor(prim["indices"]).reshape(-1, 3).astype(np.uint32)
    generic = {1: d.accessor(a["JOINTS_0"]).astype(np.uint8),
               2: d.accessor(a["WEIGHTS_0"]).astype(np.float32),
               3: d.accessor(a["NORMAL"]).astype(np.float32)}
    blob = DracoPy.encode(pos, faces, quantization_bits=30, compression_level=7,
                          preserve_order=True, generic_attributes=generic)
    decoded = DracoPy.decode(blob)
    ids = {"POSITION": next(x["unique_id"] for x in decoded.attributes
                            if x["attribute_type"] == 0)}
    ids.update({"JOINTS_0": 1, "WEIGHTS_0": 2, "NORMAL": 3})
    d.data += b"\0" * ((-len(d.data)) % 4)
    d.js["bufferViews"].append({"buffer": 0, "byteOffset": len(d.data),
                                "byteLength": len(blob)})
    d.data += blob
    for key in ("POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"):
        del d.js["accessors"][a[key]]["bufferView"]
    del d.js["accessors"][prim["indices"]]["bufferView"]
    prim["extensions"] = {"KHR_draco_mesh_compression": {
        "bufferView": len(d.js["bufferViews"]) - 1, "attributes": ids}}
    d.js["extensionsUsed"] = d.js["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    draco = d.save(tmp_path / "draco.gltf")
    out = tmp_path / "out.glb"
    r = run("convert", draco, "-o", out)
    assert r.exit_code == 0, r.output
    js, _ = gltf_json(out)
    assert "extensionsRequired" not in js  # written uncompressed
    (report,) = validate([out])
    assert report["numErrors"] == 0 and report["numWarnings"] == 0
    # Draco may reorder faces; vertex order is preserved, so compare vertex by vertex.
    assert_plays_alike(src, out)


# ---- course input gets its look ------------------------------------------------------------


def course_rig(tmp_path: Path) -> Path:
    from skin2gltf.io.course import write_course_rig
    from skin2gltf.monster import monster_parts

    skeleton, mesh, key_t, key_q = monster_parts()
    write_course_rig(tmp_path, "rig", skeleton, mesh, key_t[:2], key_q[:2])
    return tmp_path / "rig.obj"


def test_course_rig_with_a_png_beside_it_gets_that_texture(tmp_path):
    obj = course_rig(tmp_path)
    (tmp_path / "rig.png").write_bytes(png((10, 200, 30, 255)))
    out = tmp_path / "rig.glb"
    r = run("convert", obj, "-o", out)
    assert r.exit_code == 0, r.output
    js, _ = gltf_json(out)
    tex = js["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"]
    assert js["textures"][tex]["source"] == 0
    assert image_bytes(out) == [(tmp_path / "rig.png").read_bytes()]
    assert js["images"][0]["mimeType"] == "image/png"
    assert all(p.get("material") == 0 for m in js["meshes"] for p in m["primitives"])
    (report,) = validate([out])
    assert report["numErrors"] == 0 and report["numWarnings"] == 0
    notes = json.loads(run("inspect", obj, "--json").stdout)["notes"]
    assert any("base-colour texture" in n and "rig.png" in n for n in notes)


def test_course_rig_with_mtl_materials_gets_one_primitive_each(tmp_path):
    obj = course_rig(tmp_path)
    lines = obj.read_text().splitlines()
    first_f = next(i for i, ln in enumerate(lines) if ln.startswith("f "))
    n_f = sum(ln.startswith("f ") for ln in lines)
    half = first_f + n_f // 2
    lines.insert(half, "usemtl green")
    lines.insert(first_f, "usemtl red")
    lines.insert(0, "mtllib rig.mtl")
    obj.write_text("\n".join(lines) + "\n")
    (tmp_path / "tex.png").write_bytes(png((0, 0, 255, 255)))
    (tmp_path / "rig.mtl").write_text("newmtl red\nKd 1 0 0\nd 0.5\nnewmtl green\nKd 0 1 0\n"
                                      "map_Kd -s 1 1 1 tex.png\n")
    out = tmp_path / "rig.gltf"
    r = run("convert", obj, "-o", out, "--embed")
    assert r.exit_code == 0, r.output
    js, _ = gltf_json(out)
    assert [m["name"] for m in js["materials"]] == ["red", "green"]
    red, green = js["materials"]
    assert red["pbrMetallicRoughness"]["baseColorFactor"] == [1.0, 0.0, 0.0, 0.5]
    assert red["alphaMode"] == "BLEND"
    assert green["pbrMetallicRoughness"]["baseColorFactor"] == [0.0, 1.0, 0.0, 1.0]
    assert image_bytes(out) == [(tmp_path / "tex.png").read_bytes()]
    (mesh,) = js["meshes"]
    assert [p["material"] for p in mesh["primitives"]] == [0, 1]
    tris = [js["accessors"][p["indices"]]["count"] // 3 for p in mesh["primitives"]]
    assert sum(tris) >= n_f and min(tris) > 0
    (report,) = validate([out])
    assert report["numErrors"] == 0 and report["numWarnings"] == 0


def test_mtl_errors_name_file_and_line(tmp_path):
    obj = course_rig(tmp_path)
    obj.write_text("mtllib rig.mtl\nusemtl a\n" + obj.read_text())
    (tmp_path / "rig.mtl").write_text("newmtl a\nKd 1 x 0\n")
    r = run("convert", obj, "-o", tmp_path / "o.glb")
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        f"Error: {tmp_path / 'rig.mtl'}:2: Kd: g: 'x' is not a number"]
    assert not (tmp_path / "o.glb").exists()


# ---- previews show the look ----------------------------------------------------------------


def _chroma(rgb: np.ndarray) -> np.ndarray:
    rgb = rgb.reshape(-1, 3).astype(np.float64)
    return rgb / np.maximum(rgb.sum(axis=1, keepdims=True), 1.0)


@needs_samples
@pytest.mark.parametrize("name", ["Fox.glb", "CesiumMan.glb"])
def test_preview_shows_the_texture(name, tmp_path):
    """Every front-facing triangle's centre is drawn in the colour of the texel its uv points
    at: closer to that texel than to the texel of the v-flipped uv, and than to the clay."""
    from PIL import Image

    from skin2gltf import evaluate, render
    from skin2gltf.io.gltf_read import read_gltf
    from skin2gltf.playback import STILL, preview_times
    from skin2gltf.preview import render_preview, scene_arrays

    src = SAMPLES / name
    if not src.exists():
        pytest.skip(f"{src} is absent")
    rig = read_gltf(src)
    size = (240, 240)
    image = render_preview(rig, STILL, mode="shaded", size=size, camera="front")[0]
    times, _ = preview_times(rig.animations[0], STILL, time=0.0)
    arrays = scene_arrays(rig, rig.animations[0], times)
    p = arrays["positions"]
    corners = np.array([p.min(axis=(0, 1)), p.max(axis=(0, 1))])
    cam, yfov, _ = render.camera_for(render.PreviewScene(**arrays, frame_also=corners), "front",
                                     size)
    tex = np.asarray(Image.open(io.BytesIO(image_bytes(src)[0])).convert("RGB"))
    h, w = tex.shape[:2]

    def texel(uv: np.ndarray) -> np.ndarray:
        uv = uv % 1.0
        rows = (uv[:, 1] * (h - 1)).round().astype(int)
        return tex[rows, (uv[:, 0] * (w - 1)).round().astype(int)]

    posed = evaluate.pose(rig, rig.animations[0], [0.0])
    got, right, flipped = [], [], []
    for m, p in zip(rig.meshes, posed, strict=True):
        tri = p[0][m.faces]
        centre = tri.mean(axis=1)
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        front = np.einsum("ij,ij->i", normal, cam[:3, 3] - centre) > 0
        uv = m.uvs[m.faces].mean(axis=1)
        xy = render.project(centre, cam, yfov, size)
        ok = front & np.all(np.isfinite(xy), axis=1)
        xy = xy[ok].astype(int)
        inside = (xy[:, 0] >= 0) & (xy[:, 0] < size[0]) & (xy[:, 1] >= 0) & (xy[:, 1] < size[1])
        xy, uv = xy[inside], uv[ok][inside]
        got.append(image[xy[:, 1], xy[:, 0]])
        right.append(texel(uv))
        flipped.append(texel(np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])))
    got, right, flipped = (_chroma(np.concatenate(x)) for x in (got, right, flipped))
    clay = _chroma(np.asarray(render._CLAY[:3]))
    telling = np.abs(right - flipped).sum(axis=1) > 0.1
    assert telling.sum() > 20
    d_right = np.abs(got - right).sum(axis=1)
    # Occluded triangles add noise; a flipped v (measured: 0.12 on Fox) falls far below.
    assert np.mean(d_right[telling] < np.abs(got - flipped).sum(axis=1)[telling]) > 0.5
    assert np.mean(d_right < np.abs(got - clay).sum(axis=1)) > 0.75


def test_external_images_are_read_beside_the_file_and_confined_to_its_folder(tmp_path):
    d = feature_doc(tmp_path)
    (tmp_path / "tex").mkdir()
    (tmp_path / "tex" / "red skin.png").write_bytes(png((255, 0, 0, 255)))
    d.js["images"][0] = {"uri": "tex/red%20skin.png"}
    src = d.save(tmp_path / "external.gltf")
    out = tmp_path / "out.glb"
    r = run("convert", src, "-o", out)
    assert r.exit_code == 0, r.output
    assert image_bytes(out) == [(tmp_path / "tex" / "red skin.png").read_bytes()]
    assert gltf_json(out)[0]["images"][0]["mimeType"] == "image/png"  # sniffed from the bytes
    d.js["images"][0] = {"uri": "../secret.png"}
    bad = d.save(tmp_path / "escape.gltf")
    r = run("convert", bad, "-o", tmp_path / "x.glb")
    assert r.exit_code == 2 and "/images/0/uri" in r.stderr
    assert "leaves the file's folder" in r.stderr
    assert not (tmp_path / "x.glb").exists()
