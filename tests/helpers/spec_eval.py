"""A minimal glTF evaluator written from the glTF 2.0 specification, not from skin2gltf: the
reference that the three.js and Babylon.js replays are checked against (test_oracles.py), and
that other tests compare a replay with."""

from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from pathlib import Path
from typing import Any

import numpy as np

from helpers.oracles import replay

COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}


NORM = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


def load_gltf(path: Path) -> tuple[dict[str, Any], list[bytes]]:
    """JSON and buffer bytes of a .gltf (data URIs / external files) or .glb."""
    raw = path.read_bytes()
    bin_chunk = None
    if raw[:4] == b"glTF":
        offset, doc = 12, None
        while offset < len(raw):
            length, kind = struct.unpack_from("<II", raw, offset)
            chunk = raw[offset + 8 : offset + 8 + length]
            if kind == 0x4E4F534A:
                doc = json.loads(chunk)
            elif kind == 0x004E4942:
                bin_chunk = chunk
            offset += 8 + length
        assert doc is not None
    else:
        doc = json.loads(raw)
    buffers = []
    for i, b in enumerate(doc.get("buffers", [])):
        uri = b.get("uri")
        if uri is None:
            assert i == 0 and bin_chunk is not None
            buffers.append(bin_chunk)
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append((path.parent / urllib.parse.unquote(uri)).read_bytes())
    return doc, buffers


def raw_accessor(doc: dict[str, Any], buffers: list[bytes], index: int) -> np.ndarray:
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


