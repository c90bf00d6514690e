"""The inputs of the command matrix (``test_matrix.py``) and the outputs its cells share.

Every input is one rig a user might hand the tool: the third-party samples in
``../shared/samples`` (glTF and BVH), the course-format monster in ``fixtures/`` (with and without
its clip) and the generated cylinder in four variants. :class:`Store` builds each shared output
once per test session (the base conversion of an input, its own BVH, the three.js replay it is
judged against) in a folder all pytest-xdist workers see, under a file lock, so two workers never
build the same thing twice.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import struct
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result

from helpers.bvh_samples import BVH_SAMPLES
from helpers.paths import ROOT, SAMPLES
from skin2gltf.cli import cli

FIXTURES = ROOT / "fixtures"
#: The probe times of every cell (bake --fps 6 --end 0.5 samples exactly these).
FPS, END = 6.0, 0.5
TIMES = np.arange(4) / FPS


@dataclass(frozen=True)
class Input:
    """One rig of the matrix.

    ``kind``: ``gltf`` (a glTF/GLB another tool or our generator wrote: three.js plays the source
    itself), ``bvh`` or ``course`` (three.js plays our conversion of it). ``sample``: a file from
    ``../shared/samples`` (its cells skip when that folder is absent). ``clip``: False for a rig
    without animation.
    """

    name: str
    kind: str
    path: Path | None = None  # a file to read as it is
    cylinder: tuple[str, ...] | None = None  # or: `skin2gltf cylinder` with these options
    course_files: tuple[str, ...] = ()  # or: these fixtures copied into a folder of their own
    obj_prefix: str = ""  # lines put before the copied .obj's own
    max_like: bool = False  # the cylinder edited to carry what a 3ds Max export does
    clip: bool = True
    sample: bool = False

    @property
    def times(self) -> np.ndarray:
        return TIMES if self.clip else TIMES[:1]

    def available(self) -> str | None:
        """None, or the reason the input is not there."""
        if self.path is not None and not self.path.is_file():
            return f"the third-party sample {self.path} is not there (see ../shared/samples)"
        return None


def _gltf_sample(name: str) -> Input:
    return Input(Path(name).stem, "gltf", path=SAMPLES / name, sample=True)


INPUTS: tuple[Input, ...] = (
    _gltf_sample("SimpleSkin.gltf"),
    _gltf_sample("RiggedSimple.gltf"),
    _gltf_sample("Fox.glb"),
    _gltf_sample("CesiumMan.glb"),
    _gltf_sample("RobotExpressive.glb"),
    Input("mixamo_freebvh", "bvh", path=BVH_SAMPLES / "mixamo_freebvh.bvh", sample=True),
    Input("mocapbank", "bvh", path=BVH_SAMPLES / "mocapbank.bvh", sample=True),
    Input("monster", "course", path=FIXTURES / "monster.obj"),
    Input("monster-rest", "course",
          course_files=("monster.obj", "monster.skeleton"), clip=False),
    # A material library that is not there (Blender, three.js and trimesh go on without it).
    Input("monster-nomtl", "course", course_files=("monster.obj", "monster.skeleton",
                                                   "monster.animations"),
          obj_prefix="mtllib monster.mtl\nusemtl skin\n"),
    Input("cylinder", "gltf", cylinder=()),
    # As a 3ds Max exporter writes it: a scene-level KHR_lights object, and inverse bind
    # matrices whose last row ends in float32 0.99999994 (the validator's ACCESSOR_INVALID_IBM).
    Input("cylinder-max", "gltf", cylinder=(), max_like=True),
    Input("cylinder-rigid", "gltf", cylinder=("--weights", "rigid")),
    Input("cylinder-twist", "gltf", cylinder=("--pose", "twist", "--angles", "0,180")),
    Input("cylinder-step", "gltf", cylinder=("--interpolation", "step", "--playback", "once",
                                             "--seconds-per-key", "0.25")),
)
BY_NAME = {i.name: i for i in INPUTS}
MIXAMO = BVH_SAMPLES / "mixamo_freebvh.bvh"


def run(*args: object) -> Result:
    """The CLI in process, with separate stderr (conftest checks every exit-2 result)."""
    return CliRunner().invoke(cli, [str(a) for a in args])


def ok(result, what: str) -> None:
    assert result.exit_code == 0, (
        f"{what}: exit {result.exit_code}\nstdout: {result.stdout[-2000:]}\n"
        f"stderr: {result.stderr[-2000:]}"
        + ("".join(traceback.format_exception(result.exception))[-3000:]
           if result.exception and not isinstance(result.exception, SystemExit) else ""))
    assert "Traceback" not in result.stderr, result.stderr


# --- the shared outputs -----------------------------------------------------------------------


@dataclass
class Store:
    """Outputs built once per session, for every worker, each in its own folder ``root/key``."""

    root: Path
    memo: dict = field(default_factory=dict)

    def get(self, key: str, build: Callable[[Path], None]) -> Path:
        folder = self.root / key
        done, failed = folder / ".done", folder / ".failed"
        if not done.exists() and not failed.exists():
            self.root.mkdir(parents=True, exist_ok=True)
            with open(self.root / f"{key}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                if not done.exists() and not failed.exists():
                    if folder.exists():
                        shutil.rmtree(folder)
                    folder.mkdir()
                    try:
                        build(folder)
                    except BaseException as exc:
                        failed.write_text(f"{type(exc).__name__}: {exc}")
                        raise
                    done.touch()
        if failed.exists():
            pytest.fail(f"the shared step {key!r} failed (see its own cell): "
                        f"{failed.read_text()[:3000]}", pytrace=False)
        return folder

    # Each input's source file, the base conversion and its own BVH.

    def source(self, inp: Input) -> Path:
        if inp.path is not None:
            return inp.path

        ext = ".gltf" if inp.max_like else ".glb"

        def build(d: Path) -> None:
            if inp.cylinder is not None:
                out = d / f"{inp.name}{ext}"
                r = run("cylinder", "-o", out, *inp.cylinder, *(["--embed"] * inp.max_like))
                ok(r, f"cylinder {' '.join(inp.cylinder)}")
                if inp.max_like:
                    max_like(out)
            for name in inp.course_files:
                shutil.copy(FIXTURES / name, d / name)
            if inp.obj_prefix:
                obj = d / inp.course_files[0]
                obj.write_text(inp.obj_prefix + obj.read_text())

        folder = self.get(f"source-{inp.name}", build)
        return folder / (f"{inp.name}{ext}" if inp.cylinder is not None else inp.course_files[0])

    def output(self, inp: Input, name: str, args: Sequence[object], command: str = "convert"
               ) -> tuple[Path, object]:
        """``command SOURCE -o <folder>/<name> ARGS`` once; returns the path and the result."""
        result: dict = {}

        def build(d: Path) -> None:
            r = run(command, self.source(inp), "-o", d / name, *args)
            (d / "result.json").write_text(json.dumps(
                {"exit_code": r.exit_code, "stdout": r.stdout, "stderr": r.stderr}))
            result["r"] = r

        digest = hashlib.sha1("\0".join(map(str, args)).encode()).hexdigest()[:10]
        folder = self.get(f"{command}-{inp.name}-{name}-{digest}", build)
        r = result.get("r") or _Result(**json.loads((folder / "result.json").read_text()))
        return folder / name, r

    def base_glb(self, inp: Input) -> Path:
        """The input converted to GLB with no option (``convert-glb``'s output)."""
        out, r = self.output(inp, "base.glb", [])
        ok(r, f"convert {inp.name} -o base.glb")
        return out

    def own_bvh(self, inp: Input) -> Path:
        """The input's skeleton and first clip as BVH (``convert-bvh``'s output)."""
        out, r = self.output(inp, "own.bvh", [])
        ok(r, f"convert {inp.name} -o own.bvh")
        return out

    def gltf_form(self, inp: Input) -> Path:
        """What three.js plays as the input: the file itself (glTF), else our GLB of it."""
        return self.source(inp) if inp.kind == "gltf" else self.base_glb(inp)

    # Consumers' views, cached as arrays.

    def arrays(self, key: str, make: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        if key not in self.memo:
            def build(d: Path) -> None:
                np.savez(d / "a.npz", **make())

            folder = self.get(key, build)
            with np.load(folder / "a.npz") as z:
                self.memo[key] = {k: z[k] for k in z.files}
        return self.memo[key]

    def three(self, inp: Input) -> dict[str, np.ndarray]:
        """three.js's vertices of the input's first clip at :data:`TIMES` (``positions``
        (T, V, 3), all primitives in three's order) and the clip's duration."""
        from helpers.oracles import replay

        def make() -> dict[str, np.ndarray]:
            rep = replay(self.gltf_form(inp), inp.times, clip=0 if inp.clip else None)
            return {"positions": all_positions(rep), "duration": np.float64(rep["duration"])}

        return self.arrays(f"three-{inp.name}", make)

    def validation(self, inp: Input) -> dict:
        """The validator's report on the source (glTF inputs; {} for the others)."""
        from helpers.oracles import validate

        if inp.kind != "gltf":
            return {}
        if ("validation", inp.name) not in self.memo:
            def build(d: Path) -> None:
                (d / "report.json").write_text(json.dumps(validate(self.source(inp))[0]))

            folder = self.get(f"validation-{inp.name}", build)
            self.memo["validation", inp.name] = json.loads((folder / "report.json").read_text())
        return self.memo["validation", inp.name]


@dataclass
class _Result:
    exit_code: int
    stdout: str
    stderr: str
    exception: BaseException | None = None


def max_like(path: Path) -> None:
    """Edit an embedded .gltf as a 3ds Max export: a declared ``KHR_lights`` extension with a
    scene-level object, and every inverse bind matrix's last element float32 0.99999994."""
    import base64

    js = json.loads(path.read_text())
    js.setdefault("extensionsUsed", []).append("KHR_lights")
    js.setdefault("extensions", {})["KHR_lights"] = {
        "lights": [{"type": "ambient", "color": [1.0, 1.0, 1.0]}]}
    js["scenes"][js.get("scene", 0)].setdefault("extensions", {})["KHR_lights"] = {"light": 0}
    buffer = js["buffers"][0]
    data = bytearray(base64.b64decode(buffer["uri"].split(",", 1)[1]))
    acc = js["accessors"][js["skins"][0]["inverseBindMatrices"]]
    start = js["bufferViews"][acc["bufferView"]].get("byteOffset", 0) + acc.get("byteOffset", 0)
    for j in range(acc["count"]):  # MAT4 float32, column-major: element 15 is row 3, column 3
        struct.pack_into("<f", data, start + 64 * j + 60, np.float32(0.99999994))
    buffer["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    path.write_text(json.dumps(js))


def all_positions(rep: dict) -> np.ndarray:
    meshes = [m["positions"] for m in rep["meshes"]]
    if not meshes:
        return np.zeros((len(rep["times"]), 0, 3))
    return np.concatenate(meshes, axis=1)


def gltf_json(path: Path) -> dict:
    """The JSON of a .gltf or .glb (the GLB header and first chunk read per the spec)."""
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        length, kind = struct.unpack_from("<II", data, 12)
        assert kind == 0x4E4F534A, "the first GLB chunk is not JSON"
        return json.loads(data[20:20 + length])
    return json.loads(data)


def triangles(path: Path) -> np.ndarray:
    """(F, 3) vertex indices of every triangle primitive of a .gltf/.glb, numbered as three.js's
    primitives follow one another in node order (every primitive's indices or 0..n-1)."""
    import base64

    js = gltf_json(path)
    data = Path(path).read_bytes()
    blobs = []
    for buf in js.get("buffers", []):
        uri = buf.get("uri")
        if uri is None:  # the GLB's BIN chunk
            length = struct.unpack_from("<I", data, 12)[0]
            blobs.append(data[28 + length:])
        elif uri.startswith("data:"):
            blobs.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            blobs.append((Path(path).parent / uri).read_bytes())
    kinds = {5121: "u1", 5123: "<u2", 5125: "<u4"}
    out, base = [], 0
    for node in js.get("nodes", []):  # three.js's traversal visits meshes in this order here
        if "mesh" not in node:
            continue
        for prim in js["meshes"][node["mesh"]]["primitives"]:
            count = js["accessors"][prim["attributes"]["POSITION"]]["count"]
            if "indices" in prim:
                acc = js["accessors"][prim["indices"]]
                view = js["bufferViews"][acc["bufferView"]]
                offset = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
                idx = np.frombuffer(blobs[view["buffer"]], kinds[acc["componentType"]],
                                    acc["count"], offset).astype(np.int64)
            else:
                idx = np.arange(count)
            out.append(idx.reshape(-1, 3) + base)
            base += count
    return np.concatenate(out)


def bvh_frames(path: Path) -> tuple[int, float]:
    """``Frames:`` and ``Frame Time:`` of a BVH file, read from its text."""
    frames = frame_time = None
    for line in Path(path).read_text().splitlines():
        words = line.split()
        if words[:1] == ["Frames:"]:
            frames = int(words[1])
        elif words[:2] == ["Frame", "Time:"]:
            frame_time = float(words[2])
            break
    assert frames is not None and frame_time is not None, f"{path}: no MOTION header"
    return frames, frame_time


def store_root(tmp_path_factory) -> Path:
    base = tmp_path_factory.getbasetemp()
    # Under pytest-xdist every worker has its own basetemp in one session folder.
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "matrix"
