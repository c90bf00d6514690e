"""Compressed glTF files (``convert --compress``) read back without skin2gltf: every
``EXT_meshopt_compression`` view decoded by meshoptimizer's own decoder (the ``meshopt``
package) or by the one three.js ships, and a skinned pose evaluated from the decoded file by
the glTF 2.0 and ``KHR_mesh_quantization`` rules, vectorised, in float64."""

from __future__ import annotations

import base64
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from helpers.gltf_files import gltf_json
from helpers.oracles import _run_script
from helpers.spec_eval import COMPONENTS, DTYPES, NORM, quat_matrix

MESHOPT = "EXT_meshopt_compression"


def load_file(path: Path) -> tuple[dict, list[bytes]]:
    """JSON and buffers of a .glb or .gltf (data URI or file beside it); a buffer without a
    ``uri`` other than a GLB's first (the meshopt fallback) is empty."""
    doc, bin_chunk = gltf_json(path)
    buffers = []
    for i, b in enumerate(doc.get("buffers", [])):
        uri = b.get("uri")
        if uri is None:
            buffers.append(bin_chunk if i == 0 and bin_chunk is not None else b"")
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append((path.parent / uri).read_bytes())
    return doc, buffers


def compressed_views(doc: dict) -> list[tuple[int, dict]]:
    """(view index, its EXT_meshopt_compression object) for every compressed view."""
    return [(i, v["extensions"][MESHOPT]) for i, v in enumerate(doc.get("bufferViews", []))
            if MESHOPT in v.get("extensions", {})]


def _source(buffers: list[bytes], ext: dict) -> bytes:
    return buffers[ext["buffer"]][ext["byteOffset"]:ext["byteOffset"] + ext["byteLength"]]


def decode_views(doc: dict, buffers: list[bytes]) -> dict[int, bytes]:
    """Every compressed view's bytes, decoded by ``meshopt.decode_gltf_buffer``."""
    import meshopt

    out = {}
    for i, ext in compressed_views(doc):
        raw = meshopt.decode_gltf_buffer(_source(buffers, ext), ext["count"], ext["byteStride"],
                                         ext["mode"], ext.get("filter", "NONE"))
        out[i] = np.ascontiguousarray(raw).tobytes()
    return out


def decode_views_three(doc: dict, buffers: list[bytes]) -> dict[int, bytes]:
    """Every compressed view's bytes, decoded by three.js's meshopt_decoder (node)."""
    views = compressed_views(doc)
    jobs = [{"data": base64.b64encode(_source(buffers, e)).decode(), "count": e["count"],
             "stride": e["byteStride"], "mode": e["mode"], "filter": e.get("filter", "NONE")}
            for _, e in views]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "jobs.json"
        path.write_text(json.dumps(jobs))
        decoded = json.loads(_run_script("meshopt_decode.mjs", [str(path)]))
    return {i: base64.b64decode(d) for (i, _), d in zip(views, decoded, strict=True)}


def decoded_file(path: Path) -> tuple[dict, list[bytes]]:
    """The file's JSON and buffers with every compressed view's data decoded into its
    fallback buffer, at the view's own offset (what a loader with the extension reads)."""
    doc, buffers = load_file(path)
    filled = {i: bytearray(b["byteLength"]) for i, b in enumerate(doc["buffers"])
              if MESHOPT in b.get("extensions", {})}
    for i, data in decode_views(doc, buffers).items():
        v = doc["bufferViews"][i]
        assert len(data) == v["byteLength"], f"view {i}: decoded {len(data)} bytes"
        filled[v["buffer"]][v["byteOffset"]:v["byteOffset"] + len(data)] = data
    for i, data in filled.items():
        buffers[i] = bytes(data)
    return doc, buffers


