"""Seeded mutation fuzzing of the reading path: ``skin2gltf convert`` on mangled inputs.

Every case is one mutated copy of a seed rig (the tool's own cylinder as GLB, glTF with a
``.bin`` and embedded glTF; the cylinder and the monster fixture in the course formats; the
glTF samples of ``../shared/samples/gltf`` when present), converted by the command line in
its own folder. The contract checked for each case:

- the command succeeds (exit 0, the output written), or fails with exactly one ``Error:`` line
  on stderr, last, and nothing else there but ``repaired:`` lines (no traceback, no warning),
  exit status 2, and no file left behind in the folder;
- it uses under 2 s of CPU (process time: a loaded machine does not make a case fail) and the
  worker stays under its address-space limit (``RLIMIT_AS``, 1 GB beyond what it held before
  the first case).

The mutator is hand-written rather than Hypothesis or Atheris: the mutations worth making are
structural (a JSON pointer's value swapped for a huge count, a cycle, a bad URI; a course line
with a token too many) and are simplest to state directly; a case is reproducible from
``(seed, index)`` alone, so a failure is replayed with ``--only``; and cases run by the
thousand in long-lived workers, which Hypothesis's per-example machinery and shrinking would
slow down, while Atheris needs a libFuzzer build and coverage instrumentation we do not have.

Cases run in worker subprocesses (``python tests/helpers/fuzz.py --worker``), each running many
cases in-process and reporting one JSON line per case; a worker that dies, hangs (a 20 s
wall-clock guard per case) or runs out of memory is reported for that case and restarted.

Run ``python tests/helpers/fuzz.py -n 20000 --seed 1 --workers 2`` (``make fuzz N=20000``).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import random
import re
import resource
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT.parent / "shared" / "samples" / "gltf"
MEMORY_LIMIT = 1 << 30  # bytes of address space a case may add to the worker's
CPU_LIMIT = 2.0  # seconds of CPU per case
WALL_GUARD = 20.0  # seconds before the parent kills a worker stuck on a case

# ---- the seeds -----------------------------------------------------------------------------


@dataclass
class Seed:
    """A rig in files: ``files`` maps file name to bytes; ``main`` is the one converted."""

    name: str
    files: dict[str, bytes]
    main: str
    weight: float = 1.0


def _course_cylinder(folder: Path) -> None:
    import numpy as np

    from skin2gltf import quat
    from skin2gltf.generate import cylinder_mesh
    from skin2gltf.io.course import write_course_rig
    from skin2gltf.rig import Mesh, Skeleton

    pos, faces, nrm = cylinder_mesh(0.5, 4.0, 8, 5, True)
    w1 = np.clip(pos[:, 2] / 4.0, 0.0, 1.0)
    mesh = Mesh("cyl", pos, faces, np.tile([0, 1], (len(pos), 1)),
                np.column_stack([1.0 - w1, w1]), normals=nrm)
    skeleton = Skeleton(["a", "b", "c"], [-1, 0, 1], [[0, 0, 0], [0, 0, 2], [0, 0, 2]],
                        np.tile(quat.IDENTITY, (3, 1)))
    key_t = np.repeat(skeleton.translations[None], 3, axis=0)
    key_q = np.repeat(skeleton.rotations[None], 3, axis=0)
    key_q[:, 1] = quat.from_axis_angle([1.0, 0.0, 0.0], np.radians([0.0, 45.0, 90.0]))
    write_course_rig(folder, "cyl", skeleton, mesh, key_t, key_q)
    # A material library and a texture, so that their paths and numbers are mutated too.
    obj = folder / "cyl.obj"
    obj.write_bytes(b"mtllib cyl.mtl\nusemtl skin\n" + obj.read_bytes())
    (folder / "cyl.mtl").write_bytes(b"newmtl skin\nKd 0.8 0.5 0.3\nd 1\nmap_Kd cyl.png\n")
    (folder / "cyl.png").write_bytes(_tiny_png())


def _tiny_png() -> bytes:
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00\xff\x80\x00")) + chunk(b"IEND", b""))


def _glb_parts(data: bytes) -> tuple[dict, bytes]:
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n]), data[28 + n:]


def _glb_bytes(js: dict, binary: bytes) -> bytes:
    text = json.dumps(js).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    return (struct.pack("<4sII", b"glTF", 2, 28 + len(text) + len(binary))
            + struct.pack("<I4s", len(text), b"JSON") + text
            + struct.pack("<I4s", len(binary), b"BIN\0") + binary)


def _draco_seed(folder: Path) -> Seed | None:
    """The cylinder as a GLB whose primitive is Draco-compressed (None without DracoPy)."""
    try:
        import DracoPy
    except ImportError:
        return None
    import numpy as np

    from skin2gltf.generate import cylinder
    from skin2gltf.io.gltf_write import write_gltf

    folder.mkdir()
    write_gltf(cylinder(segments=8, rings=5), folder / "base.glb")
    js, binary = _glb_parts((folder / "base.glb").read_bytes())

    def accessor(i: int, width: int) -> np.ndarray:
        a = js["accessors"][i]
        dtype = {5121: "u1", 5123: "<u2", 5125: "<u4", 5126: "<f4"}[a["componentType"]]
        v = js["bufferViews"][a["bufferView"]]
        return np.frombuffer(binary, dtype=dtype, count=a["count"] * width,
                             offset=v.get("byteOffset", 0)).reshape(a["count"], width)

    prim = js["meshes"][0]["primitives"][0]
    at = prim["attributes"]
    blob = DracoPy.encode(accessor(at["POSITION"], 3),
                          accessor(prim["indices"], 1).reshape(-1, 3).astype(np.uint32),
                          quantization_bits=14, preserve_order=True,
                          generic_attributes={1: accessor(at["JOINTS_0"], 4).copy(),
                                              2: accessor(at["WEIGHTS_0"], 4).copy()})
    uid = next(x["unique_id"] for x in DracoPy.decode(blob).attributes
               if x["attribute_type"] == 0)
    binary += b"\0" * (-len(binary) % 4)
    js["bufferViews"].append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(blob)})
    binary += blob
    js["buffers"][0]["byteLength"] = len(binary)
    prim["attributes"] = {k: at[k] for k in ("POSITION", "JOINTS_0", "WEIGHTS_0")}
    for i in (*prim["attributes"].values(), prim["indices"]):
        js["accessors"][i].pop("bufferView", None)
    prim["extensions"] = {"KHR_draco_mesh_compression": {
        "bufferView": len(js["bufferViews"]) - 1,
        "attributes": {"POSITION": uid, "JOINTS_0": 1, "WEIGHTS_0": 2}}}
    js["extensionsUsed"] = js["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    return Seed("cylinder/draco.glb", {"draco.glb": _glb_bytes(js, binary)}, "draco.glb", 1.0)


def make_seeds(folder: Path, samples: bool = True) -> list[Seed]:
    """Build the seed rigs in ``folder`` (scratch space) and return them as bytes."""
    from skin2gltf.generate import cylinder
    from skin2gltf.io.gltf_write import write_gltf

    folder.mkdir(parents=True, exist_ok=True)
    rig = cylinder(segments=8, rings=5)
    seeds = []
    for name, embed in (("cyl.glb", False), ("cyl.gltf", False), ("cyl_embed.gltf", True)):
        sub = folder / name.replace(".", "_")
        sub.mkdir()
        write_gltf(rig, sub / name, embed=embed)
        seeds.append(Seed(f"cylinder/{name}", {p.name: p.read_bytes() for p in sub.iterdir()},
                          name, 2.0))
    draco = _draco_seed(folder / "draco")
    if draco is not None:
        seeds.append(draco)
    sub = folder / "course"
    sub.mkdir()
    _course_cylinder(sub)
    seeds.append(Seed("course-cylinder", {p.name: p.read_bytes() for p in sub.iterdir()},
                      "cyl.obj", 3.0))
    sub = folder / "bvh"
    sub.mkdir()
    from skin2gltf.io.bvh import write_bvh

    write_bvh(rig, sub / "cyl.bvh")
    seeds.append(Seed("bvh-cylinder", {"cyl.bvh": (sub / "cyl.bvh").read_bytes()}, "cyl.bvh",
                      2.0))
    fixtures = ROOT / "fixtures"
    seeds.append(Seed("monster", {p.name: p.read_bytes() for p in fixtures.glob("monster.*")},
                      "monster.obj", 0.15))
    if samples and SAMPLES.is_dir():
        for p in sorted(SAMPLES.glob("*.gl*")):
            big = p.stat().st_size > 100_000
            seeds.append(Seed(f"sample/{p.name}", {p.name: p.read_bytes()}, p.name,
                              0.1 if big else 0.5))
    return seeds


# ---- the mutations -------------------------------------------------------------------------

HUGE_INT = "HUGE_INT_PLACEHOLDER"
BAD_URIS = ["%00", "a%00b.bin", "\ud800.bin", "%ED%A0%80.bin", "/etc/passwd", "../x.bin",
            "..%2Fx.bin", "C:\\x.bin", "file:///etc/passwd", "http://example.com/x.bin",
            "\\\\server\\x", "a/../../x.bin", "data:application/octet-stream;base64,AAA",
            "data:application/octet-stream;base64,!!!!", "data:text/plain,abc", "",
            ".", "x" * 5000, "%ff%fe.bin", "nonexistent.bin", "con", "\x00"]
NUMBERS: list[Any] = [0, -1, 1, 2, 3, 255, 256, 65535, 65536, 2**22, 2**23, 2**31 - 1, 2**31,
                      2**32, 2**53, 2**63, -2**63, 10**30, 1e308, -1e308, 1e154, -1e200, 1e15,
                      1e16, 1e-320, 0.5, -0.0, 5e-324, HUGE_INT]
DEEP = {"DEEP_LIST_PLACEHOLDER": "[" * 70 + "]" * 70,
        "DEEP_DICT_PLACEHOLDER": '{"a":' * 600 + "1" + "}" * 600}
JUNK: list[Any] = [None, True, False, "", "x", [], {}, [1, 2], {"a": 1}, "\ud800", [None] * 3,
                   *DEEP]  # deep nesting is spliced in as text by dump_json


def _walk(obj: Any, path: tuple = ()) -> list[tuple]:
    out = [path]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.extend(_walk(v, (*path, k)))
    elif isinstance(obj, list):
        for k, v in enumerate(obj[:64]):
            out.extend(_walk(v, (*path, k)))
    return out


def _get(obj: Any, path: tuple) -> Any:
    for p in path:
        obj = obj[p]
    return obj


def _set(obj: Any, path: tuple, value: Any) -> None:
    _get(obj, path[:-1])[path[-1]] = value


def mutate_json(js: dict, rng: random.Random) -> dict:
    """One to three structural edits of a glTF JSON (in place; also returned)."""
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        paths = [p for p in _walk(js) if p]
        if not paths:
            break
        path = rng.choice(paths)
        parent = _get(js, path[:-1])
        op = rng.random()
        try:
            if op < 0.15:
                del parent[path[-1]]
            elif op < 0.35:
                _set(js, path, rng.choice(NUMBERS))
            elif op < 0.5:
                _set(js, path, copy.deepcopy(rng.choice(JUNK)))
            elif op < 0.6:
                _structural(js, rng)
            elif op < 0.68:
                _uri(js, rng)
            elif op < 0.78:
                _counts(js, rng)
            elif op < 0.86:
                value = _get(js, path)
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    _set(js, path, value + rng.choice((1, -1, 1000, 2**20, -2**20)))
                elif isinstance(value, list) and value:
                    _set(js, path, value * rng.choice((2, 50, 300)))
            else:
                _numbers(js, rng)
        except (KeyError, IndexError, TypeError, AttributeError):
            pass
    return js


def _structural(js: dict, rng: random.Random) -> None:
    nodes = js.get("nodes")
    op = rng.randrange(9)
    accessors = [a for a in js.get("accessors", []) if isinstance(a, dict)]
    if op == 6 and accessors:  # a sparse part over any accessor and view
        a = rng.choice(accessors)
        n_views = len(js.get("bufferViews", [])) or 1
        a["sparse"] = {"count": rng.choice((1, 2, 3, 2**20, 2**31)),
                       "indices": {"bufferView": rng.randrange(n_views),
                                   "componentType": rng.choice((5121, 5123, 5125, 5126)),
                                   "byteOffset": rng.choice((0, 1, 4, 2**40))},
                       "values": {"bufferView": rng.randrange(n_views),
                                  "byteOffset": rng.choice((0, 2, 4, 2**33))}}
        return
    if op == 7 and accessors:  # quantized: another component type, maybe normalized
        js.setdefault("extensionsUsed", []).append("KHR_mesh_quantization")
        js.setdefault("extensionsRequired", []).append("KHR_mesh_quantization")
        a = rng.choice(accessors)
        a["componentType"] = rng.choice((5120, 5121, 5122, 5123, 5125))
        a["normalized"] = rng.random() < 0.5
        return
    if op == 8 and isinstance(js.get("animations"), list) and js["animations"]:
        anim = rng.choice(js["animations"])
        if isinstance(anim, dict):
            for smp in anim.get("samplers", []):
                if isinstance(smp, dict):
                    smp["interpolation"] = rng.choice(("CUBICSPLINE", "STEP", "LINEAR", "x"))
        return
    if op == 0 and isinstance(nodes, list) and nodes:  # a cycle or a second parent
        a, b = rng.randrange(len(nodes)), rng.randrange(len(nodes))
        if isinstance(nodes[a], dict):
            nodes[a].setdefault("children", []).append(b)
    elif op == 1 and isinstance(js.get("meshes"), list) and js["meshes"]:
        m = rng.choice(js["meshes"])
        if isinstance(m, dict) and isinstance(m.get("primitives"), list) and m["primitives"]:
            m["primitives"] = m["primitives"][:1] * rng.choice((2, 300, 3000))
    elif op == 2 and isinstance(nodes, list) and nodes:
        js["nodes"] = nodes + [{"mesh": 0, "skin": 0}] * rng.choice((1, 300, 3000))
    elif op == 3 and isinstance(js.get("accessors"), list) and js["accessors"]:
        a = rng.choice(js["accessors"])
        if isinstance(a, dict):
            a.pop("bufferView", None)
            a["count"] = rng.choice((2**22, 2**23, 2**24, 2**30, 10**12))
    elif op == 4 and isinstance(nodes, list) and nodes:
        n = rng.choice(nodes)
        if isinstance(n, dict):
            n["matrix"] = [rng.choice((1e200, 1e15, 1e16, 0.0, -1e308, 1.0)) if k in (0, 5, 10, 12)
                           else 0.0 for k in range(15)] + [1.0]
    elif op == 5 and isinstance(js.get("skins"), list) and js["skins"]:
        s = rng.choice(js["skins"])
        if isinstance(s, dict) and isinstance(nodes, list):
            s["joints"] = list(range(len(nodes))) * rng.choice((1, 2))


def _uri(js: dict, rng: random.Random) -> None:
    holders = [x for key in ("buffers", "images") for x in js.get(key, []) if isinstance(x, dict)]
    if not holders:
        js.setdefault("images", []).append({})
        holders = js["images"]
    rng.choice(holders)["uri"] = rng.choice(BAD_URIS)


def _counts(js: dict, rng: random.Random) -> None:
    for key in ("accessors", "bufferViews", "buffers"):
        items = [x for x in js.get(key, []) if isinstance(x, dict)]
        if items:
            item = rng.choice(items)
            field = {"accessors": "count", "bufferViews": "byteLength",
                     "buffers": "byteLength"}[key]
            item[field] = rng.choice((0, 1, 2**22, 2**23, 2**31, 2**32 + 12, 2**64, HUGE_INT))
            return


def _numbers(js: dict, rng: random.Random) -> None:
    nodes = [n for n in js.get("nodes", []) if isinstance(n, dict)]
    if nodes:
        n = rng.choice(nodes)
        key = rng.choice(("translation", "scale", "rotation"))
        big = rng.choice((1e200, 1e15, 1e16, -1e308, 1e154, 1e-200, 0.0, HUGE_INT))
        n[key] = [big] * (4 if key == "rotation" else 3)
        n.pop("matrix", None)


def dump_json(js: dict, rng: random.Random) -> bytes:
    text = json.dumps(js, allow_nan=True)
    digits = "9" * rng.choice((30, 5000, 20000))
    for marker, nested in DEEP.items():
        text = text.replace(f'"{marker}"', nested)
    return text.replace(f'"{HUGE_INT}"', digits).encode("utf-8", "surrogatepass")


def mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    op = rng.randrange(5)
    if not b or op == 0:
        return bytes(b[: rng.randrange(len(b) + 1)])  # truncation
    if op == 1:
        for _ in range(rng.choice((1, 2, 8, 64))):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif op == 2:
        for _ in range(rng.choice((1, 4, 16))):
            b[rng.randrange(len(b))] = rng.choice((0, 0xFF, 0x7F, 0x80, rng.randrange(256)))
    elif op == 3:
        i = rng.randrange(len(b))
        b[i:i] = bytes(rng.randrange(256) for _ in range(rng.choice((1, 7, 100))))
    else:
        i, j = sorted(rng.randrange(len(b)) for _ in range(2))
        b[i:i] = b[i:j]
    return bytes(b)


def mutate_glb(data: bytes, rng: random.Random) -> bytes:
    if len(data) < 20 or data[:4] != b"glTF":
        return mutate_bytes(data, rng)
    op = rng.randrange(4)
    json_len = struct.unpack_from("<I", data, 12)[0]
    if op == 0:  # a chunk length or the total length
        at = rng.choice((8, 12, 20 + json_len if 20 + json_len + 4 <= len(data) else 12))
        b = bytearray(data)
        struct.pack_into("<I", b, at, rng.choice((0, 1, 7, 2**31, 2**32 - 1, len(data),
                                                  len(data) + 8, json_len + 4)))
        return bytes(b)
    if op == 1 and 20 + json_len <= len(data):  # edit the JSON chunk, keep the BIN
        try:
            js = json.loads(data[20:20 + json_len])
        except ValueError:
            return mutate_bytes(data, rng)
        text = dump_json(mutate_json(js, rng), rng)
        text += b" " * (-len(text) % 4)
        rest = data[20 + json_len:]
        return (struct.pack("<4sII", b"glTF", 2, 20 + len(text) + len(rest))
                + struct.pack("<I4s", len(text), b"JSON") + text + rest)
    if op == 2 and 28 + json_len <= len(data):  # the BIN chunk shortened
        cut = rng.randrange(28 + json_len, len(data) + 1)
        return data[:cut]
    return mutate_bytes(data, rng)


BAD_PATHS = [".", "..", "/etc/passwd", "../x.png", "a\x00.png", "C:x.png", "x" * 3000 + ".png",
             "\\\\srv\\x.png", "./", "cyl.obj", "missing.png", "dir/../../x.png"]
BAD_TOKENS = ["x", "", "nan", "inf", "-inf", "1e308", "-1e308", "1e154", "1e16", "1e15",
              "99999999999999999999", "-99999999999", "1_0", "0x10", "\u0661", "1e-320",
              "9" * 5000, "-1", "0", "NaN", "+1", "１"]


def mutate_lines(data: bytes, rng: random.Random, name: str) -> bytes:
    text = data.decode("utf-8", "replace")
    lines = text.split("\n")
    op = rng.randrange(12)
    i = rng.randrange(len(lines)) if lines else 0
    if not lines:
        return mutate_bytes(data, rng)
    tokens = lines[i].split()
    if op <= 3 and tokens:  # a token replaced
        k = rng.randrange(len(tokens))
        tokens[k] = rng.choice(BAD_TOKENS)
        lines[i] = " ".join(tokens)
    elif op == 4:  # a token too many or too few
        lines[i] = " ".join(tokens[:-1] if tokens and rng.random() < 0.5 else tokens + ["1"])
    elif op == 5:  # a line deleted or repeated
        if rng.random() < 0.5:
            del lines[i]
        else:
            lines[i:i] = [lines[i]] * rng.choice((1, 2, 50))
    elif op == 6 and name.endswith(".skeleton") and tokens:  # a parent cycle or forward parent
        tokens[0] = str(rng.choice((i, i + 1, len(lines), 10**9)))
        lines[i] = " ".join(tokens)
    elif op == 7:
        text = "\n".join(lines)
        return ("\ufeff" + text).encode() if rng.random() < 0.5 else text.replace(
            "\n", "\r\n").encode()
    elif op == 8:  # binary junk in a line
        raw = "\n".join(lines).encode()
        at = rng.randrange(len(raw) + 1)
        return raw[:at] + bytes(rng.randrange(256) for _ in range(rng.choice((1, 5, 40)))) + \
            raw[at:]
    elif op == 9 and name.endswith(".mtl"):  # a bad texture path
        lines.append("map_Kd " + rng.choice(BAD_PATHS))
    elif op == 9 and name.endswith(".obj"):  # all sk lines removed: bone heat weights
        lines = [ln for ln in lines if not ln.startswith("sk ")]
    elif op == 10 and tokens:  # a huge or tiny value everywhere on a line
        lines[i] = " ".join([tokens[0]] + [rng.choice(("1e308", "-1e308", "1e154", "1e200",
                                                       "1e-300", "0"))] * (len(tokens) - 1))
    else:
        return mutate_bytes(data, rng)
    return "\n".join(lines).encode("utf-8", "surrogatepass")


def make_case(seeds: list[Seed], seed: int, index: int) -> tuple[Seed, dict[str, bytes], str]:
    """The files of case ``index`` of campaign ``seed``: (seed rig, files, output name)."""
    rng = random.Random(f"{seed}:{index}")
    seed_rig = rng.choices(seeds, weights=[s.weight for s in seeds])[0]
    files = dict(seed_rig.files)
    name = rng.choice(sorted(files)) if rng.random() < 0.35 else seed_rig.main
    if seed_rig.main.endswith(".obj") and not name.endswith((".obj", ".skeleton",
                                                             ".animations", ".mtl")):
        name = seed_rig.main
    data = files[name]
    if name.endswith(".glb"):
        files[name] = mutate_glb(data, rng) if rng.random() < 0.7 else mutate_bytes(data, rng)
    elif name.endswith(".gltf"):
        try:
            js = json.loads(data)
            ok = rng.random() < 0.85
        except ValueError:
            ok = False
        files[name] = dump_json(mutate_json(js, rng), rng) if ok else mutate_bytes(data, rng)
    elif name.endswith((".obj", ".skeleton", ".animations", ".mtl", ".bvh")):
        if rng.random() < 0.85:
            files[name] = mutate_lines(data, rng, name)
        else:
            files[name] = mutate_bytes(data, rng)
    else:  # a .bin or an image
        files[name] = mutate_bytes(data, rng)
    out = rng.choice(("out.glb", "out.gltf"))
    return seed_rig, files, out


# ---- running a case (in a worker) ----------------------------------------------------------


def run_case(seeds: list[Seed], seed: int, index: int, scratch: Path,
             command: str = "convert") -> dict:
    """Convert case ``index`` in a fresh folder under ``scratch``; what happened, as a dict."""
    import warnings

    from click.testing import CliRunner

    from skin2gltf.cli import cli

    seed_rig, files, out = make_case(seeds, seed, index)
    if command == "bake":
        out = "out.npz"
    folder = Path(tempfile.mkdtemp(dir=scratch))
    args = [command, str(folder / seed_rig.main)]
    if command == "inspect":
        out = ""
    else:
        args += ["-o", str(folder / out)]
    try:
        for name, data in files.items():
            (folder / name).write_bytes(data)
        before = sorted(os.listdir(folder))
        cpu = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            r = CliRunner().invoke(cli, args)
        cpu = time.process_time() - cpu
        after = sorted(os.listdir(folder))
        problems = []
        if r.exit_code == 0 and command == "inspect":
            if after != before:
                problems.append(f"files after inspect: {after}")
        elif r.exit_code == 0:
            if after != sorted(before + [out]) and not (out.endswith(".gltf")
                                                         and set(after) >= set(before)):
                problems.append(f"files after success: {after}")
        else:
            if r.exception is not None and not isinstance(r.exception, SystemExit):
                e = r.exception
                problems.append(f"exception {type(e).__name__}: {str(e)[:300]}")
            elif r.exit_code != 2:
                problems.append(f"exit {r.exit_code}")
            # convert says what it repaired (one "repaired:" line per kind) as soon as the
            # rig is read, before writing; a failure while writing comes after those lines.
            lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("repaired: ")]
            if len(lines) != 1 or not lines[0].startswith("Error: ") or \
                    not r.stderr.splitlines()[-1].startswith("Error: "):
                problems.append(f"stderr has {len(lines)} lines: {r.stderr[:600]!r}")
            if after != before:
                problems.append(f"files left: {sorted(set(after) - set(before))}")
        if cpu > CPU_LIMIT:
            problems.append(f"took {cpu:.2f} s of CPU")
        return {"index": index, "seed": seed_rig.name, "exit": r.exit_code,
                "error": r.stderr.strip()[:300], "cpu": round(cpu, 3), "problems": problems}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def worker(seed: int, samples: bool, command: str = "convert") -> None:
    """Read case indices from stdin, one a line; print one JSON report a line for each."""
    import numpy  # noqa: F401  (imported before the address-space limit is set)
    import scipy.spatial  # noqa: F401

    import skin2gltf.cli  # noqa: F401
    import skin2gltf.heat  # noqa: F401
    import skin2gltf.io.gltf_read  # noqa: F401
    import skin2gltf.io.gltf_write  # noqa: F401

    scratch = Path(tempfile.mkdtemp(prefix="skin2gltf-fuzz-"))
    try:
        seeds = make_seeds(scratch / "seeds", samples)
        if command == "bake":  # compile the bake kernel before any case is timed
            run_case(seeds[:1], 0, 0, scratch, command)
        vm = _address_space()
        resource.setrlimit(resource.RLIMIT_AS, (vm + MEMORY_LIMIT, vm + MEMORY_LIMIT))
        print(json.dumps({"ready": True}), flush=True)
        for line in sys.stdin:
            index = int(line)
            try:
                report = run_case(seeds, seed, index, scratch, command)
            except MemoryError:
                report = {"index": index, "problems": ["memory limit"]}
            except Exception as e:  # the mutator's own bug: said, not hidden in a crash
                report = {"index": index, "problems": [f"fuzzer error {e!r}"]}
            print(json.dumps(report), flush=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _address_space() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


# ---- the campaign (the parent) -------------------------------------------------------------


class Worker:
    """A worker subprocess running cases of one campaign."""

    def __init__(self, seed: int, samples: bool, command: str = "convert") -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1",
                   OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
        args = [sys.executable, str(Path(__file__).resolve()), "--worker", "--seed", str(seed),
                "--command", command]
        if not samples:
            args.append("--no-samples")
        self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=env, cwd=str(ROOT))
        ready = self._read(120.0)
        if not ready or "ready" not in ready:
            self.close()
            raise RuntimeError("fuzz worker did not start")

    def _read(self, timeout: float) -> dict | None:
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            return None
        line = self.proc.stdout.readline()
        return json.loads(line) if line else None

    def run(self, index: int) -> dict:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(f"{index}\n")
            self.proc.stdin.flush()
        except BrokenPipeError:
            return {"index": index, "problems": ["worker died"]}
        report = self._read(WALL_GUARD)
        if report is None:
            alive = self.proc.poll() is None
            return {"index": index, "problems": ["timeout" if alive else
                                                 f"worker died ({self.proc.returncode})"]}
        return report

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def campaign(n: int, seed: int = 0, workers: int = 2, start: int = 0,
             samples: bool = True, only: list[int] | None = None,
             progress: bool = False, command: str = "convert") -> list[dict]:
    """Run cases ``start .. start+n-1`` (or ``only``) of campaign ``seed``; every report."""
    import threading

    indices = list(only) if only is not None else list(range(start, start + n))
    reports: list[dict] = []
    lock = threading.Lock()
    t0 = time.monotonic()

    def drive(mine: list[int]) -> None:
        w = Worker(seed, samples, command)
        try:
            for index in mine:
                report = w.run(index)
                if report.get("problems") and any(p in ("timeout", "memory limit") or
                                                   p.startswith("worker died")
                                                   for p in report["problems"]):
                    w.close()
                    w = Worker(seed, samples, command)
                with lock:
                    reports.append(report)
                    if progress and len(reports) % 500 == 0:
                        bad = sum(1 for r in reports if r.get("problems"))
                        print(f"{len(reports)} cases, {bad} bad, "
                              f"{time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
        finally:
            w.close()

    threads = [threading.Thread(target=drive, args=(indices[k::workers],))
               for k in range(workers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return sorted(reports, key=lambda r: r["index"])


def summary(reports: list[dict]) -> str:
    bad = [r for r in reports if r.get("problems")]
    ok = sum(1 for r in reports if r.get("exit") == 0)
    kinds: dict[str, int] = {}
    for r in bad:
        for p in r["problems"]:
            key = re.sub(r"[0-9]+", "N", p.split(":")[0])[:60]
            kinds[key] = kinds.get(key, 0) + 1
    lines = [f"{len(reports)} cases: {ok} converted, {len(reports) - ok - len(bad)} refused "
             f"with one Error: line, {len(bad)} broke the contract"]
    lines += [f"  {v:6d}  {k}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1])]
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("-n", type=int, default=2000, help="number of cases")
    p.add_argument("--seed", type=int, default=0, help="campaign seed")
    p.add_argument("--start", type=int, default=0, help="first case index")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only", type=str, default=None, help="comma-separated case indices")
    p.add_argument("--no-samples", action="store_true", help="skip ../shared/samples")
    p.add_argument("--command", default="convert", choices=("convert", "inspect", "bake"),
                   help="the command each case runs [default: convert]")
    p.add_argument("--write", type=Path, default=None, help="write case --only's files here")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker:
        worker(a.seed, not a.no_samples, a.command)
        return
    only = [int(x) for x in a.only.split(",")] if a.only else None
    if a.write is not None and only:
        scratch = Path(tempfile.mkdtemp())
        seeds = make_seeds(scratch / "seeds", not a.no_samples)
        for index in only:
            seed_rig, files, out = make_case(seeds, a.seed, index)
            folder = a.write / str(index)
            folder.mkdir(parents=True, exist_ok=True)
            for name, data in files.items():
                (folder / name).write_bytes(data)
            print(f"{folder / seed_rig.main} -> {out}")
        shutil.rmtree(scratch)
        return
    reports = campaign(a.n, a.seed, a.workers, a.start, not a.no_samples, only, progress=True,
                       command=a.command)
    for r in reports:
        if r.get("problems"):
            print(json.dumps(r))
    print(summary(reports))
    sys.exit(1 if any(r.get("problems") for r in reports) else 0)


if __name__ == "__main__":
    main()
