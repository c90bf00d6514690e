"""Delivery files: `convert --compress` against gltfpack (npm 1.3.0, pinned in
tests/js/package.json) at its default, `-c` and `-cc`, on the sample characters in
../shared/samples/gltf.

Run by `make bench` (never by the test suite). For each character and each tool setting: the
bytes other than images (the file less the buffer views its images use: both tools copy images
as they are), the total bytes, the worst and 99th-percentile vertex error against the input as
three.js plays both files with its meshopt decoder (tests/helpers/delivery.py: every clip at the
input's key times and midpoints, vertices matched by nearest position since gltfpack reorders and
merges them, as a fraction of the clip's bounding-box diagonal) and the wall time of the whole
command (best of RUNS runs; the machine may be loaded, so the figures are indicative) and its
CPU seconds (user and system, its workers included: a figure that load changes less). The
package's modules are compiled to bytecode first, as an installed package has them: where the
environment sets PYTHONDONTWRITEBYTECODE, every run would otherwise compile every module again
(about 0.1 s a command). The targets are printed beside ours: bytes other than images at most
0.8 of gltfpack -cc's, worst error at most 1e-4, time at most 2 times gltfpack -cc's.
Results go to bench/delivery.json and a table on stdout.
"""

from __future__ import annotations

import compileall
import json
import os
import resource
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# This checkout's package first, then the test helpers (the measurement lives there).
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from helpers.delivery import (  # noqa: E402
    GLTFPACK_MODES,
    have_gltfpack,
    non_image_bytes,
    play_error,
    run_compress,
    run_gltfpack,
)
from helpers.oracles import ensure_node_modules  # noqa: E402

SAMPLES = ROOT.parent / "shared" / "samples" / "gltf"
OUT = ROOT / "bench" / "delivery.json"
RUNS = 3
TARGET_BYTES, TARGET_ERROR, TARGET_TIME = 0.8, 1e-4, 2.0


def _timed(make, src: Path, out: Path) -> tuple[float, float]:
    """``make(src, out)``'s wall seconds and the CPU seconds of the processes it waited for."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    seconds = make(src, out)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return seconds, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure(src: Path, out: Path, make) -> dict:
    runs = [_timed(make, src, out) for _ in range(RUNS)]
    error = play_error(src, out)
    return {"non_image_bytes": non_image_bytes(out), "bytes": out.stat().st_size,
            "worst": error["worst"], "p99": error["p99"],
            "seconds": min(r[0] for r in runs), "cpu_seconds": min(r[1] for r in runs),
            "clips": error["clips"]}


def character(src: Path, tmp: Path) -> dict:
    row: dict = {"input_bytes": src.stat().st_size, "input_non_image_bytes": non_image_bytes(src)}
    for mode in GLTFPACK_MODES:
        row[f"gltfpack_{mode}"] = measure(
            src, tmp / f"{src.stem}.{mode}.glb", lambda s, o, m=mode: run_gltfpack(s, o, m))
    mine = row["ours"] = measure(src, tmp / f"{src.stem}.ours.glb", run_compress)
    cc = row["gltfpack_cc"]
    row["bytes_ratio_vs_cc"] = mine["non_image_bytes"] / cc["non_image_bytes"]
    row["time_ratio_vs_cc"] = mine["seconds"] / cc["seconds"]
    return row


def print_table(results: dict) -> None:
    print("delivery: bytes other than images / total bytes, worst and p99 error vs the input "
          "(three.js, fraction of the diagonal), wall s and CPU s (best of {RUNS})".replace(
              "{RUNS}", str(RUNS)))
    for name, row in results["characters"].items():
        print(f"  {name} (input {row['input_non_image_bytes']:,} / {row['input_bytes']:,} B)")
        for key in ("ours", *(f"gltfpack_{m}" for m in GLTFPACK_MODES)):
            r = row[key]
            print(f"    {key:<17} {r['non_image_bytes']:>9,} / {r['bytes']:>9,} B  worst "
                  f"{r['worst']:.2e}  p99 {r['p99']:.2e}  {r['seconds']:.2f} s "
                  f"(CPU {r['cpu_seconds']:.2f} s)")
        print(f"    ours / gltfpack -cc: bytes {row['bytes_ratio_vs_cc']:.2f} (target <= "
              f"{TARGET_BYTES}), worst {row['ours']['worst']:.2e} (target <= "
              f"{TARGET_ERROR:g}), time {row['time_ratio_vs_cc']:.2f} (target <= "
              f"{TARGET_TIME:g})")


def main() -> None:
    if not have_gltfpack():
        ensure_node_modules()
    if not SAMPLES.is_dir():
        print(f"delivery: skipped, no samples at {SAMPLES}")
        return
    compileall.compile_dir(ROOT / "skin2gltf", quiet=1)  # as installed (see the module)
    load = os.getloadavg()[0]
    results: dict = {"gltfpack": "1.3.0", "load_average": load,
                     "runs": RUNS, "targets": {"bytes_ratio_vs_cc": TARGET_BYTES,
                                               "worst": TARGET_ERROR,
                                               "time_ratio_vs_cc": TARGET_TIME},
                     "characters": {}}
    with tempfile.TemporaryDirectory(prefix="skin2gltf-delivery-") as tmp:
        for src in sorted(SAMPLES.glob("*.gl*")):
            results["characters"][src.stem] = character(src, Path(tmp))
    print_table(results)
    OUT.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
