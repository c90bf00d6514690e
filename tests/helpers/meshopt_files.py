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
from helpers.spec_eval import accessor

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
