"""The Khronos glTF-Validator's rules, applied to the glTF that ``convert`` would write.

``inspect`` lists these as its ``problems``, so that "problems: none" means the validator finds
no error in the output (and each problem is one it would report). :func:`written_problems`
builds the document the writer makes of a rig (the JSON and the float32 bytes, exactly as
written) and :func:`document_problems` checks that document, one readable line per rule broken,
the validator's issue code in brackets. The rules and thresholds are the validator's (version
2.0.0-dev.3.10, read from its source): unit length within 0.00769 for quaternions and 0.00674 for
normals and tangents, weight sums within 2e-7 per non-zero weight accumulated in float32, an
exact last row ``0 0 0 1`` for inverse bind matrices, and so on.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import Skin2GltfError
from ..rig import Rig
from ..words import count
from .gltf_json import json_entries
from .gltf_write import build_document

_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
QUATERNION_TOLERANCE = 0.00769
VECTOR_TOLERANCE = 0.00674
#: Extensions the validator knows, and the kinds of object each may stand on (UNEXPECTED_
#: EXTENSION_OBJECT elsewhere); the glTF reader keeps an extension only where it may stand.
KNOWN_PLACES = {
    "KHR_lights_punctual": {"root", "node"},
    "KHR_materials_variants": {"root", "primitive"},
    "KHR_texture_transform": {"textureInfo"},
    "EXT_texture_webp": {"texture"},
    "KHR_mesh_quantization": set(),
    "EXT_meshopt_compression": {"buffer", "bufferView"},
    "KHR_animation_pointer": {"animationChannelTarget"},
    **{f"KHR_materials_{n}": {"material"} for n in (
        "anisotropy", "clearcoat", "dispersion", "emissive_strength", "ior", "iridescence",
        "sheen", "specular", "transmission", "unlit", "volume")},
}
_KINDS = {"nodes": "node", "materials": "material", "textures": "texture", "images": "image",
          "meshes": "mesh", "skins": "skin", "animations": "animation", "samplers": "sampler",
          "cameras": "camera", "scenes": "scene", "accessors": "accessor",
          "bufferViews": "bufferView", "buffers": "buffer"}
_MAGIC = {"image/png": b"\x89PNG\r\n\x1a\n", "image/jpeg": b"\xff\xd8\xff"}


def written_problems(rig: Rig, max_influences: int = 4) -> list[str]:
    """The validator's errors in the glTF ``convert`` writes of ``rig`` (see the module).

    A skinned mesh without weights (an OBJ without ``sk`` lines, read for ``inspect``) is
    checked as ``convert`` writes it, with bone-heat weights, which sum to 1 by construction.
    When the writer refuses the rig, its message is the one problem.
    """
    meshes = [replace(m, joints=np.zeros((len(m.positions), 1), dtype=np.int64),
                      weights=np.ones((len(m.positions), 1)))
              if m.skin is not None and m.weights.shape[1] == 0 else m for m in rig.meshes]
    rig = replace(rig, meshes=meshes)
    try:
        doc, data = build_document(rig, max_influences=max_influences)
    except Skin2GltfError as e:
        refused = [f"convert refuses it: {e}"]
        if not rig.animations:
            return refused
        try:  # what else is wrong, where the clips are not what is refused
            doc, data = build_document(replace(rig, animations=[]),
                                       max_influences=max_influences)
        except Skin2GltfError:
            return refused
        return refused + document_problems(doc, data)
    return document_problems(doc, data)


def document_problems(doc: dict, data: bytes) -> list[str]:
    """The validator's errors in a glTF document: its JSON ``doc`` (buffer 0 being ``data``,
    every accessor on a tightly packed buffer view, as our writer makes them)."""
    check = _Checker(doc, data)
    check.extensions()
    check.lights()
    check.accessors()
    check.nodes()
    check.skins()
    check.meshes()
    check.animations()
    check.materials()
    check.cameras()
    check.images()
    return check.out


class _Checker:
    def __init__(self, doc: dict, data: bytes) -> None:
        self.doc, self.data = doc, data
        self.out: list[str] = []
        self._decoded: dict[int, np.ndarray] = {}

    def add(self, where: str, what: str, code: str) -> None:
        self.out.append(f"{where}: {what} [{code}]")

    def array(self, key: str) -> list:
        value = self.doc.get(key, [])
        return value if isinstance(value, list) else []

    def values(self, i: int) -> np.ndarray:
        """Accessor ``i`` as stored: (count, width) of its component type."""
        if i not in self._decoded:
            a = self.doc["accessors"][i]
            v = self.doc["bufferViews"][a["bufferView"]]
            w = _WIDTH[a["type"]]
            self._decoded[i] = np.frombuffer(
                self.data, dtype=_DTYPES[a["componentType"]], count=a["count"] * w,
                offset=v.get("byteOffset", 0) + a.get("byteOffset", 0)).reshape(-1, w)
        return self._decoded[i]

    def decoded(self, i: int) -> np.ndarray:
        """Accessor ``i`` as a viewer reads it (normalized integers divided out), float64."""
        a = self.doc["accessors"][i]
        raw = self.values(i)
        if a.get("normalized") and raw.dtype.kind in "iu":
            return np.maximum(raw.astype(np.float64) / np.iinfo(raw.dtype).max, -1.0)
        return raw.astype(np.float64)

    # ---- extensions -----------------------------------------------------------------------

    def extensions(self) -> None:
        used = set(self.array("extensionsUsed"))
        for name in self.array("extensionsRequired"):
            if name not in used:
                self.add("/extensionsRequired", f"{name} is required but not in "
                         "extensionsUsed", "UNUSED_EXTENSION_REQUIRED")
        undeclared: dict[str, list[str]] = {}
        misplaced: dict[str, list[str]] = {}
        stack: list[tuple[Any, str, str]] = [({"extensions": self.doc["extensions"]}, "", "root")
                                             ] if "extensions" in self.doc else []
        for key, items in self.doc.items():
            if key in _KINDS and isinstance(items, list):
                stack.extend((o, f"/{key}/{k}", _KINDS[key]) for k, o in enumerate(items))
        while stack:
            value, where, kind = stack.pop()
            if isinstance(value, list):
                stack.extend((v, f"{where}/{k}", "other") for k, v in enumerate(value))
                continue
            if not isinstance(value, dict):
                continue
            for key, v in value.items():
                if key == "extras":
                    continue
                if key == "extensions" and isinstance(v, dict):
                    for name, obj in v.items():
                        at = f"{where}/extensions/{name}"
                        if name not in used:
                            undeclared.setdefault(name, []).append(at)
                        places = KNOWN_PLACES.get(name)
                        if places is not None and kind not in places:
                            misplaced.setdefault(name, []).append(at)
                        stack.append((obj, at, "other"))
                    continue
                inner = "other"
                if key.endswith("Texture") and isinstance(v, dict):
                    inner = "textureInfo"
                elif key == "primitives":
                    stack.extend((p, f"{where}/primitives/{k}", "primitive")
                                 for k, p in enumerate(v if isinstance(v, list) else []))
                    continue
                elif key == "channels" and isinstance(v, list):
                    for k, ch in enumerate(v):
                        if isinstance(ch, dict):
                            stack.append((ch.get("target"), f"{where}/channels/{k}/target",
                                          "animationChannelTarget"))
                    continue
                stack.append((v, f"{where}/{key}", inner))
        for name, places in sorted(undeclared.items()):
            self.add(_first(places), f"extension {name} is used but not declared in "
                     f"extensionsUsed{_more(places)}", "UNDECLARED_EXTENSION")
        for name, places in sorted(misplaced.items()):
            self.add(_first(places), f"extension {name} is not allowed here{_more(places)}",
                     "UNEXPECTED_EXTENSION_OBJECT")

    def lights(self) -> None:
        lights = self.doc.get("extensions", {}).get("KHR_lights_punctual", {}).get("lights", [])
        for k, light in enumerate(lights if isinstance(lights, list) else []):
            spot = light.get("spot") if isinstance(light, dict) else None
            if isinstance(spot, dict):
                inner = float(spot.get("innerConeAngle", 0.0))
                outer = float(spot.get("outerConeAngle", math.pi / 4))
                if outer <= inner:
                    self.add(f"/extensions/KHR_lights_punctual/lights/{k}/spot", "the outer cone "
                             f"angle {outer:g} is not greater than the inner {inner:g}",
                             "KHR_LIGHTS_PUNCTUAL_LIGHT_SPOT_ANGLES")
        for i, node in enumerate(self.array("nodes")):
            ref = node.get("extensions", {}).get("KHR_lights_punctual", {}).get("light")
            if isinstance(ref, int) and not 0 <= ref < len(lights):
                self.add(f"/nodes/{i}/extensions/KHR_lights_punctual/light", f"light {ref} "
                         "does not exist", "UNRESOLVED_REFERENCE")

    # ---- accessors ------------------------------------------------------------------------

    def accessors(self) -> None:
        for i, a in enumerate(self.array("accessors")):
            raw = self.values(i)
            if raw.dtype.kind == "f" and not np.all(np.isfinite(raw)):
                self.add(f"/accessors/{i}", "holds NaN or infinity", "ACCESSOR_INVALID_FLOAT")
                continue
            for key, code, pick in (("min", "ACCESSOR_MIN_MISMATCH", np.min),
                                    ("max", "ACCESSOR_MAX_MISMATCH", np.max)):
                if key in a and raw.size:
                    actual = pick(self.decoded(i) if a.get("normalized") else raw, axis=0)
                    if [float(x) for x in a[key]] != [float(x) for x in actual]:
                        self.add(f"/accessors/{i}/{key}", f"{a[key]} is not the data's "
                                 f"{'least' if key == 'min' else 'greatest'} "
                                 f"{actual.tolist()}", code)

    # ---- nodes and skins ------------------------------------------------------------------

    def parents(self) -> list[int]:
        parent = [-1] * len(self.array("nodes"))
        for i, n in enumerate(self.array("nodes")):
            for c in n.get("children", []):
                parent[c] = i
        return parent

    def nodes(self) -> None:
        for i, n in enumerate(self.array("nodes")):
            r = n.get("rotation")
            if r is not None and any(not -1.0 <= c <= 1.0 for c in r):
                self.add(f"/nodes/{i}/rotation", "a component is outside -1 to 1",
                         "VALUE_NOT_IN_RANGE")
            elif r is not None:  # (the validator checks the length of those in range only)
                length = math.sqrt(sum(float(np.float32(c)) ** 2 for c in r))
                if abs(1.0 - length) > QUATERNION_TOLERANCE:
                    self.add(f"/nodes/{i}/rotation", f"is not unit length (|q| = {length:.6g})",
                             "ROTATION_NON_UNIT")
            w = n.get("weights")
            if w is not None and "mesh" in n:
                targets = self.target_count(n["mesh"])
                if targets is not None and len(w) != targets:
                    self.add(f"/nodes/{i}/weights", f"{len(w)} weights for {targets} morph "
                             "targets", "NODE_WEIGHTS_INVALID")

    def skins(self) -> None:
        parent = self.parents()
        root = _roots(parent)
        for s, skin in enumerate(self.array("skins")):
            sp = f"/skins/{s}"
            joints = skin["joints"]
            if len({root[j] for j in joints}) > 1:
                self.add(f"{sp}/joints", "the joints are in several trees", "SKIN_NO_COMMON_ROOT")
            elif "skeleton" in skin and not _all_under(parent, skin["skeleton"], joints):
                self.add(f"{sp}/skeleton", f"node {skin['skeleton']} is not an ancestor of "
                         "every joint", "SKIN_SKELETON_INVALID")
            if "inverseBindMatrices" not in skin:
                continue
            i = skin["inverseBindMatrices"]
            m = self.values(i)
            if m.shape[0] < len(joints):
                self.add(f"{sp}/inverseBindMatrices", f"{m.shape[0]} matrices for "
                         f"{len(joints)} joints", "INVALID_IBM_ACCESSOR_COUNT")
            bad = np.any(m[:, [3, 7, 11, 15]] != np.array([0, 0, 0, 1], m.dtype), axis=1)
            if np.any(bad):
                n = count(int(bad.sum()), "inverse bind matrix", "inverse bind matrices")
                k = int(np.flatnonzero(bad)[0])
                row = ", ".join(f"{x:.9g}" for x in m[k, [3, 7, 11, 15]].tolist())
                self.add(f"/accessors/{i}", f"skin {s}: {n} whose last row is not exactly "
                         f"0 0 0 1 in float32 (matrix {k}: {row})", "ACCESSOR_INVALID_IBM")

    # ---- meshes ---------------------------------------------------------------------------

    def target_count(self, mesh: int) -> int | None:
        prims = self.array("meshes")[mesh].get("primitives", [])
        return len(prims[0].get("targets", [])) if prims else None

    def meshes(self) -> None:
        skin_of: dict[int, int] = {}
        for n in self.array("nodes"):
            if "mesh" in n and "skin" in n:
                skin_of[n["mesh"]] = n["skin"]
        materials = self.array("materials")
        for mi, mesh in enumerate(self.array("meshes")):
            mp = f"/meshes/{mi}"
            counts = {len(p.get("targets", [])) for p in mesh["primitives"]}
            if len(counts) > 1:
                self.add(f"{mp}/primitives", "primitives have different numbers of morph "
                         "targets", "MESH_PRIMITIVES_UNEQUAL_TARGETS_COUNT")
            if "weights" in mesh and counts and len(mesh["weights"]) != max(counts):
                self.add(f"{mp}/weights", f"{len(mesh['weights'])} weights for "
                         f"{max(counts)} morph targets", "MESH_INVALID_WEIGHTS_COUNT")
            skin = self.array("skins")[skin_of[mi]] if mi in skin_of else None
            for pi, prim in enumerate(mesh["primitives"]):
                self.primitive(f"{mp}/primitives/{pi}", prim, skin, materials)

    def primitive(self, pp: str, prim: dict, skin: dict | None, materials: list) -> None:
        attrs = prim["attributes"]
        sizes = {self.doc["accessors"][i]["count"] for i in attrs.values()}
        if len(sizes) > 1:
            self.add(f"{pp}/attributes", "attributes hold different numbers of vertices",
                     "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT")
            return
        for key, code, tol in (("NORMAL", "ACCESSOR_VECTOR3_NON_UNIT", VECTOR_TOLERANCE),
                               ("TANGENT", "ACCESSOR_VECTOR3_NON_UNIT", VECTOR_TOLERANCE)):
            if key in attrs:
                v = self.decoded(attrs[key])
                length = np.sqrt((v[:, :3] ** 2).sum(axis=1))
                off = np.abs(length - 1.0) > tol
                if np.any(off):
                    self.add(f"{pp}/attributes/{key}", f"{count(int(off.sum()), 'vector')} not "
                             f"of unit length (|v| from {length.min():.6g} to "
                             f"{length.max():.6g})", code)
                if key == "TANGENT" and np.any(np.abs(v[:, 3]) != 1.0):
                    self.add(f"{pp}/attributes/TANGENT", "a w that is not 1 or -1",
                             "ACCESSOR_INVALID_SIGN")
        color = attrs.get("COLOR_0")
        if color is not None and self.doc["accessors"][color]["componentType"] == 5126:
            c = self.values(attrs["COLOR_0"])
            if np.any((c < 0.0) | (c > 1.0)):
                self.add(f"{pp}/attributes/COLOR_0", "a colour outside 0 to 1",
                         "ACCESSOR_NON_CLAMPED")
        self.weights(pp, attrs, skin)
        material = prim.get("material")
        if material is not None and material < len(materials):
            for tex in _texture_infos(materials[material]):
                n = tex.get("texCoord", 0)
                if f"TEXCOORD_{n}" not in attrs:
                    self.add(f"{pp}", f"material {material} samples a texture with TEXCOORD_{n}"
                             ", which the primitive lacks", "MESH_PRIMITIVE_TOO_FEW_TEXCOORDS")
                    break

    def weights(self, pp: str, attrs: dict, skin: dict | None) -> None:
        sets = sorted(int(k[8:]) for k in attrs if k.startswith("WEIGHTS_"))
        if not sets:
            return
        joints = [self.values(attrs[f"JOINTS_{k}"]).astype(np.int64) for k in sets
                  if f"JOINTS_{k}" in attrs]
        weights = [self.decoded(attrs[f"WEIGHTS_{k}"]).astype(np.float32) for k in sets]
        if len(joints) != len(weights):
            return
        j = np.concatenate(joints, axis=1)
        w = np.concatenate(weights, axis=1)
        if skin is not None:
            oob = j > len(skin["joints"]) - 1
            if np.any(oob):
                n = count(int(oob.any(axis=1).sum()), "vertex")
                self.add(f"{pp}/attributes/JOINTS_0", f"{n} naming a joint past the skin's "
                         f"{len(skin['joints'])}", "ACCESSOR_JOINTS_INDEX_OOB")
        if np.any(w < 0.0):
            n = count(int((w < 0).any(axis=1).sum()), "vertex")
            self.add(f"{pp}/attributes/WEIGHTS_0", f"{n} with a negative weight",
                     "ACCESSOR_WEIGHTS_NEGATIVE")
        # The validator reads a vertex's slots component by component across the sets; a
        # non-zero weight on a joint already seen is a duplicate and not summed; the sum of the
        # positive ones is taken in float32 and may be 2e-7 off 1 for each weight summed.
        order = [4 * s + c for c in range(4) for s in range(len(sets))]
        total = np.zeros(w.shape[0], dtype=np.float32)
        summed = np.zeros(w.shape[0])
        dup = np.zeros(w.shape[0], dtype=bool)
        for n, k in enumerate(order):
            live = w[:, k] != 0.0
            seen = np.zeros(w.shape[0], dtype=bool)
            for e in order[:n]:
                seen |= (w[:, e] != 0.0) & (j[:, e] == j[:, k])
            twice = live & seen
            dup |= twice
            add = (w[:, k] > 0.0) & ~twice
            total = np.where(add, (total + w[:, k]).astype(np.float32), total)
            summed += add
        if np.any(dup):
            self.add(f"{pp}/attributes/JOINTS_0", f"{count(int(dup.sum()), 'vertex')} naming "
                     "the same joint twice", "ACCESSOR_JOINTS_INDEX_DUPLICATE")
        off = np.abs(total.astype(np.float64) - 1.0) > 2e-7 * summed
        if np.any(off):
            k = int(np.flatnonzero(off)[0])
            self.add(f"{pp}/attributes/WEIGHTS_0", f"{count(int(off.sum()), 'vertex')} with "
                     f"weights not summing to 1 (vertex {k}: {float(total[k]):.9g})",
                     "ACCESSOR_WEIGHTS_NON_NORMALIZED")

    # ---- animations -----------------------------------------------------------------------

    def animations(self) -> None:
        nodes = self.array("nodes")
        for ai, anim in enumerate(self.array("animations")):
            ap = f"/animations/{ai}"
            for ci, ch in enumerate(anim["channels"]):
                s = anim["samplers"][ch["sampler"]]
                target = ch["target"]
                where = f"{ap}/samplers/{ch['sampler']}"
                acc = self.doc["accessors"][s["input"]]
                if "min" not in acc or "max" not in acc:
                    self.add(f"{where}/input", "has no min and max",
                             "ANIMATION_SAMPLER_INPUT_ACCESSOR_WITHOUT_BOUNDS")
                t = self.values(s["input"]).reshape(-1)
                if s.get("interpolation") == "CUBICSPLINE" and t.size < 2:
                    self.add(f"{where}/input", "a CUBICSPLINE sampler needs 2 keys or more",
                             "ANIMATION_SAMPLER_INPUT_ACCESSOR_TOO_FEW_ELEMENTS")
                if t.size and t[0] < 0:
                    self.add(f"{where}/input", f"a negative key time {float(t[0]):.6g}",
                             "ACCESSOR_ANIMATION_INPUT_NEGATIVE")
                if np.any(np.diff(t) <= 0):
                    self.add(f"{where}/input", "key times not strictly increasing",
                             "ACCESSOR_ANIMATION_INPUT_NON_INCREASING")
                path = target.get("path")
                if path == "rotation":
                    q = self.decoded(s["output"])
                    if s.get("interpolation") == "CUBICSPLINE":
                        q = q[1::3]
                    length = np.sqrt((q.astype(np.float32).astype(np.float64) ** 2).sum(axis=1))
                    off = np.abs(length - 1.0) > QUATERNION_TOLERANCE
                    if np.any(off):
                        self.add(f"{where}/output", f"{count(int(off.sum()), 'rotation key')} "
                                 f"not of unit length (|q| from {length.min():.6g} to "
                                 f"{length.max():.6g})",
                                 "ACCESSOR_ANIMATION_SAMPLER_OUTPUT_NON_NORMALIZED_QUATERNION")
                elif path == "weights":
                    node = nodes[target["node"]]
                    if "mesh" not in node or not self.target_count(node["mesh"]):
                        self.add(f"{ap}/channels/{ci}/target", "animates weights of a node "
                                 "without morph targets",
                                 "ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS")

    # ---- cameras and images ---------------------------------------------------------------

    def materials(self) -> None:
        """The ranges the schema gives the core material factors."""
        for k, mat in enumerate(self.array("materials")):
            pbr = mat.get("pbrMetallicRoughness", {})
            values = [(f"/materials/{k}/pbrMetallicRoughness/{key}", pbr[key])
                      for key in ("baseColorFactor", "metallicFactor", "roughnessFactor")
                      if key in pbr]
            values += [(f"/materials/{k}/{key}", mat[key]) for key in ("emissiveFactor",)
                       if key in mat]
            for key in ("normalTexture", "occlusionTexture"):
                info = mat.get(key, {})
                field = "scale" if key == "normalTexture" else "strength"
                if key == "occlusionTexture" and field in info:
                    values.append((f"/materials/{k}/{key}/{field}", info[field]))
            for where, value in values:
                numbers = value if isinstance(value, list) else [value]
                if any(not 0.0 <= float(x) <= 1.0 for x in numbers):
                    self.add(where, f"{value} is outside 0 to 1", "VALUE_NOT_IN_RANGE")
            if "alphaCutoff" in mat and float(mat["alphaCutoff"]) < 0.0:
                self.add(f"/materials/{k}/alphaCutoff", "is negative", "VALUE_NOT_IN_RANGE")

    def cameras(self) -> None:
        for k, cam in enumerate(self.array("cameras")):
            p = cam.get("perspective")
            o = cam.get("orthographic")
            if isinstance(p, dict):
                for key in ("yfov", "znear", "aspectRatio", "zfar"):
                    if key in p and not float(p[key]) > 0.0:
                        self.add(f"/cameras/{k}/perspective/{key}", f"{p[key]} is not "
                                 "positive", "VALUE_NOT_IN_RANGE")
            if isinstance(o, dict):
                for key, low in (("znear", 0.0), ("zfar", None)):
                    if key in o and (float(o[key]) < 0.0 if low is not None
                                     else not float(o[key]) > 0.0):
                        self.add(f"/cameras/{k}/orthographic/{key}", f"{o[key]} is out of "
                                 "range", "VALUE_NOT_IN_RANGE")
            for proj in (p, o):
                if isinstance(proj, dict) and "zfar" in proj and "znear" in proj and (
                        proj["zfar"] <= proj["znear"]):
                    self.add(f"/cameras/{k}", "zfar is not greater than znear",
                             "CAMERA_ZFAR_LEQUAL_ZNEAR")
            if isinstance(o, dict) and (o.get("xmag") == 0 or o.get("ymag") == 0):
                self.add(f"/cameras/{k}/orthographic", "xmag or ymag is zero",
                         "CAMERA_XMAG_YMAG_ZERO")

    def images(self) -> None:
        used = set(self.array("extensionsUsed"))
        images = self.array("images")
        for k, tex in enumerate(self.array("textures")):
            src = tex.get("source")
            if isinstance(src, int) and src < len(images) and images[src].get("mimeType") not in (
                    "image/png", "image/jpeg"):
                self.add(f"/textures/{k}/source", f"image {src} is "
                         f"{images[src].get('mimeType')}, which a texture's source may not be "
                         "(an extension's source may)", "TEXTURE_INVALID_IMAGE_MIME_TYPE")
        for k, img in enumerate(images):
            mime = img.get("mimeType")
            if "bufferView" not in img:
                continue
            v = self.doc["bufferViews"][img["bufferView"]]
            head = self.data[v.get("byteOffset", 0):v.get("byteOffset", 0) + 16]
            found = next((m for m, magic in _MAGIC.items() if head.startswith(magic)), None)
            if found is None and head[:4] == b"RIFF" and head[8:12] == b"WEBP":
                found = "image/webp"
            if found is not None and found != mime:
                self.add(f"/images/{k}", f"is {found} but declared {mime}",
                         "IMAGE_MIME_TYPE_INVALID")
            elif found == "image/webp" and "EXT_texture_webp" not in used:
                self.add(f"/images/{k}/mimeType", "image/webp needs EXT_texture_webp in "
                         "extensionsUsed", "IMAGE_NON_ENABLED_MIME_TYPE")


def _texture_infos(material: Any) -> list[dict]:
    """Every texture reference (``*Texture`` objects with an ``index``) below a material."""
    return [item for key, item in json_entries(material)
            if key.endswith("Texture") and isinstance(item, dict) and "index" in item]


def _first(places: list[str]) -> str:
    return sorted(places)[0]


def _more(places: list[str]) -> str:
    return f" (and {count(len(places) - 1, 'other place')})" if len(places) > 1 else ""


def _roots(parent: list[int]) -> list[int]:
    """The root of every node's tree, in time linear in the number of nodes (each walk up
    stops at a node whose root is known, and the nodes it passed learn theirs)."""
    root = [-1] * len(parent)
    for j in range(len(parent)):
        path, k = [], j
        while root[k] < 0 and parent[k] >= 0:
            path.append(k)
            k = parent[k]
        r = root[k] if root[k] >= 0 else k
        root[k] = r
        for p in path:
            root[p] = r
    return root


def _all_under(parent: list[int], top: int, joints: list[int]) -> bool:
    """Whether every joint is ``top`` or a descendant of it (one walk down from ``top``)."""
    if not 0 <= top < len(parent):
        return False
    children: list[list[int]] = [[] for _ in parent]
    for c, p in enumerate(parent):
        if p >= 0:
            children[p].append(c)
    under, stack = {top}, [top]
    while stack:
        for c in children[stack.pop()]:
            if c not in under:
                under.add(c)
                stack.append(c)
    return all(j in under for j in joints)
