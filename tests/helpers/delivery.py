"""How far a delivery file (gltfpack's, or ``convert --compress``'s) plays from its input, as
three.js (or Babylon.js) plays both: the measurement of the delivery bench and tests.

Neither file is read by skin2gltf here: both are played by ``tests/js/replay.mjs`` (three.js's
GLTFLoader with its meshopt decoder; ``KHR_mesh_quantization`` is native) or
``replay_babylon.mjs``, and only the world positions of the vertices are compared.

**Times.** Every clip of the input is sampled at the input's own times: every key time of the
clip and the midpoint between each two consecutive ones (an evenly strided subset of at most
``max_times`` of them, ends kept, for a long clip). The file under test plays the clip of the
same name (of the same index when names are missing or repeated) at those times: gltfpack
resamples clips at 30 Hz and may lengthen them, which this measures rather than hides.

**Correspondence.** gltfpack reorders vertices, merges equal ones and merges meshes (of the same
material and skin) into one, so vertex ``i`` of the input is not vertex ``i`` of the output.
Every input vertex is matched to the nearest output vertex of *any* mesh (all meshes' vertices
pooled, which is what merging needs), by ``scipy.spatial.cKDTree`` over the positions at
:data:`MATCH_FRAMES` times of the first clip side by side (a point in 3 x K dimensions), so that
two vertices that touch in one pose but move apart (lips, fingers, two meshes meeting) are not
paired. A file that dropped or moved a vertex shows as error, as it should.

**Error.** Per clip, the distance of each input vertex from its match at each time, over the
diagonal of the box of the input's vertices at that clip's times; ``worst`` is the largest over
every clip, ``p99`` the 99th percentile of all those (time, vertex) fractions pooled.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .oracles import JS_DIR, replay, replay_info
from .paths import ROOT

GLTFPACK = JS_DIR / "node_modules" / ".bin" / "gltfpack"
#: gltfpack's settings compared: its default (quantized, no compression), -c and -cc.
GLTFPACK_MODES = {"default": [], "c": ["-c"], "cc": ["-cc"]}
MATCH_FRAMES = 4
MAX_TIMES = 600


def have_gltfpack() -> bool:
    """Whether the pinned npm gltfpack is installed in tests/js/node_modules."""
    return GLTFPACK.is_file()


def run_gltfpack(src: Path, out: Path, mode: str, extra: tuple[str, ...] = ()) -> float:
    """Run gltfpack (``mode`` a key of :data:`GLTFPACK_MODES`, and ``extra`` options) on
    ``src``; its wall seconds."""
    t0 = time.perf_counter()
    subprocess.run([str(GLTFPACK), "-i", str(src), "-o", str(out), *GLTFPACK_MODES[mode],
                    *extra], check=True, capture_output=True, timeout=300)
    return time.perf_counter() - t0


def run_compress(src: Path, out: Path) -> float:
    """``skin2gltf convert SRC -o OUT --compress`` as a command; its wall seconds."""
    t0 = time.perf_counter()
    _skin2gltf("convert", str(src), "-o", str(out), "--compress", check=True)
    return time.perf_counter() - t0


def _skin2gltf(*args: str, check: bool = False) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    return subprocess.run([sys.executable, "-m", "skin2gltf.cli", *args], check=check,
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)


def glb_json(path: Path) -> dict:
    """The JSON of a .glb or .gltf file."""
    data = path.read_bytes()
    if data[:4] == b"glTF":
        (length,) = struct.unpack_from("<I", data, 12)
        return json.loads(data[20 : 20 + length])
    return json.loads(data)


def non_image_bytes(path: Path) -> int:
    """The file's bytes other than its images': its size less the byte lengths of the buffer
    views images use (external files, images or buffers, are not counted: the samples measured
    are self-contained or hold no images)."""
    js = glb_json(path)
    views = {img["bufferView"] for img in js.get("images", []) if "bufferView" in img}
    return path.stat().st_size - sum(js["bufferViews"][v]["byteLength"] for v in views)


def clip_times(path: Path, max_times: int = MAX_TIMES) -> list[tuple[str, np.ndarray]]:
    """(three's clip name, times) of every clip of ``path``: key times and midpoints (module
    text), read from the file's own samplers."""
    from skin2gltf.io.gltf_read import read_gltf

    names = [a["name"] for a in replay_info(path)["animations"]]
    out = []
    for name, anim in zip(names, read_gltf(path).animations, strict=True):
        keys = np.unique(np.concatenate([c.times for c in anim.channels]))
        t = np.unique(np.concatenate([keys, (keys[:-1] + keys[1:]) / 2]))
        if t.size > max_times:
            t = t[np.unique(np.linspace(0, t.size - 1, max_times).round().astype(int))]
        out.append((name, t))
    return out


def played(path: Path, times: np.ndarray, clip: str | int | None,
           engine: str = "three") -> np.ndarray:
    """(T, N, 3) world positions of every vertex of every mesh of ``path`` (meshes one after
    another) playing ``clip`` at ``times``."""
    meshes = replay(path, times, clip=clip, engine=engine)["meshes"]
    return np.concatenate([m["positions"] for m in meshes], axis=1)


