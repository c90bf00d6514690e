"""Independent JavaScript oracles for the test suite.

Two programs under ``tests/js`` judge what skin2gltf writes, with code that is not ours:

* ``validate.mjs`` runs the Khronos glTF-Validator (npm ``gltf-validator``);
* ``replay.mjs`` loads the file with three.js's ``GLTFLoader``, plays a clip with three's
  ``AnimationMixer`` and reports every vertex's world position as three renders it (morph targets,
  then skinning, then the mesh's ``matrixWorld``);
* ``replay_babylon.mjs`` does the same with Babylon.js (``@babylonjs/loaders`` glTF loader in a
  headless ``NullEngine``, CPU skinning), in the same output format: ``replay(..., engine=
  "babylon")``. Every test that replays a file in three.js replays it in Babylon.js too
  (parametrised over :data:`ENGINES`).

Their npm packages are pinned in ``tests/js/package.json``. Nothing here ever skips: a missing
``node`` or a failed ``npm install`` raises :class:`OracleError`, so a broken set-up fails the
tests loudly instead of hiding them.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

JS_DIR = Path(__file__).resolve().parents[1] / "js"
NODE_TIMEOUT_S = 600

PathLike = str | os.PathLike[str]


class OracleError(RuntimeError):
    """The oracle could not run (no node, npm install failed, a script crashed)."""


def _pinned_versions() -> dict[str, str]:
    package = json.loads((JS_DIR / "package.json").read_text(encoding="utf-8"))
    return dict(package["dependencies"])


def _installed_version(modules: Path, name: str) -> str | None:
    manifest = modules / name / "package.json"
    if not manifest.is_file():
        return None
    return str(json.loads(manifest.read_text(encoding="utf-8")).get("version"))


def _modules_ok(modules: Path) -> bool:
    return all(_installed_version(modules, n) == v for n, v in _pinned_versions().items())


@functools.cache
def node_executable() -> str:
    """Path of ``node``; raises :class:`OracleError` if it is not on ``PATH``."""
    node = shutil.which("node")
    if node is None:
        raise OracleError("`node` is not on PATH: the JavaScript oracles need Node.js (>= 18)")
    return node


@functools.cache
def ensure_node_modules() -> Path:
    """Make sure ``tests/js/node_modules`` holds the pinned packages; return its path.

    Runs ``npm install --no-package-lock`` in ``tests/js`` when a package is missing or at another
    version than pinned (under a file lock, so parallel pytest workers install once). Raises
    :class:`OracleError` when node/npm are missing or the install fails; never skips.
    """
    node_executable()
    modules = JS_DIR / "node_modules"
    if _modules_ok(modules):
        return modules
    npm = shutil.which("npm")
    if npm is None:
        raise OracleError("`npm` is not on PATH: cannot install the JavaScript oracles' packages")
    key = hashlib.sha256(str(JS_DIR).encode()).hexdigest()[:16]
    lock_path = Path(tempfile.gettempdir()) / f"skin2gltf-oracles-{key}.lock"
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not _modules_ok(modules):
            proc = subprocess.run(
                [npm, "install", "--no-package-lock", "--no-audit", "--no-fund"],
                cwd=JS_DIR,
                capture_output=True,
                text=True,
                timeout=NODE_TIMEOUT_S,
                check=False,
            )
            if proc.returncode != 0 or not _modules_ok(modules):
                raise OracleError(
                    f"npm install in {JS_DIR} failed (exit {proc.returncode}):\n"
                    f"{proc.stdout}\n{proc.stderr}"
                )
    return modules


def _run_script(script: str, args: Sequence[str]) -> str:
    ensure_node_modules()
    cmd = [node_executable(), str(JS_DIR / script), *args]
    proc = subprocess.run(
        cmd, cwd=JS_DIR, capture_output=True, text=True, timeout=NODE_TIMEOUT_S, check=False
    )
    if proc.returncode != 0:
        raise OracleError(
            f"{script} failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stderr.strip()}"
        )
    return proc.stdout


# --- Khronos glTF-Validator ----------------------------------------------------------------------

SEVERITY_NAMES = {0: "error", 1: "warning", 2: "info", 3: "hint"}


def validate(paths: PathLike | Iterable[PathLike]) -> list[dict[str, Any]]:
    """Validate .gltf/.glb files; one report dict per file, in order.

    Each dict has ``file``, ``numErrors``, ``numWarnings``, ``numInfos``, ``numHints``,
    ``truncated``, ``messages`` (every issue: ``code``, ``severity`` 0-3, ``pointer``,
    ``message``) and ``info`` (the validator's asset summary, e.g. ``info["resources"]``).
    External buffers and images are read relative to each file's folder.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    files = [str(Path(p).resolve()) for p in paths]
    if not files:
        return []
    reports = json.loads(_run_script("validate.mjs", files))
    assert isinstance(reports, list) and len(reports) == len(files)
    return reports


def format_messages(report: dict[str, Any], max_severity: int = 3) -> str:
    """Human-readable lines for the report's messages of severity <= ``max_severity``."""
    lines = [
        f"  [{SEVERITY_NAMES.get(m['severity'], m['severity'])}] {m['code']} "
        f"at {m.get('pointer')}: {m['message']}"
        for m in report["messages"]
        if m["severity"] <= max_severity
    ]
    return "\n".join(lines) if lines else "  (no messages)"


def assert_valid(path: PathLike, ignore: Iterable[str] = ()) -> dict[str, Any]:
    """Assert the validator finds no error and no warning in ``path``; return its report.

    ``ignore``: issue codes that are tolerated (say why at the call site).
    """
    ignored = set(ignore)
    report = validate(path)[0]
    bad = [m for m in report["messages"] if m["severity"] <= 1 and m["code"] not in ignored]
    counted = report["numErrors"] + report["numWarnings"]
    tolerated = sum(1 for m in report["messages"] if m["severity"] <= 1 and m["code"] in ignored)
    assert not bad and counted == tolerated, (
        f"glTF-Validator: {report['numErrors']} error(s), {report['numWarnings']} warning(s) "
        f"in {path}:\n{format_messages(report, max_severity=1)}"
    )
    return report


# --- three.js and Babylon.js replay -------------------------------------------------------------

ENGINES = ("three", "babylon")
_SCRIPTS = {"three": "replay.mjs", "babylon": "replay_babylon.mjs"}


def replay(
    path: PathLike,
    times: Sequence[float] | np.ndarray,
    clip: str | int | None = None,
    *,
    nodes: bool = False,
    normals: bool = False,
    engine: str = "three",
) -> dict[str, Any]:
    """Play ``clip`` of ``path`` in three.js (or Babylon.js); return world-space vertex positions.

    ``engine``: ``"three"`` or ``"babylon"`` (one of :data:`ENGINES`); ``nodes=True`` is three's
    only. Babylon's entries have the same keys (meshes in three's traversal order) plus
    ``'bone_influencers'``: how many joints a vertex Babylon reads (4, or 8 with ``JOINTS_1``).

    ``clip``: a clip name (three's: the glTF animation name, or ``"animation_<i>"`` when unnamed),
    an animation index, or None for the first clip. A file without animation gives its rest pose
    at every time. Times at or past the clip's end give its last key, times before its start its
    first key.

    Returns ``{'clip': str | None, 'clip_index': int | None, 'duration': float,
    'times': ndarray (T,), 'meshes': [...]}`` with one mesh entry per glTF primitive in the default
    scene (three's traversal order): ``{'name', 'node', 'mesh', 'primitive', 'is_skinned',
    'vertex_count', 'morph_target_count', 'positions': ndarray (T, V, 3) float64}``; vertex ``i``
    is element ``i`` of the primitive's POSITION accessor. With ``nodes=True`` also
    ``'nodes': {gltf_node_index: ndarray (T, 4, 4)}``, each node's world matrix (row-major, so
    ``M @ [x, y, z, 1]``). With ``normals=True`` (Babylon's only) also ``'normals'``: (T, V, 3)
    unit skinned normals in world space.
    """
    times_arr = np.asarray(times, dtype=np.float64).reshape(-1)
    args = [str(Path(path).resolve()), "--times", ",".join(repr(float(t)) for t in times_arr)]
    if isinstance(clip, str):
        args += ["--clip", clip]
    elif clip is not None:
        args += ["--clip-index", str(int(clip))]
    if nodes:
        if engine != "three":
            raise ValueError("replay(nodes=True) is three.js's only")
        args.append("--nodes")
    if normals:
        if engine != "babylon":
            raise ValueError("replay(normals=True) is Babylon.js's only")
        args.append("--normals")
    with tempfile.TemporaryDirectory(prefix="skin2gltf-replay-") as tmp:
        bin_path = Path(tmp) / "positions.bin"
        out = json.loads(_run_script(_SCRIPTS[engine], [*args, "--bin", str(bin_path)]))
        raw = np.fromfile(bin_path, dtype="<f8") if bin_path.stat().st_size else np.zeros(0)
    meshes = []
    for m in out["meshes"]:
        t_count, v_count, _ = m["shape"]
        start = m["binOffset"] // 8
        positions = raw[start : start + t_count * v_count * 3].reshape(t_count, v_count, 3)
        meshes.append(
            {
                "name": m["name"],
                "node": m["node"],
                "mesh": m["mesh"],
                "primitive": m["primitive"],
                "is_skinned": m["isSkinned"],
                "vertex_count": m["vertexCount"],
                "morph_target_count": m["morphTargetCount"],
                "positions": positions.astype(np.float64, copy=True),
            }
        )
        if "normalsOffset" in m:
            start = m["normalsOffset"] // 8
            meshes[-1]["normals"] = raw[start : start + t_count * v_count * 3].reshape(
                t_count, v_count, 3).astype(np.float64, copy=True)
        if "numBoneInfluencers" in m:
            meshes[-1]["bone_influencers"] = m["numBoneInfluencers"]
    result: dict[str, Any] = {
        "clip": out["clip"],
        "clip_index": out["clipIndex"],
        "duration": float(out["duration"]),
        "times": np.asarray(out["times"], dtype=np.float64),
        "meshes": meshes,
    }
    if nodes:
        # three's Matrix4.elements are column-major: transpose to row-major.
        result["nodes"] = {
            n["index"]: np.asarray(n["world"], dtype=np.float64).reshape(-1, 4, 4).swapaxes(1, 2)
            for n in out["nodes"]
        }
    return result


def replay_info(path: PathLike) -> dict[str, Any]:
    """three.js's view of the file without playing it (``replay.mjs --info``, raw JSON).

    ``{'animations': [{'index', 'name', 'duration', 'tracks': [{'name', 'type', 'interpolation',
    'timesLength', 'valuesLength'}]}], 'meshes': [{'name', 'node', 'mesh', 'primitive',
    'vertexCount', 'isSkinned', 'boneCount', 'morphTargetCount', 'bindMode', 'bindMatrix',
    'matrixWorld'}]}`` (matrices column-major, as three's ``Matrix4.elements``).
    """
    return json.loads(_run_script("replay.mjs", [str(Path(path).resolve()), "--info"]))
