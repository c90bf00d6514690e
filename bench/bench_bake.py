"""Benchmark of the bake kernel against the memory floor and a straightforward numpy bake.

Usage::

    python bench/bench_bake.py            # the cases below; table + bench/results.json
    python bench/bench_bake.py --memory   # also: 1,000,000-vertex cylinder, 1,000 frames to
                                          # .pc2 (12 GB, in a temporary folder, then deleted),
                                          # peak resident memory of that bake

What is measured, per case (V vertices, K influences, J joints, F frames):

* ``seconds``: :meth:`skin2gltf.fastskin.Blender.into` writing all F x V x 3 float32 positions
  into a preallocated, already touched array, from float64 (F, J, 4, 4) skinning matrices. The
  skin is prepared once (``Blender(...)``, O(V K), independent of F), as a bake does;
  ``setup_seconds`` is that preparation, ``one_shot_seconds`` the same call through ``lbs_into``.
* ``floor_seconds``: writing the same number of bytes into the same array in the same process.
  The kernel's only unavoidable memory traffic is that write: its inputs (V K 16 bytes of weighted
  rest points, J F 48 bytes of matrices) are a few per cent of it. So the floor is the fastest of
  three plain writes of the whole array: ``out.fill(c)`` (numpy, one thread), ``np.copyto(out,
  src)`` (memcpy, one thread; its non-temporal stores often beat fill although it also reads the
  bytes) and the same copy split between as many threads as the kernel uses. Taking the fastest
  makes the ratio as unflattering as we can make it.
* ``naive_seconds``: per frame, numpy gathers each vertex's K matrices, applies them to the rest
  point and sums them with the weights, in float32 like the kernel (``einsum``; the fastest of
  the straightforward forms we tried, ``matmul`` and broadcasting were 2-3x slower).

Every time is the median of ``--runs`` (at least 5; more for short cases, up to about a second
per function) after one warm-up; the kernel and the floor's writes take turns run after run, so
that load from other processes on a shared machine hits both alike. No timed path calls
BLAS, so OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE do not matter here and are left as they are.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin2gltf import fastskin, quat, transforms  # noqa: E402

CASES = [
    {"name": "quick", "vertices": 20_000, "influences": 4, "joints": 32, "frames": 60},
    {"name": "target", "vertices": 100_000, "influences": 4, "joints": 64, "frames": 240},
    {
        "name": "target+normals",
        "vertices": 100_000,
        "influences": 4,
        "joints": 64,
        "frames": 240,
        "normals": True,
    },
]
RESULTS = ROOT / "bench" / "results.json"


def median_time(fn, runs: int) -> float:
    return interleaved_medians({"fn": fn}, runs)["fn"]


def interleaved_medians(fns: dict, runs: int, min_seconds: float = 1.0) -> dict[str, float]:
    """Median time of each function, the functions taking turns run after run.

    Taking turns means a burst of load from another process slows all of them alike, so the
    ratios stay fair on a shared machine. Short functions get more runs (up to 200), until each
    has run for about ``min_seconds``, so that their medians are stable too.
    """
    first = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        fn()  # warm-up: compilation (or loading numba's cache), first touch of pages
        first[name] = time.perf_counter() - t0
    slowest = max(first.values())
    runs = max(runs, min(200, int(min_seconds / max(slowest, 1e-6))))
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(t) for name, t in times.items()}


def random_case(v: int, k: int, j: int, f: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(v, 3))
    n = rng.normal(size=(v, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    joints = rng.integers(0, j, size=(v, k))
    w = rng.random((v, k)) + 0.05
    w /= w.sum(axis=1, keepdims=True)
    q = quat.normalize(rng.normal(size=(f, j, 4)))
    t = rng.normal(size=(f, j, 3))
    mats = transforms.matrix_from_trs(t, q, np.ones((f, j, 3)))
    return p, n, joints, w, mats


def naive_bake(out, p, joints, w, mats, normals_in=None, normals_out=None) -> None:
    """Per frame: gather each vertex's matrices, apply them, sum with the weights."""
    s32 = mats[:, :, :3, :].astype(np.float32)
    ph = np.concatenate([p, np.ones((p.shape[0], 1))], axis=1).astype(np.float32)
    w32 = w.astype(np.float32)
    n32 = None if normals_in is None else normals_in.astype(np.float32)
    for f in range(s32.shape[0]):
        g = s32[f][joints]  # (V, K, 3, 4)
        out[f] = np.einsum("vk,vki->vi", w32, np.einsum("vkij,vj->vki", g, ph))
        if n32 is not None:
            nb = np.einsum("vk,vki->vi", w32, np.einsum("vkij,vj->vki", g[..., :3], n32))
            normals_out[f] = nb / np.linalg.norm(nb, axis=1, keepdims=True)


