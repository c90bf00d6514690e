"""glTF and image files made for the tests: a scene with every feature, a PNG no encoder would
write, and the JSON and binary chunk of a file read with nothing of skin2gltf's."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from helpers.gltf_docs import Doc
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_write import write_gltf


def gltf_json(path: Path) -> tuple[dict, bytes | None]:
    """The JSON and the GLB binary chunk of a file, read with nothing of ours."""
    raw = path.read_bytes()
    if raw[:4] != b"glTF":
        return json.loads(raw), None
    length = struct.unpack_from("<I", raw, 12)[0]
    js = json.loads(raw[20:20 + length])
    rest = raw[20 + length:]
    binary = rest[8:8 + struct.unpack_from("<I", rest, 0)[0]] if rest else None
    return js, binary


PNG_RGBA = (200, 40, 30, 255)


def png(rgba=PNG_RGBA, size=(8, 8)) -> bytes:
    """A solid RGBA PNG written by hand as no encoder would write it: a tEXt chunk before the
    pixels, zlib at level 1 split over two IDAT chunks, and a private ancillary chunk. Pillow
    re-encoding it (decode, save) gives other bytes, so a test that finds these bytes in the
    output proves the texture was copied, not re-encoded."""
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    w, h = size
    rows = b"".join(b"\0" + bytes(rgba) * w for _ in range(h))
    packed = zlib.compress(rows, 1)
    half = len(packed) // 2
    return b"".join([b"\x89PNG\r\n\x1a\n",
                     chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),
                     chunk(b"tEXt", b"Comment\0copied, never re-encoded"),
                     chunk(b"IDAT", packed[:half]), chunk(b"IDAT", packed[half:]),
                     chunk(b"skIn", b"private ancillary chunk"), chunk(b"IEND", b"")])


def feature_doc(tmp_path: Path) -> Doc:
    """The cylinder plus: a material with an embedded PNG texture and a sampler, a rigid prop
    under joint 1, morph targets on the skinned mesh and on an unskinned mesh with animated
    ``weights``, COLOR_0/TEXCOORD_1/TANGENT, a camera, extras, a second skin, no clip name and
    no scene name."""
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    d = Doc(src)
    js = d.js
    prim = js["meshes"][0]["primitives"][0]
    pos = d.accessor(prim["attributes"]["POSITION"]).astype(np.float64)
    v = pos.shape[0]
    # Look: a material with a texture (PNG as a data URI), a sampler, KHR_materials_emissive...
    js["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(png()).decode(),
                     "name": "red"}]
    js["samplers"] = [{"magFilter": 9728, "wrapS": 33071}]
    js["textures"] = [{"source": 0, "sampler": 0}]
    js["materials"] = [{"name": "skin", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
        "alphaMode": "MASK", "alphaCutoff": 0.3, "doubleSided": True,
        "emissiveFactor": [0.1, 0.0, 0.0],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}},
        "extras": {"note": "kept"}}]
    js["extensionsUsed"] = ["KHR_materials_emissive_strength"]
    prim["material"] = 0
    uv = np.column_stack([np.linspace(0, 1, v), np.linspace(1, 0, v)]).astype("<f4")
    prim["attributes"]["TEXCOORD_0"] = d.add(uv, "VEC2", 5126, target=34962)
    prim["attributes"]["TEXCOORD_1"] = d.add(uv[::-1].copy(), "VEC2", 5126, target=34962)
    col = np.tile([0.2, 0.5, 0.9, 1.0], (v, 1)).astype("<f4")
    prim["attributes"]["COLOR_0"] = d.add(col, "VEC4", 5126, target=34962)
    tan = np.tile([1.0, 0.0, 0.0, 1.0], (v, 1)).astype("<f4")
    prim["attributes"]["TANGENT"] = d.add(tan, "VEC4", 5126, target=34962)
    # Morph targets on the skinned mesh: bulge along x, and one along z.
    t0 = np.zeros((v, 3), "<f4")
    t0[:, 0] = 0.3 * (pos[:, 1] > 2.0)
    t1 = np.zeros((v, 3), "<f4")
    t1[:, 2] = 0.2
    prim["targets"] = [{"POSITION": d.add(t, "VEC3", 5126, target=34962, minmax=True)}
                       for t in (t0, t1)]
    js["meshes"][0]["weights"] = [0.25, 0.0]
    js["meshes"][0]["extras"] = {"targetNames": ["bulge", "shift"]}
    # A rigid prop (a triangle) under joint 1, with its own transform and morph target.
    tri = np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]], "<f4")
    tri_t = np.array([[0, 0, 0.4], [0, 0, 0.4], [0, 0, 0.4]], "<f4")
    js["meshes"].append({"name": "prop", "primitives": [{
        "attributes": {"POSITION": d.add(tri, "VEC3", 5126, target=34962, minmax=True)},
        "targets": [{"POSITION": d.add(tri_t, "VEC3", 5126, target=34962, minmax=True)}]}],
        "weights": [0.0]})
    js["nodes"].append({"name": "prop", "mesh": 1, "translation": [0.3, 0.2, 0.1],
                        "extras": {"tag": 7}})
    prop = len(js["nodes"]) - 1
    js["nodes"][1].setdefault("children", []).append(prop)
    # A camera on a node of its own.
    js["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.7, "znear": 0.1}}]
    js["nodes"].append({"name": "eye", "camera": 0, "translation": [0, 1, 6]})
    js["scenes"][0]["nodes"].append(len(js["nodes"]) - 1)
    # Morph weights animated on both meshes, LINEAR and STEP.
    anim = js["animations"][0]
    times = d.accessor(anim["samplers"][0]["input"]).reshape(-1).astype("<f4")
    k = times.size
    w_skin = np.column_stack([np.linspace(0, 1, k), np.linspace(1, 0, k)]).astype("<f4")
    w_prop = (np.arange(k) % 2).astype("<f4")
    for node, w, interp in ((js["scenes"][0]["nodes"][1], w_skin, "LINEAR"),
                            (prop, w_prop, "STEP")):
        anim["samplers"].append({"input": anim["samplers"][0]["input"],
                                 "output": d.add(w.reshape(-1), "SCALAR", 5126),
                                 "interpolation": interp})
        anim["channels"].append({"sampler": len(anim["samplers"]) - 1,
                                 "target": {"node": node, "path": "weights"}})
    del anim["name"]
    del js["scenes"][0]["name"]
    # A second skin: the same mesh drawn again through other joints' inverse binds.
    skin = js["skins"][0]
    js["skins"].append({"joints": skin["joints"][::-1],
                        "inverseBindMatrices": skin["inverseBindMatrices"]})
    js["nodes"].append({"name": "again", "mesh": 0, "skin": 1})
    js["scenes"][0]["nodes"].append(len(js["nodes"]) - 1)
    return d


ONE_BELOW = float(np.nextafter(np.float32(1.0), np.float32(0.0)))  # 0.99999994


def max_export(tmp_path, punctual_on_scene: bool = False):
    """The cylinder as a 3ds Max export writes it: the draft ``KHR_lights`` (an ambient light
    on the scene, a light on a node) beside ``KHR_lights_punctual`` (a point light on a node),
    and inverse bind matrices whose last row ends in 0.99999994 instead of 1."""
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=6, rings=3), src, embed=True)
    d = Doc(src)
    js = d.js
    js["extensionsUsed"] = ["KHR_lights_punctual", "KHR_lights"]
    js["extensions"] = {
        "KHR_lights_punctual": {"lights": [{"type": "point", "color": [1, 0.9, 0.8],
                                            "intensity": 20.0}]},
        "KHR_lights": {"lights": [{"type": "ambient", "color": [0.2, 0.2, 0.2]},
                                  {"type": "point", "color": [1, 1, 1]}]},
    }
    js["scenes"][0]["extensions"] = {"KHR_lights": {"light": 0}}
    if punctual_on_scene:  # not a place glTF allows it
        js["scenes"][0]["extensions"]["KHR_lights_punctual"] = {"light": 0}
    js["nodes"].append({"name": "Omni001", "translation": [1, 3, 2], "extensions": {
        "KHR_lights_punctual": {"light": 0}, "KHR_lights": {"light": 1}}})
    js["scenes"][0]["nodes"].append(len(js["nodes"]) - 1)
    skin = js["skins"][0]
    ibm = d.accessor(skin["inverseBindMatrices"]).copy()
    ibm[:, 15] = ONE_BELOW
    skin["inverseBindMatrices"] = d.add(ibm, "MAT4", 5126)
    return d.save(tmp_path / ("max_scene_punctual.gltf" if punctual_on_scene else "max.gltf"))
