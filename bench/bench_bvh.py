"""BVH speed (issue #11 target: reading and converting a 60-joint, 20,000-frame BVH in under
2 s).

Usage: ``python bench/bench_bvh.py`` prints a table and writes ``bench/bvh.json``. The file is
generated (random angles, 6 channels on the root, 3 on the other joints, tab-indented, with
End Sites), written to a temporary folder, then timed: parse, read into a rig with its capsule
body, convert (read + write .glb) and, for reference, BVH export. Medians over 3 runs.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from skin2gltf.io.bvh import parse_bvh, read_bvh, write_bvh
from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.io.text import read_text

OUT = Path(__file__).resolve().parent / "bvh.json"
JOINTS, FRAMES, TARGET_S = 60, 20_000, 2.0


def make_bvh(joints: int, frames: int, seed: int = 0) -> str:
    """A random chain-and-branch skeleton with ``joints`` joints and ``frames`` frames."""
    rng = np.random.default_rng(seed)
    parents = [-1] + [int(rng.integers(max(0, j - 4), j)) for j in range(1, joints)]
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        children.setdefault(p, []).append(j)
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        off = " ".join(f"{x:.4f}" for x in rng.uniform(-10, 10, 3))
        chans = ("6 Xposition Yposition Zposition " if j == 0 else "3 ") + \
            "Zrotation Xrotation Yrotation"
        lines.extend([f"{pad}{'ROOT' if j == 0 else 'JOINT'} joint{j}", f"{pad}{{",
                      f"{pad}\tOFFSET {off}", f"{pad}\tCHANNELS {chans}"])
        for c in children.get(j, []):
            emit(c, depth + 1)
        if j not in children:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET 0 5 0", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    width = 3 + 3 * joints
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.008333"]
    values = rng.uniform(-180, 180, (frames, width))
    lines += [" ".join(f"{x:.4f}" for x in row) for row in values]
    return "\n".join(lines) + "\n"


def timed(fn, runs: int = 3) -> dict[str, float]:
    """Median wall-clock and CPU seconds (the CPU time says what the code costs when other jobs
    share the cores; wall time is what a user waits)."""
    wall, cpu = [], []
    for _ in range(runs):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return {"wall": statistics.median(wall), "cpu": statistics.median(cpu)}


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="skin2gltf-bench-bvh-") as tmp:
        src = Path(tmp) / "long.bvh"
        src.write_text(make_bvh(JOINTS, FRAMES))
        glb, bvh = Path(tmp) / "long.glb", Path(tmp) / "again.bvh"
        rig = read_bvh(src)
        cases = {
            "parse": timed(lambda: parse_bvh(read_text(src), str(src))),
            "read_with_body": timed(lambda: read_bvh(src)),
            "convert_to_glb": timed(lambda: write_gltf(read_bvh(src), glb)),
            "write_bvh": timed(lambda: write_bvh(rig, bvh), runs=1),
        }
        size_mb = src.stat().st_size / 1e6
    print(f"{JOINTS} joints x {FRAMES:,} frames ({size_mb:.1f} MB of BVH); target: convert "
          f"under {TARGET_S} s; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"  {'':<16} {'wall s':>7} {'cpu s':>7}")
    for name, t in cases.items():
        print(f"  {name:<16} {t['wall']:7.2f} {t['cpu']:7.2f}")
    ok = cases["convert_to_glb"]["wall"] < TARGET_S
    print("  convert target met" if ok else "  convert target MISSED (wall; see cpu when loaded)")
    OUT.write_text(json.dumps({"joints": JOINTS, "frames": FRAMES, "bvh_megabytes": size_mb,
                               "target_seconds": TARGET_S, "seconds": cases,
                               "load_average": os.getloadavg()[0], "target_met": ok},
                              indent=2) + "\n")


if __name__ == "__main__":
    main()