def threaded_copy(dst: np.ndarray, src: np.ndarray, threads: int) -> None:
    parts = np.array_split(np.arange(dst.shape[0]), threads)
    workers = [
        threading.Thread(target=np.copyto, args=(dst[a[0] : a[-1] + 1], src[a[0] : a[-1] + 1]))
        for a in parts
        if a.size
    ]
    for w in workers:
        w.start()
    for w in workers:
        w.join()


def floor_writes(arrays: list[np.ndarray]) -> dict:
    """Plain writes of every byte of ``arrays`` (see the module docstring), by name."""
    sources = [np.ones_like(a) for a in arrays]
    threads = fastskin.thread_count()

    def fill() -> None:
        for a in arrays:
            a.fill(1.0)

    def copy() -> None:
        for a, s in zip(arrays, sources, strict=True):
            np.copyto(a, s)

    def copy_threads() -> None:
        for a, s in zip(arrays, sources, strict=True):
            threaded_copy(a, s, threads)

    return {"fill": fill, "copy": copy, f"copy_{threads}_threads": copy_threads}


def run_case(case: dict, runs: int, naive_runs: int) -> dict:
    v, k, j, f = case["vertices"], case["influences"], case["joints"], case["frames"]
    with_normals = bool(case.get("normals"))
    p, n, joints, w, mats = random_case(v, k, j, f)
    out = np.zeros((f, v, 3), dtype=np.float32)
    nout = np.zeros_like(out) if with_normals else None
    normals_in = n if with_normals else None
    blender = fastskin.Blender(p, joints, w, normals_in)
    setup = median_time(lambda: fastskin.Blender(p, joints, w, normals_in), runs)
    one_shot = median_time(
        lambda: fastskin.lbs_into(out, p, joints, w, mats, normals_in, nout), runs
    )
    # The kernel and the floor's writes take turns, into the same arrays.
    fns = {"kernel": lambda: blender.into(out, mats, nout)}
    fns.update(floor_writes([out] if nout is None else [out, nout]))
    medians = interleaved_medians(fns, runs)
    seconds = medians.pop("kernel")
    floors = medians
    floor = min(floors.values())
    blender.into(out, mats, nout)
    fast = out.copy()
    naive = median_time(lambda: naive_bake(out, p, joints, w, mats, normals_in, nout), naive_runs)
    # Same answer, or the comparison means nothing.
    scale = float(np.abs(fast).max())
    assert np.abs(out - fast).max() <= 1e-5 * scale, "naive and fast bakes differ"
    row = {
        "name": case["name"],
        "vertices": v,
        "joints": j,
        "influences": k,
        "frames": f,
        "normals": with_normals,
        "seconds": seconds,
        "floor_seconds": floor,
        "ratio_to_floor": seconds / floor,
        "naive_seconds": naive,
        "speedup_vs_naive": naive / seconds,
        "bytes": int(out.nbytes * (2 if with_normals else 1)),
        "setup_seconds": setup,
        "one_shot_seconds": one_shot,
        "floors": floors,
        "min_runs": runs,
        "naive_runs": naive_runs,
    }
    return row


def print_table(rows: list[dict]) -> None:
    head = (
        f"{'case':<16}{'V':>9}{'K':>3}{'J':>4}{'F':>5} {'MB':>6} {'fast s':>8} {'floor s':>8} "
        f"{'x floor':>8} {'naive s':>8} {'speedup':>8}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['name']:<16}{r['vertices']:>9}{r['influences']:>3}{r['joints']:>4}"
            f"{r['frames']:>5} {r['bytes'] / 1e6:>6.0f} {r['seconds']:>8.4f} "
            f"{r['floor_seconds']:>8.4f} {r['ratio_to_floor']:>8.2f} {r['naive_seconds']:>8.3f} "
            f"{r['speedup_vs_naive']:>8.1f}"
        )