def correspondence(reference: np.ndarray, candidate: np.ndarray) -> np.ndarray:
    """(N,) index into the candidate's vertices of each reference vertex: the nearest by the
    positions at K frames side by side (``reference`` (K, N, 3), ``candidate`` (K, M, 3))."""
    key_ref = reference.transpose(1, 0, 2).reshape(reference.shape[1], -1)
    key_cand = candidate.transpose(1, 0, 2).reshape(candidate.shape[1], -1)
    return cKDTree(key_cand).query(key_ref)[1]


def _clip_of(candidate_names: list[str], name: str, index: int) -> str | int:
    counts = Counter(candidate_names)
    return name if counts.get(name) == 1 else index


def play_error(reference: Path, candidate: Path, engine: str = "three",
               max_times: int = MAX_TIMES) -> dict[str, Any]:
    """The error of ``candidate`` against ``reference`` (module text): ``{"worst", "p99",
    "clips": [{"name", "times", "worst", "p99"}]}``, fractions of each clip's diagonal."""
    clips = clip_times(reference, max_times) or [(None, np.zeros(1))]
    cand_names = [a["name"] for a in replay_info(candidate)["animations"]]
    match = None
    rows, pooled = [], []
    for index, (name, times) in enumerate(clips):
        a = played(reference, times, None if name is None else index, engine)
        b = played(candidate, times, None if name is None else _clip_of(cand_names, name, index),
                   engine)
        if match is None:
            pick = np.unique(np.linspace(0, len(times) - 1, MATCH_FRAMES).round().astype(int))
            match = correspondence(a[pick], b[pick])
        diagonal = float(np.linalg.norm(a.max(axis=(0, 1)) - a.min(axis=(0, 1))))
        frac = np.linalg.norm(a - b[:, match], axis=-1) / diagonal
        pooled.append(frac.reshape(-1))
        rows.append({"name": name, "times": int(len(times)), "worst": float(frac.max()),
                     "p99": float(np.percentile(frac, 99))})
    every = np.concatenate(pooled)
    return {"worst": float(every.max()), "p99": float(np.percentile(every, 99)), "clips": rows}


# --- the file's own values, decoded without skin2gltf ------------------------------------------

#: int-to-float of normalized integers, as KHR_mesh_quantization's table (and glTF 2.0, 3.11)
#: writes them.
DEQUANTIZE = {
    5120: lambda c: np.maximum(c / 127.0, -1.0),
    5121: lambda c: c / 255.0,
    5122: lambda c: np.maximum(c / 32767.0, -1.0),
    5123: lambda c: c / 65535.0,
}
_DTYPE = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def glb_parts(path: Path) -> tuple[dict, bytes]:
    """The JSON and the binary chunk of a GLB."""
    data = path.read_bytes()
    (json_length,) = struct.unpack_from("<I", data, 12)
    js = json.loads(data[20 : 20 + json_length])
    at = 20 + json_length
    (bin_length,) = struct.unpack_from("<I", data, at)
    return js, data[at + 8 : at + 8 + bin_length]


def view_bytes(js: dict, binary: bytes, v: int) -> bytes:
    """Buffer view ``v``'s plain bytes: decoded by meshoptimizer's decoder (the ``meshopt``
    package) from the range its ``EXT_meshopt_compression`` object names, or read from the GLB
    binary chunk (buffer 0); the view's own buffer is never read for a compressed view."""
    import meshopt

    view = js["bufferViews"][v]
    ext = view.get("extensions", {}).get("EXT_meshopt_compression")
    if ext is None:
        assert view["buffer"] == 0, "a plain view outside the GLB binary chunk"
        start = view.get("byteOffset", 0)
        return binary[start : start + view["byteLength"]]
    assert ext["buffer"] == 0
    start = ext.get("byteOffset", 0)
    filt = ext.get("filter", "NONE")
    return meshopt.decode_gltf_buffer(binary[start : start + ext["byteLength"]], ext["count"],
                                      ext["byteStride"], ext["mode"],
                                      None if filt == "NONE" else filt).tobytes()


def accessor_values(js: dict, binary: bytes, i: int) -> np.ndarray:
    """Accessor ``i`` as (count, width): float64, normalized integers dequantized by
    :data:`DEQUANTIZE`, other integers as they are (int64)."""
    a = js["accessors"][i]
    dt, width = np.dtype(_DTYPE[a["componentType"]]), _WIDTH[a["type"]]
    data = view_bytes(js, binary, a["bufferView"])
    stride = js["bufferViews"][a["bufferView"]].get("byteStride", dt.itemsize * width)
    start = a.get("byteOffset", 0)
    rows = [np.frombuffer(data, dtype=dt, count=width, offset=start + k * stride)
            for k in range(a["count"])]
    raw = np.array(rows).reshape(a["count"], width)
    if a.get("normalized"):
        return DEQUANTIZE[a["componentType"]](raw.astype(np.float64))
    return raw.astype(np.float64 if dt.kind == "f" else np.int64)
