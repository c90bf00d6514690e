"""``convert --simplify 1e-4`` per sample character (issue #26 target: under 2 s each, every
clip).

Usage: ``python bench/bench_simplify.py [--runs N]`` prints a table and writes
``bench/simplify.json``. Each sample character (the glTF samples in ``../shared/samples/gltf``
and the BVH captures in ``../shared/samples/bvh``, each with its capsule body) is converted by
the command as a user runs it (``skin2gltf convert IN -o OUT.glb --simplify 1e-4``, a fresh
process: start-up, reading, simplifying every clip, writing), best of N runs (default 3; the
best, since other jobs on the machine only ever add time), with the CPU seconds of the process
and its workers. The simplification alone (``simplify_rig`` in this process, serial and with
the clips in parallel) is timed too, best of N, and gives the keys, bytes and worst errors.
Absent samples are left out with a note.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from skin2gltf.io.load import load_rig
from skin2gltf.simplify import simplify_rig
from skin2gltf.workers import cpu_count, parallel_map

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SKIN2GLTF_SHARED", ROOT.parent / "shared")) / "samples"
OUT = Path(__file__).resolve().parent / "simplify.json"
TOL, TARGET_S = 1e-4, 2.0
SAMPLES = ["gltf/CesiumMan.glb", "gltf/Fox.glb", "gltf/RobotExpressive.glb",
           "gltf/RiggedSimple.gltf", "gltf/SimpleSkin.gltf", "bvh/mixamo_freebvh.bvh",
           "bvh/mocapbank.bvh"]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def command_seconds(src: Path, out: Path, runs: int) -> tuple[float, float]:
    """Best wall seconds of the convert command, and the CPU seconds of that run."""
    best = (float("inf"), 0.0)
    cmd = [sys.executable, "-m", "skin2gltf.cli", "convert", str(src), "-o", str(out),
           "--simplify", str(TOL)]
    for _ in range(runs):
        cpu, start = _children_cpu(), time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        best = min(best, (time.perf_counter() - start, _children_cpu() - cpu))
    return best


def library_seconds(rig, runs: int, parallel: bool) -> tuple[float, list]:
    best, reports = float("inf"), []
    for _ in range(runs):
        start = time.perf_counter()
        _, reports = simplify_rig(rig, TOL, map_clips=parallel_map if parallel else None)
        best = min(best, time.perf_counter() - start)
    return best, reports


def measure(name: str, src: Path, runs: int, tmp: Path) -> dict:
    rig = load_rig(src)
    wall, cpu = command_seconds(src, tmp / (src.stem + ".glb"), runs)
    serial, reports = library_seconds(rig, runs, False)
    parallel, _ = library_seconds(rig, runs, True)
    worst = max((r.measured / r.diagonal for r in reports if r.diagonal > 0), default=0.0)
    return {"sample": name, "clips": len(reports),
            "keys_before": sum(r.keys_before for r in reports),
            "keys_after": sum(r.keys_after for r in reports),
            "bytes_before": sum(r.bytes_before for r in reports),
            "bytes_after": sum(r.bytes_after for r in reports),
            "worst_error": worst, "command_wall": wall, "command_cpu": cpu,
            "simplify_serial": serial, "simplify_parallel": parallel,
            "ratio_to_target": wall / TARGET_S}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    runs = parser.parse_args().runs
    rows = []
    with tempfile.TemporaryDirectory(prefix="skin2gltf-bench-simplify-") as tmp:
        for name in SAMPLES:
            src = SHARED / name
            if not src.is_file():
                print(f"  (no {src}: left out)")
                continue
            rows.append(measure(Path(name).name, src, runs, Path(tmp)))
    print(f"convert --simplify {TOL:g}, per sample character, best of {runs}; target: under "
          f"{TARGET_S:g} s; load average {os.getloadavg()[0]:.1f}, {cpu_count()} CPUs")
    head = (f"  {'sample':<22} {'clips':>5} {'keys before':>11} {'after':>7} {'bytes before':>12}"
            f" {'after':>7} {'worst err':>9} {'convert s':>9} {'cpu s':>6} {'simplify s':>10}"
            f" {'parallel s':>10} {'x target':>8}")
    print(head)
    for r in rows:
        print(f"  {r['sample']:<22} {r['clips']:>5} {r['keys_before']:>11,} {r['keys_after']:>7,}"
              f" {r['bytes_before']:>12,} {r['bytes_after']:>7,} {r['worst_error']:>9.3g}"
              f" {r['command_wall']:>9.2f} {r['command_cpu']:>6.2f} {r['simplify_serial']:>10.2f}"
              f" {r['simplify_parallel']:>10.2f} {r['ratio_to_target']:>8.2f}")
    OUT.write_text(json.dumps({"tolerance": TOL, "target_seconds": TARGET_S, "runs": runs,
                               "load_average": os.getloadavg()[0], "cpus": cpu_count(),
                               "samples": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