# --- memory: a bake larger than memory ----------------------------------------------------------

MEMORY_CASE = {"vertices": 1_000_000, "frames": 1000}


def memory_child(path: str) -> None:
    """Run in a subprocess: build a 1M-vertex cylinder and bake 1000 frames to ``path``."""
    from skin2gltf import generate, skinning
    from skin2gltf.io import caches

    t0 = time.perf_counter()
    rig = generate.cylinder(segments=1000, rings=1000, caps=False)
    anim = rig.animation(None)
    fps = (MEMORY_CASE["frames"] - 1) / anim.duration
    times = skinning.clip_times(anim, fps)
    assert caches.vertex_count(rig) == MEMORY_CASE["vertices"], caches.vertex_count(rig)
    assert times.shape[0] == MEMORY_CASE["frames"], times.shape
    t1 = time.perf_counter()
    caches.bake_cache(rig, anim, times, path, fps=fps)
    t2 = time.perf_counter()
    print(
        json.dumps(
            {
                "peak_rss_bytes": peak_rss_bytes(),
                "rig_seconds": t1 - t0,
                "bake_seconds": t2 - t1,
                "bytes": os.path.getsize(path),
            }
        )
    )


def peak_rss_bytes() -> int:
    """This process's peak resident memory since it started its program (``VmHWM``).

    Not ``getrusage().ru_maxrss``: Linux carries the parent's resident size at fork over exec
    into it, so a child of a big benchmark process would report the parent's memory.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def run_memory(folder: str | None) -> dict:
    tmp = tempfile.mkdtemp(prefix="skin2gltf-bench-", dir=folder)
    try:
        path = os.path.join(tmp, "cylinder_1M.pc2")
        need = 32 + MEMORY_CASE["vertices"] * MEMORY_CASE["frames"] * 12
        free = shutil.disk_usage(tmp).free
        if free < need * 1.1:
            raise SystemExit(
                f"--memory: needs {need / 1e9:.1f} GB free in {tmp}, has {free / 1e9:.1f} GB"
            )
        proc = subprocess.run(
            [sys.executable, __file__, "--memory-child", path],
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0:
            raise SystemExit(f"memory bake failed:\n{proc.stderr}")
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        with open(path, "rb") as fh:
            head = fh.read(32)
        result["header_ok"] = head[:12] == b"POINTCACHE2\0"
        result["expected_bytes"] = need
        return result
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="timed runs per measurement (>= 5)")
    ap.add_argument("--naive-runs", type=int, default=5, help="timed runs of the naive bake")
    ap.add_argument("--quick", action="store_true", help="only the quick case")
    ap.add_argument("--case", action="append", help="run only this case (repeatable)")
    ap.add_argument("--memory", action="store_true", help="also the 12 GB .pc2 memory check")
    ap.add_argument("--memory-dir", default=None, help="folder for the 12 GB file")
    ap.add_argument("--memory-child", help=argparse.SUPPRESS)
    ap.add_argument("--output", type=Path, default=RESULTS, help="results JSON")
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    runs, naive_runs = max(5, args.runs), max(5, args.naive_runs)
    print(
        f"skin2gltf bake benchmark: kernel={fastskin.backend()}, "
        f"threads={fastskin.thread_count()}, {platform.processor() or platform.machine()}, "
        f"numpy {np.__version__}"
    )
    cases = CASES[:1] if args.quick else CASES
    if args.case:
        cases = [c for c in CASES if c["name"] in args.case]
        if not cases:
            ap.error(f"--case: none of {args.case}; cases are {[c['name'] for c in CASES]}")
    rows = []
    for case in cases:
        rows.append(run_case(case, runs, naive_runs))
        print(f"  {case['name']}: done", flush=True)
    print_table(rows)
    result: dict = {"cases": rows}
    if args.memory:
        mem = run_memory(args.memory_dir)
        result["memory"] = mem
        print(
            f"memory: 1,000,000 vertices x 1,000 frames to .pc2, {mem['bytes'] / 1e9:.1f} GB in "
            f"{mem['bake_seconds']:.1f} s: peak RSS {mem['peak_rss_bytes'] / 2**20:.0f} MiB"
        )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