def raw_accessor(doc: dict, buffers: list[bytes], index: int) -> np.ndarray:
    """Accessor ``index`` as stored: (count, components) of its component type."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    n = COMPONENTS[acc["type"]]
    dt = np.dtype(DTYPES[acc["componentType"]])
    stride = view.get("byteStride", n * dt.itemsize)
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    data = np.frombuffer(buffers[view["buffer"]], np.uint8)
    rows = np.lib.stride_tricks.as_strided(data[start:], (acc["count"], n * dt.itemsize),
                                           (stride, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(acc["count"], n)


def accessor(doc: dict, buffers: list[bytes], index: int) -> np.ndarray:
    """Accessor ``index`` as float64 values: normalized integers as the glTF 2.0 specification
    decodes them, ``max(c / (2**(b-1) - 1), -1)`` signed and ``c / (2**b - 1)`` unsigned."""
    acc = doc["accessors"][index]
    out = raw_accessor(doc, buffers, index).astype(np.float64)
    if acc.get("normalized"):
        out = np.maximum(out / NORM[acc["componentType"]], -1.0)
    return out


def _sample(doc, buffers, sampler: dict, path: str, t: float) -> np.ndarray:
    keys = accessor(doc, buffers, sampler["input"])[:, 0]
    vals = accessor(doc, buffers, sampler["output"]).reshape(len(keys), -1)
    k = int(np.clip(np.searchsorted(keys, t, side="right") - 1, 0, len(keys) - 1))
    if t >= keys[-1] or len(keys) == 1 or sampler.get("interpolation") == "STEP":
        return vals[k] if t > keys[0] else vals[0]
    u = (t - keys[k]) / (keys[k + 1] - keys[k])
    a, b = vals[k], vals[k + 1]
    if path != "rotation":
        return (1 - u) * a + u * b
    d = float(a @ b)
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        q = (1 - u) * a + u * b
        return q / np.linalg.norm(q)
    th = np.arccos(min(d, 1.0))
    return (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)


def posed(doc: dict, buffers: list[bytes], anim: int | None, t: float
          ) -> dict[tuple[int, int], np.ndarray]:
    """World positions per (node, primitive) at time ``t`` of animation ``anim`` (None: rest),
    by the glTF rules: morph targets, then skinning with the file's own inverse bind matrices
    (a skinned mesh node's transform ignored) or the node's world matrix."""
    nodes = doc["nodes"]
    trs = [{"translation": np.array(n.get("translation", [0.0, 0, 0])),
            "rotation": np.array(n.get("rotation", [0.0, 0, 0, 1])),
            "scale": np.array(n.get("scale", [1.0, 1, 1])), "weights": n.get("weights")}
           for n in nodes]
    if anim is not None:
        a = doc["animations"][anim]
        for ch in a["channels"]:
            tgt = ch["target"]
            trs[tgt["node"]][tgt["path"]] = _sample(doc, buffers, a["samplers"][ch["sampler"]],
                                                    tgt["path"], t)
    world: dict[int, np.ndarray] = {}

    def walk(i: int, parent: np.ndarray) -> None:
        m = np.eye(4)
        if "matrix" in nodes[i]:
            m = np.array(nodes[i]["matrix"], np.float64).reshape(4, 4).T
        else:
            m[:3, :3] = quat_matrix(trs[i]["rotation"]) * trs[i]["scale"]
            m[:3, 3] = trs[i]["translation"]
        world[i] = parent @ m
        for c in nodes[i].get("children", []):
            walk(c, world[i])

    for root in doc["scenes"][doc.get("scene", 0)]["nodes"]:
        walk(root, np.eye(4))
    out = {}
    for i, nd in enumerate(nodes):
        if "mesh" in nd and i in world:
            out.update(_mesh_positions(doc, buffers, i, nd, trs[i]["weights"], world))
    return out


def _mesh_positions(doc, buffers, i: int, nd: dict, weights, world) -> dict:
    mesh = doc["meshes"][nd["mesh"]]
    out = {}
    for p, prim in enumerate(mesh["primitives"]):
        v = accessor(doc, buffers, prim["attributes"]["POSITION"])
        w = weights if weights is not None else mesh.get("weights", [0.0] * len(
            prim.get("targets", [])))
        for wk, target in zip(w, prim.get("targets", []), strict=True):
            v = v + wk * accessor(doc, buffers, target["POSITION"])
        vh = np.c_[v, np.ones(len(v))]
        if "skin" not in nd:
            out[(i, p)] = (vh @ world[i].T)[:, :3]
            continue
        skin = doc["skins"][nd["skin"]]
        ibm = accessor(doc, buffers, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
        mats = np.stack([world[j] @ ibm[k].T for k, j in enumerate(skin["joints"])])
        joints = raw_accessor(doc, buffers, prim["attributes"]["JOINTS_0"]).astype(int)
        jw = accessor(doc, buffers, prim["attributes"]["WEIGHTS_0"])
        m = np.einsum("vk,vkij->vij", jw, mats[joints])
        out[(i, p)] = np.einsum("vij,vj->vi", m, vh)[:, :3]
    return out


def clip_times(doc: dict, buffers: list[bytes], anim: int) -> np.ndarray:
    """Every key time of the animation and the midpoints between them."""
    a = doc["animations"][anim]
    keys = np.unique(np.concatenate([accessor(doc, buffers, s["input"])[:, 0]
                                     for s in a["samplers"]]))
    return np.sort(np.concatenate([keys, (keys[1:] + keys[:-1]) / 2]))


def summary(doc: dict) -> dict[str, Any]:
    """What must survive compression: names and counts of meshes, materials, textures,
    images, clips, skins, morph targets and texture coordinate sets."""
    prims = [p for m in doc.get("meshes", []) for p in m["primitives"]]
    return {
        "meshes": [m.get("name") for m in doc.get("meshes", [])],
        "materials": [m.get("name") for m in doc.get("materials", [])],
        "textures": len(doc.get("textures", [])),
        "images": [i.get("name") for i in doc.get("images", [])],
        "clips": [a.get("name") for a in doc.get("animations", [])],
        "skins": [len(s["joints"]) for s in doc.get("skins", [])],
        "morphs": [len(p.get("targets", [])) for p in prims],
        "uv sets": [sorted(k for k in p["attributes"] if k.startswith("TEXCOORD")) for p in prims],
        "named nodes": sorted(n["name"] for n in doc.get("nodes", []) if "name" in n),
    }
