"""Deep chains and huge skins through the CLI (issue 27, point 4): time linear in the joints.

Usage: ``python bench/bench_deep.py [--timeout=S] [--out=FILE] [KIND:N[:cmd,cmd] ...]``
prints a table and writes ``bench/deep.json`` (or FILE). Each case is generated in a temporary
folder, one chain of N joints (every joint the child of the one before, the worst case for any
walk to the root):

- ``chain.bvh``: a nested BVH (N nested JOINT blocks, 2 frames),
- ``chain.obj`` + ``chain.skeleton``: the course format, a triangle weighted to the root,
- ``chain.glb``: a glTF whose one skin has all N joints, a two-key root clip.

and run through ``convert``, ``inspect``, ``bake`` and ``preview --mode skeleton`` (64x48), or
the commands named, in a fresh process each: CPU and wall-clock seconds of one run (the cases
are long), ``"> T"`` past the timeout (``--code=DIR`` times another checkout's CLI on the same
inputs). The default cases are the issue's (10,000-joint BVH,
100,000-joint .skeleton, 1,000,000-joint skin) and each at a quarter of the size: linear time
shows as a ratio near 4, quadratic as 16. docs/limits.md ("Deep hierarchies take linear time")
quotes these.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "deep.json"
COMMANDS = {
    "convert": ["convert", "{src}", "-o", "{dir}/out.glb"],
    "inspect": ["inspect", "{src}"],
    "bake": ["bake", "{src}", "-o", "{dir}/out.npz"],
    "preview": ["preview", "{src}", "-o", "{dir}/out.png", "--mode", "skeleton",
                "--size", "64x48"],
}


def chain_bvh(n: int) -> str:
    """A BVH of ``n`` nested joints, each 0.01 above its parent, and 2 frames of zeros."""
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for j in range(1, n):
        lines += [f"JOINT j{j}", "{", "OFFSET 0 0.01 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 0.01 0", "}"] + ["}"] * n
    frame = " ".join(["0"] * (6 + 3 * (n - 1)))
    lines += ["MOTION", "Frames: 2", "Frame Time: 0.0333333", frame, frame]
    return "\n".join(lines) + "\n"


def chain_course(folder: Path, n: int) -> Path:
    """``chain.obj`` (one triangle on the root) and its ``chain.skeleton`` of ``n`` joints."""
    (folder / "chain.skeleton").write_text(
        "".join(f"{j - 1} 0 0 0.001 0 0 0 1\n" for j in range(n)))
    obj = folder / "chain.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nsk 0 1\nsk 0 1\nsk 0 1\n")
    return obj


def chain_glb(path: Path, n: int) -> Path:
    """A GLB with one skin of ``n`` chained joints, a triangle on the root, a root clip."""
    from skin2gltf.io.gltf_write import write_gltf
    from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin
    from skin2gltf.skinning import bind_inverses

    parents = np.arange(n) - 1
    t = np.zeros((n, 3))
    t[1:, 1] = 0.001
    sk = Skeleton([f"j{j}" for j in range(n)], parents, t, np.tile([0.0, 0, 0, 1], (n, 1)))
    tri = Mesh("tri", np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]),
               np.zeros((3, 1), dtype=np.int64), np.ones((3, 1)))
    clip = Animation("move", [Channel(0, "translation", np.array([0.0, 1.0]),
                                      np.array([[0.0, 0, 0], [0, 1, 0]]))])
    rig = Rig("chain", sk, [Skin(np.arange(n), bind_inverses(sk))], [tri], [clip])
    write_gltf(rig, path)
    return path


#: Where the timed CLI's code is (``--code=DIR``: an older checkout, for the "before" column);
#: the inputs are always made by this checkout.
CODE = str(Path(__file__).resolve().parents[1])


def run(args: list[str], timeout: float) -> dict[str, float] | str:
    """Wall-clock and CPU seconds (user + system, of the child) of one CLI run in a fresh
    process: the CPU time says what the code costs when other jobs share the machine.
    ``"> T"`` past the timeout, ``"refused"`` for an ``Error:`` (exit 2), else ``"failed"``."""
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa", "PYTHONPATH": CODE}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    try:
        # Run from elsewhere: ``-m`` puts the working folder first on the path.
        done = subprocess.run([sys.executable, "-m", "skin2gltf.cli", *args],
                              capture_output=True, text=True, timeout=timeout, env=env,
                              cwd=tempfile.gettempdir())
    except subprocess.TimeoutExpired:
        return f"> {timeout:g}"
    took = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        print(f"  {' '.join(args[:2])}: {done.stderr.strip()[-300:]}", flush=True)
        return "refused" if done.returncode == 2 and "Error: " in done.stderr else "failed"
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": round(took, 2), "cpu": round(cpu, 2)}


def _shown(v: dict[str, float] | str) -> str:
    return v if isinstance(v, str) else f"{v['cpu']:.2f} cpu / {v['wall']:.2f} wall"


MAKERS = {
    "bvh": lambda d, n: _write(d / "chain.bvh", chain_bvh(n)),
    "skeleton": chain_course,
    "glb": lambda d, n: chain_glb(d / "chain.glb", n),
}


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def main(cases: list[tuple[str, int, list[str]]], timeout: float) -> dict:
    results: dict = {"timeout_seconds": timeout, "code": CODE, "seconds": {}}
    for kind, n, commands in cases:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            src = MAKERS[kind](d, n)
            row = {}
            for name in commands:
                row[name] = run([a.format(src=src, dir=d) for a in COMMANDS[name]], timeout)
            results["seconds"][f"{kind} {n}"] = row
            print(f"{kind:9s} {n:>10,}  " + "  ".join(f"{k} {_shown(v)}"
                                                       for k, v in row.items()), flush=True)
    results["load_average"] = os.getloadavg()[0]
    return results


def parse_case(text: str) -> tuple[str, int, list[str]]:
    """``KIND:N`` or ``KIND:N:cmd,cmd`` (KIND bvh, skeleton or glb)."""
    kind, n, *rest = text.split(":")
    return kind, int(n), rest[0].split(",") if rest else list(COMMANDS)


#: The issue's cases: a 10,000-joint nested BVH, a 100,000-joint .skeleton chain, and a
#: 999,999-joint skin (1,000,000 nodes with the mesh's, the limit; its preview would pose 48
#: frames of a million nodes, which the limits refuse).
DEFAULT_CASES = ["bvh:10000", "skeleton:100000", "glb:999999:convert,inspect,bake",
                 "bvh:2500", "skeleton:25000", "glb:250000"]


if __name__ == "__main__":
    options = {"timeout": "900", "out": str(OUT), "code": CODE}
    cases = []
    for a in sys.argv[1:]:
        if a.startswith("--") and "=" in a:
            options[a[2:].split("=", 1)[0]] = a.split("=", 1)[1]
        else:
            cases.append(parse_case(a))
    CODE = str(Path(options["code"]).resolve())
    result = main(cases or [parse_case(c) for c in DEFAULT_CASES], float(options["timeout"]))
    Path(options["out"]).write_text(json.dumps(result, indent=2) + "\n")
