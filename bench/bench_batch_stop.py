"""How fast `skin2gltf batch` stops: seconds from the signal to its exit (and to the moment the
last holder of its stdout/stderr closes them), for SIGTERM to the run, SIGINT to the run and
SIGINT to its process group (Ctrl-C), sent once the first rig's output appears; and how long
an up-to-date run takes (planning: hashing every source). Writes bench/batch_stop.json.

    .venv/bin/python bench/bench_batch_stop.py [--trials 5]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin2gltf.generate import cylinder  # noqa: E402
from skin2gltf.io.course import write_course_rig  # noqa: E402


def batch(src: Path, dst: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "skin2gltf.cli", "batch", str(src), str(dst),
                             "-j", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, env=env)


def one_stop(src: Path, dst: Path, signum: int, group: bool) -> tuple[float, int]:
    shutil.rmtree(dst, ignore_errors=True)
    proc = batch(src, dst)
    while not list(dst.glob("*.glb")):
        if proc.poll() is not None:
            raise SystemExit(proc.communicate())
        time.sleep(0.001)
    t = time.monotonic()
    if group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    proc.communicate(timeout=60)
    return time.monotonic() - t, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "src", Path(tmp) / "dst"
        src.mkdir()
        rig = cylinder(segments=64, rings=64)
        write_course_rig(src, "rig0", rig.skeleton, rig.meshes[0])
        for k in range(1, 8):
            for suffix in (".obj", ".skeleton"):
                shutil.copyfile(src / f"rig0{suffix}", src / f"rig{k}{suffix}")
        results: dict[str, object] = {}
        for label, signum, group in [("SIGTERM", signal.SIGTERM, False),
                                     ("SIGINT", signal.SIGINT, False),
                                     ("Ctrl-C (SIGINT to the group)", signal.SIGINT, True)]:
            runs = [one_stop(src, dst, signum, group) for _ in range(args.trials)]
            seconds = [s for s, _ in runs]
            results[label] = {"exit": sorted({c for _, c in runs}),
                              "median_s": round(statistics.median(seconds), 3),
                              "max_s": round(max(seconds), 3)}
            print(f"{label}: exit {results[label]['exit']}, signal to exit and pipes closed: "
                  f"median {results[label]['median_s']} s, max {results[label]['max_s']} s")
        shutil.rmtree(dst, ignore_errors=True)
        subprocess.run([sys.executable, "-m", "skin2gltf.cli", "batch", str(src), str(dst), "-q"],
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
        size = sum(p.stat().st_size for p in src.iterdir())
        t = time.monotonic()
        subprocess.run([sys.executable, "-m", "skin2gltf.cli", "batch", str(src), str(dst), "-q"],
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
        results["up-to-date run"] = {"rigs": 8, "source_bytes": size,
                                     "seconds": round(time.monotonic() - t, 3)}
        print(f"up-to-date run of 8 rigs ({size:,} bytes of sources): "
              f"{results['up-to-date run']['seconds']} s")
    (ROOT / "bench" / "batch_stop.json").write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