def accessor(doc: dict[str, Any], buffers: list[bytes], index: int) -> np.ndarray:
    """Accessor ``index`` as float64, shape (count, components) (no sparse support needed):
    normalized integers as the glTF 2.0 specification decodes them, ``max(c / (2**(b-1) - 1),
    -1)`` signed and ``c / (2**b - 1)`` unsigned."""
    acc = doc["accessors"][index]
    out = raw_accessor(doc, buffers, index).astype(np.float64)
    if acc.get("normalized"):
        out = np.maximum(out / NORM[acc["componentType"]], -1.0)
    return out


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of (x, y, z, w), used as given (unnormalised), like three's compose()."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    """Shortest-path spherical interpolation (glTF spec's LINEAR for rotations).

    Like three's Quaternion.slerpFlat, equal keys are returned as stored (not normalised), and
    nearly equal ones are lerped and normalised.
    """
    if np.array_equal(a, b):
        return a
    d = float(a @ b)
    if d < 0:
        b, d = -b, -d
    if d >= 0.9995:
        q = (1 - u) * a + u * b
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)


def sample(doc, buffers, sampler: dict[str, Any], path: str, t: float) -> np.ndarray:
    keys = accessor(doc, buffers, sampler["input"])[:, 0]
    vals = accessor(doc, buffers, sampler["output"]).reshape(len(keys), -1)
    interp = sampler.get("interpolation", "LINEAR")
    assert interp in ("LINEAR", "STEP")
    if t <= keys[0]:
        return vals[0]
    if t >= keys[-1]:
        return vals[-1]
    k = int(np.searchsorted(keys, t, side="right")) - 1
    if interp == "STEP":
        return vals[k]
    u = (t - keys[k]) / (keys[k + 1] - keys[k])
    if path == "rotation":
        return slerp(vals[k], vals[k + 1], u)
    return (1 - u) * vals[k] + u * vals[k + 1]


def reference_positions(path: Path, t: float, anim: int | None = 0) -> dict[tuple, np.ndarray]:
    """World vertex positions per (node, primitive) at time ``t`` by the glTF 2.0 rules."""
    doc, buffers = load_gltf(path)
    return posed_positions(doc, buffers, t, anim)


def posed_positions(doc: dict[str, Any], buffers: list[bytes], t: float,
                    anim: int | None = 0) -> dict[tuple, np.ndarray]:
    """World vertex positions per (node, primitive) of the parsed file at time ``t`` of
    animation ``anim`` (None: rest) by the glTF 2.0 rules: morph targets (the node's weights,
    else the mesh's), then skinning with the file's inverse bind matrices (a skinned mesh
    node's transform ignored) or the node's world matrix."""
    nodes = doc["nodes"]
    trs = {}
    for i, nd in enumerate(nodes):
        trs[i] = {
            "translation": np.array(nd.get("translation", [0.0, 0.0, 0.0])),
            "rotation": np.array(nd.get("rotation", [0.0, 0.0, 0.0, 1.0])),
            "scale": np.array(nd.get("scale", [1.0, 1.0, 1.0])),
            "weights": nd.get("weights"),
        }
    if anim is not None and doc.get("animations"):
        a = doc["animations"][anim]
        for ch in a["channels"]:
            tgt = ch["target"]
            trs[tgt["node"]][tgt["path"]] = sample(
                doc, buffers, a["samplers"][ch["sampler"]], tgt["path"], t
            )

    def local(i: int) -> np.ndarray:
        if "matrix" in nodes[i]:
            return np.array(nodes[i]["matrix"], dtype=np.float64).reshape(4, 4).T
        m = np.eye(4)
        m[:3, :3] = quat_matrix(trs[i]["rotation"]) * trs[i]["scale"]
        m[:3, 3] = trs[i]["translation"]
        return m

    world: dict[int, np.ndarray] = {}

    def walk(i: int, parent: np.ndarray) -> None:
        world[i] = parent @ local(i)
        for c in nodes[i].get("children", []):
            walk(c, world[i])

    for root in doc["scenes"][doc.get("scene", 0)]["nodes"]:
        walk(root, np.eye(4))

    out = {}
    for i in world:
        nd = nodes[i]
        if "mesh" not in nd:
            continue
        mesh = doc["meshes"][nd["mesh"]]
        for p, prim in enumerate(mesh["primitives"]):
            v = accessor(doc, buffers, prim["attributes"]["POSITION"])
            weights = trs[i]["weights"]
            if weights is None:
                weights = mesh.get("weights", [0.0] * len(prim.get("targets", [])))
            for w, target in zip(weights, prim.get("targets", []), strict=True):
                v = v + w * accessor(doc, buffers, target["POSITION"])
            vh = np.c_[v, np.ones(len(v))]
            if "skin" in nd:
                skin = doc["skins"][nd["skin"]]
                ibm = accessor(doc, buffers, skin["inverseBindMatrices"]).reshape(-1, 4, 4)
                joint_mats = np.stack([world[j] @ ibm[k].T for k, j in enumerate(skin["joints"])])
                jidx = accessor(doc, buffers, prim["attributes"]["JOINTS_0"]).astype(int)
                jw = accessor(doc, buffers, prim["attributes"]["WEIGHTS_0"])
                # used as stored, like three and the GPU (float32 sums may miss 1 by ~3e-8)
                skin_m = np.einsum("vk,vkij->vij", jw, joint_mats[jidx])
                out[(i, p)] = np.einsum("vij,vj->vi", skin_m, vh)[:, :3]
            else:
                out[(i, p)] = (vh @ world[i].T)[:, :3]
    return out


def assert_matches_reference(path: Path, times: list[float], atol: float,
                             engine: str = "three") -> dict[str, Any]:
    rep = replay(path, times, engine=engine)
    assert rep["meshes"], "three found no mesh"
    for ti, t in enumerate(times):
        ref = reference_positions(path, t)
        assert {(m["node"], m["primitive"]) for m in rep["meshes"]} == set(ref)
        for m in rep["meshes"]:
            got = m["positions"][ti]
            want = ref[(m["node"], m["primitive"])]
            err = np.abs(got - want).max()
            assert err <= atol, f"{path.name} t={t} node {m['node']}: max |three - ref| = {err}"
    return rep
