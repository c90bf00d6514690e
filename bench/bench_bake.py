"""Benchmark of the bake kernel against the memory floor, a straightforward numpy bake and
Blender's Armature modifier.

Usage::

    python bench/bench_bake.py            # the cases below; table + bench/results.json
    python bench/bench_bake.py --memory   # also: 1,000,000-vertex cylinder, 1,000 frames to
                                          # .pc2 (12 GB, in a temporary folder, then deleted),
                                          # peak resident memory of that bake
    python bench/bench_bake.py --methods-only --methods-case target   # only the DQS/CoR rows
                                          # of the target case (``character``: CesiumMan's)

What is measured, per case (V vertices, K influences, J joints, F frames):

* ``seconds``: :meth:`skin2gltf.fastskin.Blender.into` writing all F x V x 3 float32 positions
  (and normals) into a preallocated, already touched array, from float64 (F, J, 4, 4) skinning
  matrices, on numba's default thread count. The skin is prepared once (``Blender(...)``,
  O(V K), independent of F), as a bake does; ``setup_seconds`` is that preparation,
  ``one_shot_seconds`` both together.
* ``floor_seconds``: writing the same number of bytes into the same arrays in the same process.
  The kernel's only unavoidable memory traffic is that write: its inputs (V K 20 bytes of
  weighted rest points, J F 48 bytes of matrices) are a few per cent of it. So the floor is the
  fastest of three plain writes of the whole array: ``out.fill(c)`` (numpy, one thread),
  ``np.copyto(out, src)`` (memcpy, one thread; its non-temporal stores often beat fill although
  it also reads the bytes) and the same copy split between two threads. Taking the fastest
  makes the ratio as unflattering as we can make it.
* ``naive_seconds``: per frame, numpy gathers each vertex's K matrices, applies them to the rest
  point and sums them with the weights, in float32 like the kernel (``einsum``; the fastest of
  the straightforward forms we tried, ``matmul`` and broadcasting were 2-3x slower).
* ``blender_seconds`` (when ``.venv-blender`` exists, ``make blender-env``): Blender 5.0.1's
  Armature modifier baking the same arrays in a separate process (bench/blender_bake.py: vertex
  groups, J bones, an action with one LINEAR key per frame; every frame evaluated through the
  depsgraph and its coordinates read with ``foreach_get``, 2 threads). Its result is compared
  with the kernel's on three frames (``blender_max_abs_diff``). Blender does not blend normals
  (it recomputes them from faces, which these point clouds lack), so the normals case's peer
  figure is the same positions bake, which flatters Blender.
* ``width``: the kernel's vector width (frames per SIMD vector: 16 with AVX-512, 8 with AVX2, 4
  elsewhere), chosen from the CPU features numba compiles for (``cpu`` in the results: its name
  and the SIMD features seen); ``--widths 8,16`` times several widths, taking turns with each
  other and the floor, one row per width (any width runs anywhere: LLVM splits vectors wider
  than the registers, more slowly).
* ``scaling``: the kernel on 1 and 2 threads at 10k, 100k and 1M vertices (4 influences, 64
  joints, 240 frames), with the floor, multiply-adds per second and bytes written per second:
  where two threads are no faster than one, the kernel is bound by memory, not arithmetic.

Every time is the median of ``--runs`` (at least 5; more for short cases, up to about a second
per function) after one warm-up; the kernel, the floor's writes and Blender take turns run
after run, so that load from other processes on a shared machine hits all of them alike.
``spread`` records each function's interquartile range over its median, to show how noisy
the machine was. No timed path calls BLAS, so OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE do not matter.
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

from skin2gltf import fastrigid, fastskin, quat, transforms  # noqa: E402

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
SCALING_VERTICES = [10_000, 100_000, 1_000_000]
SCALING_THREADS = [1, 2]
RESULTS = ROOT / "bench" / "results.json"
BLENDER_PY = ROOT / ".venv-blender" / "bin" / "python"
BLENDER_SCRIPT = ROOT / "bench" / "blender_bake.py"
BLENDER_THREADS = 2


def median_time(fn, runs: int) -> float:
    return interleaved_medians({"fn": fn}, runs)[0]["fn"]


def interleaved_medians(
    fns: dict, runs: int, min_seconds: float = 1.0, settle: float = 0.005
) -> tuple[dict[str, float], dict[str, float]]:
    """Median time of each function, the functions taking turns run after run.

    Taking turns means a burst of load from another process slows all of them alike, so the
    ratios stay fair on a shared machine. Rounds are added (up to 200) until the slowest
    function has run for about ``min_seconds``; within a round, a function much faster than
    the slowest runs several times in a row (up to 20), so that its median rests on more
    samples. Between calls the process sleeps ``settle`` seconds, so that worker threads still
    spinning after one call (numba's, Blender's) do not slow the next. A function that returns
    a float reports its own time (Blender, timed inside its process). Returns the medians and
    each function's spread: the interquartile range of its times over their median.
    """
    first = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        fn()  # warm-up: compilation (or loading numba's cache), first touch of pages
        first[name] = time.perf_counter() - t0
    slowest = max(first.values())
    runs = max(runs, min(200, int(min_seconds / max(slowest, 1e-6))))
    share = 0.25 * slowest / len(fns)
    reps = {name: max(1, min(20, int(share / max(t, 1e-6)))) for name, t in first.items()}
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            for _ in range(reps[name]):
                time.sleep(settle)
                t0 = time.perf_counter()
                own = fn()
                elapsed = time.perf_counter() - t0
                times[name].append(own if isinstance(own, float) else elapsed)
    medians = {name: statistics.median(t) for name, t in times.items()}
    spread = {name: iqr(t) / medians[name] for name, t in times.items()}
    return medians, spread


def iqr(values: list[float]) -> float:
    if len(values) < 2:
        return 0.0
    q = statistics.quantiles(values, n=4)
    return q[2] - q[0]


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


def floor_writes(arrays: list[np.ndarray], threads: int = 2) -> dict:
    """Plain writes of every byte of ``arrays`` (see the module docstring), by name."""
    sources = [np.ones_like(a) for a in arrays]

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


def thread_count() -> int:
    if fastskin.backend() != "numba":
        return 1
    import numba

    return int(numba.get_num_threads())


def cpu_info() -> dict:
    """The CPU numba compiles for, the SIMD features it has and the kernel width they choose."""
    import llvmlite.binding as llvm  # numba's; present whenever the numba kernel is

    features = fastskin.target_features()
    simd = ("sse", "avx", "fma", "neon", "sve")
    on = [f[1:] for f in features.split(",") if f.startswith("+") and f[1:].startswith(simd)]
    return {
        "name": os.environ.get("NUMBA_CPU_NAME") or llvm.get_host_cpu_name(),
        "simd_features": sorted(on),
        "chosen_width": fastskin.FRAME_BLOCK,
        "width_for_features": fastskin.choose_width(features),
        "override": bool(os.environ.get(fastskin.WIDTH_ENV)),
    }


def set_threads(n: int) -> None:
    import numba

    numba.set_num_threads(n)


# --- Blender's Armature modifier, in its own process ------------------------------------------


class BlenderPeer:
    """bench/blender_bake.py running in the Blender environment, baking on request."""

    def __init__(self, folder: str, p, joints, w, mats) -> None:
        case = os.path.join(folder, "case.npz")
        np.savez(case, positions=p, joints=joints, weights=w, skin_mats=mats)
        self.folder = folder
        self.proc = subprocess.Popen(
            [str(BLENDER_PY), str(BLENDER_SCRIPT), case, "--threads", str(BLENDER_THREADS)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self.ready = self._reply()
        if not self.ready.get("ready"):
            raise RuntimeError(f"blender_bake.py did not start: {self.ready}")

    def _reply(self) -> dict:
        while True:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("blender_bake.py ended unexpectedly")
            if line.startswith("{"):  # Blender may print its own lines
                return json.loads(line)

    def ask(self, request: str) -> dict:
        self.proc.stdin.write(request + "\n")
        self.proc.stdin.flush()
        return self._reply()

    def bake(self) -> float:
        seconds = float(self.ask("bake")["seconds"])
        # Blender's worker threads spin for a while after a bake; let them go to sleep before
        # the next function's turn (untimed: Blender reports its own time).
        time.sleep(0.2)
        return seconds

    def frames(self) -> np.ndarray:
        """Blender's positions at frames 0, F/2 and F-1, (3, V, 3)."""
        path = os.path.join(self.folder, "check.npy")
        self.ask(f"check {path}")
        return np.load(path)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.ask("quit")
            except (RuntimeError, BrokenPipeError, OSError):
                pass
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def blender_available() -> bool:
    return BLENDER_PY.exists()


# --- the cases --------------------------------------------------------------------------------


def run_case(
    case: dict, runs: int, naive_runs: int, blender: bool, tmp: str, widths: list[int]
) -> list[dict]:
    """One row per width; the floor, naive and Blender figures are shared."""
    v, k, j, f = case["vertices"], case["influences"], case["joints"], case["frames"]
    with_normals = bool(case.get("normals"))
    p, n, joints, w, mats = random_case(v, k, j, f)
    out = np.zeros((f, v, 3), dtype=np.float32)
    nout = np.zeros_like(out) if with_normals else None
    normals_in = n if with_normals else None
    skin = fastskin.Blender(p, joints, w, normals_in)
    setup = median_time(lambda: fastskin.Blender(p, joints, w, normals_in), runs)
    one_shot = median_time(
        lambda: fastskin.Blender(p, joints, w, normals_in).into(out, mats, nout, width=widths[0]),
        runs,
    )
    peer = BlenderPeer(tmp, p, joints, w, mats) if blender else None
    try:
        # The kernel, the floor's writes and Blender take turns, into the same arrays.
        fns = {
            f"kernel_{wd}": (lambda wd=wd: skin.into(out, mats, nout, width=wd)) for wd in widths
        }
        fns.update(floor_writes([out] if nout is None else [out, nout]))
        if peer is not None:
            fns["blender"] = peer.bake
        medians, spread = interleaved_medians(fns, runs)
        fast = None
        for wd in widths:
            skin.into(out, mats, nout, width=wd)
            if fast is None:
                fast = out.copy()
            assert np.array_equal(out, fast), f"width {wd} bakes other positions"
        blender_diff = None
        if peer is not None:
            theirs = peer.frames()
            blender_diff = float(np.abs(theirs - fast[[0, f // 2, f - 1]]).max())
    finally:
        if peer is not None:
            peer.close()
    kernel_seconds = {wd: medians.pop(f"kernel_{wd}") for wd in widths}
    blender_seconds = medians.pop("blender", None)
    floors = medians
    floor = min(floors.values())
    naive = median_time(lambda: naive_bake(out, p, joints, w, mats, normals_in, nout), naive_runs)
    # Same answer, or the comparison means nothing.
    scale = float(np.abs(fast).max())
    assert np.abs(out - fast).max() <= 1e-5 * scale, "naive and fast bakes differ"
    if blender_diff is not None:
        assert blender_diff <= 1e-5 * scale, f"Blender's bake differs by {blender_diff}"
    rows = []
    for wd, seconds in kernel_seconds.items():
        row = {
            "name": case["name"],
            "width": wd,
            "vertices": v,
            "joints": j,
            "influences": k,
            "frames": f,
            "normals": with_normals,
            "threads": thread_count(),
            "seconds": seconds,
            "floor_seconds": floor,
            "ratio_to_floor": seconds / floor,
            "naive_seconds": naive,
            "speedup_vs_naive": naive / seconds,
            "blender_seconds": blender_seconds,
            "speedup_vs_blender": None if blender_seconds is None else blender_seconds / seconds,
            "blender_max_abs_diff": blender_diff,
            "bytes": int(out.nbytes * (2 if with_normals else 1)),
            "setup_seconds": setup,
            "one_shot_seconds": one_shot,
            "floors": floors,
            "spread": {
                "kernel": spread[f"kernel_{wd}"],
                **{n: x for n, x in spread.items() if not n.startswith("kernel_")},
            },
            "min_runs": runs,
            "naive_runs": naive_runs,
        }
        if peer is not None:
            row["blender_setup_seconds"] = peer.ready["setup_seconds"]
        rows.append(row)
    return rows


def run_scaling(runs: int, vertices: list[int], widths: list[int]) -> list[dict]:
    """The target's rig at several sizes, on 1 and 2 threads, positions only, per width."""
    rows = []
    k, j, f = 4, 64, 240
    default = thread_count()
    try:
        for v in vertices:
            p, _, joints, w, mats = random_case(v, k, j, f)
            out = np.zeros((f, v, 3), dtype=np.float32)
            skin = fastskin.Blender(p, joints, w)

            def kernel(t: int, wd: int, skin=skin, out=out, mats=mats) -> None:
                set_threads(t)
                skin.into(out, mats, width=wd)

            fns = {
                f"kernel_{t}_{wd}": (lambda t=t, wd=wd: kernel(t, wd))
                for wd in widths
                for t in SCALING_THREADS
            }
            fns.update(floor_writes([out]))
            medians, spread = interleaved_medians(fns, runs)
            floor = min(m for name, m in medians.items() if not name.startswith("kernel"))
            for wd in widths:
                for t in SCALING_THREADS:
                    s = medians[f"kernel_{t}_{wd}"]
                    rows.append(
                        {
                            "vertices": v,
                            "frames": f,
                            "width": wd,
                            "threads": t,
                            "seconds": s,
                            "floor_seconds": floor,
                            "ratio_to_floor": s / floor,
                            "speedup_vs_1_thread": medians[f"kernel_{SCALING_THREADS[0]}_{wd}"] / s,
                            "giga_multiply_adds_per_second": 12 * v * k * f / s / 1e9,
                            "written_gb_per_second": out.nbytes / s / 1e9,
                            "spread": spread[f"kernel_{t}_{wd}"],
                        }
                    )
            del out, skin
            print(f"  scaling {v}: done", flush=True)
    finally:
        if default > 1:
            set_threads(default)
    return rows


def print_table(rows: list[dict]) -> None:
    head = (
        f"{'case':<16}{'V':>9}{'K':>3}{'J':>4}{'F':>5}{'w':>3} {'MB':>6} {'fast s':>8} "
        f"{'floor s':>8} {'x floor':>8} {'naive s':>8} {'speedup':>8} {'blender s':>9} "
        f"{'x blender':>9}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        bl = r["blender_seconds"]
        peer = f" {bl:>9.3f} {r['speedup_vs_blender']:>9.1f}" if bl is not None else " " * 20
        print(
            f"{r['name']:<16}{r['vertices']:>9}{r['influences']:>3}{r['joints']:>4}"
            f"{r['frames']:>5}{r['width']:>3} {r['bytes'] / 1e6:>6.0f} {r['seconds']:>8.4f} "
            f"{r['floor_seconds']:>8.4f} {r['ratio_to_floor']:>8.2f} {r['naive_seconds']:>8.3f} "
            f"{r['speedup_vs_naive']:>8.1f}{peer}  spread {r['spread']['kernel']:.2f}"
        )


def print_scaling(rows: list[dict]) -> None:
    head = (
        f"{'V':>9} {'w':>3} {'threads':>7} {'s':>8} {'floor s':>8} {'x floor':>8} {'x 1 thr':>8} "
        f"{'G mul-add/s':>11} {'GB/s':>6} {'spread':>6}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['vertices']:>9} {r['width']:>3} {r['threads']:>7} {r['seconds']:>8.4f} "
            f"{r['floor_seconds']:>8.4f} {r['ratio_to_floor']:>8.2f} "
            f"{r['speedup_vs_1_thread']:>8.2f} {r['giga_multiply_adds_per_second']:>11.1f} "
            f"{r['written_gb_per_second']:>6.1f} {r['spread']:>6.2f}"
        )


# --- DQS and CoR against LBS, and against Blender's Preserve Volume -----------------------------

CHARACTER = ROOT.parent / "shared" / "samples" / "gltf" / "CesiumMan.glb"
CHARACTER_FRAMES = 1000
METHODS = ("lbs", "dqs", "cor")


def method_skins(p, n, joints, w, normals: bool) -> dict:
    """Each method's fused kernel on the same arrays. CoR's centres are the rest points moved
    by a little noise, every one valid: CoR's dearer path (a vertex without one is LBS)."""
    rng = np.random.default_rng(1)
    centres = (p + 0.05 * rng.normal(size=p.shape), np.ones(p.shape[0], dtype=bool))
    nin = n if normals else None
    return {
        "lbs": fastskin.Blender(p, joints, w, nin),
        "dqs": fastrigid.RigidBlender("dqs", p, joints, w, nin),
        "cor": fastrigid.RigidBlender("cor", p, joints, w, nin, centres),
    }


def check_methods(skins: dict, out, mats, p, joints, w) -> None:
    """Frames 0 and F-1 of the DQS and CoR kernels against the numpy deformers."""
    from skin2gltf import deformers

    for name in ("dqs", "cor"):
        sk = skins[name]
        ref = deformers.DEFORMERS[name].skin(p, joints, w, mats[[0, -1]], None, sk.centres)
        sk.into(out, mats)
        got = out[[0, -1]]
        scale = float(np.abs(ref).max())
        assert np.abs(got - ref).max() <= 1e-5 * scale, f"{name} kernel and deformer differ"


def blender_method(peer, preserve: bool):
    """Blender's bake with Preserve Volume on or off (its own time)."""

    def run() -> float:
        peer.ask(f"preserve {int(preserve)}")
        return peer.bake()

    return run


def run_methods_target(runs: int, blender: bool, tmp: str) -> list[dict]:
    """The target case by LBS, DQS and CoR (positions, then with normals), and Blender's
    Armature modifier without and with Preserve Volume (positions; the normals row repeats
    them, as the main table does)."""
    case = CASES[1]
    v, k, j, f = case["vertices"], case["influences"], case["joints"], case["frames"]
    p, n, joints, w, mats = random_case(v, k, j, f)
    out = np.zeros((f, v, 3), dtype=np.float32)
    rows, peer_seconds, diff = [], {}, None
    peer = BlenderPeer(tmp, p, joints, w, mats) if blender else None
    try:
        for normals in (False, True):
            skins = method_skins(p, n, joints, w, normals)
            nout = np.zeros_like(out) if normals else None
            fns = {m: (lambda sk=sk, no=nout: sk.into(out, mats, no)) for m, sk in skins.items()}
            if peer is not None and not normals:
                fns["blender_lbs"] = blender_method(peer, False)
                fns["blender_dqs"] = blender_method(peer, True)
            medians, spread = interleaved_medians(fns, runs)
            if not normals:
                check_methods(skins, out, mats, p, joints, w)
                if peer is not None:
                    peer_seconds = {x: medians.pop(x) for x in ("blender_lbs", "blender_dqs")}
                    peer.ask("preserve 1")
                    skins["dqs"].into(out, mats)
                    diff = float(np.abs(peer.frames() - out[[0, f // 2, f - 1]]).max())
            rows.append(method_row("target", v, f, normals, medians, spread, peer_seconds, diff))
    finally:
        if peer is not None:
            peer.close()
    return rows


def method_row(name, v, f, normals, medians, spread, peer=None, diff=None) -> dict:
    lbs = medians["lbs"]
    row = {"case": name, "vertices": v, "frames": f, "normals": normals,
           **{f"{m}_seconds": medians[m] for m in METHODS},
           **{f"{m}_x_lbs": medians[m] / lbs for m in METHODS[1:]},
           "spread": {m: spread[m] for m in METHODS}}
    if peer:
        row.update({f"{x}_seconds": s for x, s in peer.items()})
        row["blender_dqs_x_lbs"] = peer["blender_dqs"] / peer["blender_lbs"]
        row["dqs_speedup_vs_blender_dqs"] = peer["blender_dqs"] / medians["dqs"]
        # Not asserted: Blender brings each quaternion into the hemisphere of the sum so far
        # (vertex group order), we into the heaviest joint's, so vertices whose joints turn
        # far apart differ; its LBS matches ours to float32 (the main table).
        row["blender_dqs_max_abs_diff"] = diff
    return row


def run_methods_character(runs: int) -> list[dict]:
    """A sample character's whole bake (sampling, forward kinematics, the kernel, chunk by
    chunk; no file) at CHARACTER_FRAMES frames of its clip, by each method; CoR's centres
    are computed in the warm-up run and found in memory after (as the on-disk store finds
    them for a bake that has run once)."""
    from skin2gltf import evaluate
    from skin2gltf.io.load import load_rig

    if not CHARACTER.is_file():
        print(f"note: the character rows skipped ({CHARACTER} not found)")
        return []
    rig = load_rig(CHARACTER)
    anim = rig.animation(None)
    times = np.linspace(0.0, anim.duration, CHARACTER_FRAMES)
    v = sum(m.positions.shape[0] for m in rig.meshes)
    rows = []
    for normals in (False, True):

        def bake(method: str, normals: bool = normals) -> None:
            for _ in evaluate.bake_chunks(rig, anim, times, method, normals=normals):
                pass

        fns = {m: (lambda m=m: bake(m)) for m in METHODS}
        medians, spread = interleaved_medians(fns, runs)
        rows.append(method_row(CHARACTER.stem, v, CHARACTER_FRAMES, normals, medians, spread))
    return rows


def print_methods(rows: list[dict]) -> None:
    head = (f"{'case':<12}{'V':>8}{'F':>6} {'normals':>7} {'lbs s':>8} {'dqs s':>8} {'x lbs':>6} "
            f"{'cor s':>8} {'x lbs':>6} {'blender lbs':>11} {'blender dqs':>11} {'x lbs':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        peer = ""
        if "blender_dqs_seconds" in r:
            peer = (f" {r['blender_lbs_seconds']:>11.3f} {r['blender_dqs_seconds']:>11.3f} "
                    f"{r['blender_dqs_x_lbs']:>6.2f}")
        print(f"{r['case']:<12}{r['vertices']:>8}{r['frames']:>6} {str(r['normals']):>7} "
              f"{r['lbs_seconds']:>8.4f} {r['dqs_seconds']:>8.4f} {r['dqs_x_lbs']:>6.2f} "
              f"{r['cor_seconds']:>8.4f} {r['cor_x_lbs']:>6.2f}{peer}")


# --- memory: a bake larger than memory ----------------------------------------------------------

MEMORY_CASE = {"vertices": 1_000_000, "frames": 1000}


def memory_child(path: str) -> None:
    """Run in a subprocess: build a 1M-vertex cylinder and bake 1000 frames to ``path``."""
    from skin2gltf import generate, playback
    from skin2gltf.bake import bake_cache
    from skin2gltf.io import caches

    t0 = time.perf_counter()
    rig = generate.cylinder(segments=1000, rings=1000, caps=False)
    anim = rig.animation(None)
    fps = (MEMORY_CASE["frames"] - 1) / anim.duration
    times = playback.clip_times(anim, fps)
    assert caches.vertex_count(rig) == MEMORY_CASE["vertices"], caches.vertex_count(rig)
    assert times.shape[0] == MEMORY_CASE["frames"], times.shape
    t1 = time.perf_counter()
    bake_cache(rig, anim, times, path, fps=fps)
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
    ap.add_argument("--naive-runs", type=int, default=1, help="timed runs of the naive bake")
    ap.add_argument("--quick", action="store_true", help="only the quick case, no scaling")
    ap.add_argument("--case", action="append", help="run only this case (repeatable)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    ap.add_argument("--no-blender", action="store_true", help="skip Blender's peer column")
    ap.add_argument("--no-methods", action="store_true", help="skip the DQS and CoR table")
    ap.add_argument("--methods-only", action="store_true", help="only the DQS and CoR table")
    ap.add_argument("--methods-case", choices=("target", "character"), action="append",
                    help="rows of the DQS and CoR table to run (repeatable; default both)")
    ap.add_argument("--memory", action="store_true", help="also the 12 GB .pc2 memory check")
    ap.add_argument("--memory-dir", default=None, help="folder for the 12 GB file")
    ap.add_argument("--memory-child", help=argparse.SUPPRESS)
    ap.add_argument("--output", type=Path, default=RESULTS, help="results JSON")
    ap.add_argument(
        "--widths",
        help="kernel vector widths to time, comma-separated (default: the one chosen for this CPU)",
    )
    ap.add_argument(
        "--scaling-vertices",
        type=int,
        action="append",
        help=f"vertex counts of the scaling table (repeatable; default {SCALING_VERTICES})",
    )
    args = ap.parse_args()
    if args.memory_child:
        memory_child(args.memory_child)
        return
    runs, naive_runs = max(5, args.runs), max(1, args.naive_runs)
    widths = [fastskin.FRAME_BLOCK]
    if args.widths:
        widths = [int(x) for x in args.widths.split(",")]
        if not set(widths) <= set(fastskin.WIDTHS):
            ap.error(f"--widths: {args.widths}; widths are {fastskin.WIDTHS}")
    cpu = cpu_info()
    print(
        f"skin2gltf bake benchmark: kernel={fastskin.backend()}, "
        f"threads={thread_count()}, {platform.processor() or platform.machine()}, "
        f"numpy {np.__version__}"
    )
    print(
        f"cpu: {cpu['name']}, SIMD features seen: {' '.join(cpu['simd_features']) or 'none'}; "
        f"width chosen: {cpu['chosen_width']}"
        + (f" (from {fastskin.WIDTH_ENV})" if cpu["override"] else "")
        + f"; timed: {', '.join(map(str, widths))}"
    )
    blender = blender_available() and not args.no_blender
    if not blender:
        why = "--no-blender" if args.no_blender else f"{BLENDER_PY} not found"
        print(f"note: Blender's peer column skipped ({why}; `make blender-env` installs it)")
    cases = CASES[:1] if args.quick else CASES
    if args.methods_only:
        cases = []
    if args.case:
        cases = [c for c in CASES if c["name"] in args.case]
        if not cases:
            ap.error(f"--case: none of {args.case}; cases are {[c['name'] for c in CASES]}")
    load_start = os.getloadavg()
    rows = []
    peer_rows: dict[tuple, dict] = {}
    with tempfile.TemporaryDirectory(prefix="skin2gltf-bench-") as tmp:
        for case in cases:
            key = (case["vertices"], case["influences"], case["joints"], case["frames"])
            # Blender bakes positions only: the normals case reuses the same arrays' figure.
            ask_blender = blender and key not in peer_rows
            case_rows = run_case(case, runs, naive_runs, ask_blender, tmp, widths)
            if ask_blender:
                peer_rows[key] = case_rows[0]
            elif key in peer_rows:
                same = peer_rows[key]
                for row in case_rows:
                    row["blender_seconds"] = same["blender_seconds"]
                    row["speedup_vs_blender"] = same["blender_seconds"] / row["seconds"]
                    row["blender_max_abs_diff"] = same["blender_max_abs_diff"]
                    row["blender_note"] = f"positions bake of case {same['name']!r}, same run"
            rows.extend(case_rows)
            print(f"  {case['name']}: done", flush=True)
    print_table(rows)
    result: dict = {"cpu": cpu, "cases": rows}
    if blender:
        result["blender"] = {
            "python": str(BLENDER_PY.relative_to(ROOT)),
            "threads": BLENDER_THREADS,
        }
    if not (args.quick or args.case or args.no_methods):
        chosen = args.methods_case or ["target", "character"]
        result["methods"] = []
        if "target" in chosen:
            with tempfile.TemporaryDirectory(prefix="skin2gltf-bench-") as tmp:
                result["methods"] = run_methods_target(runs, blender, tmp)
        if "character" in chosen:
            result["methods"] += run_methods_character(runs)
        print_methods(result["methods"])
    if args.scaling_vertices or not (args.quick or args.case or args.no_scaling
                                     or args.methods_only):
        result["scaling"] = run_scaling(5, args.scaling_vertices or SCALING_VERTICES, widths)
        print_scaling(result["scaling"])
    if args.memory:
        mem = run_memory(args.memory_dir)
        result["memory"] = mem
        print(
            f"memory: 1,000,000 vertices x 1,000 frames to .pc2, {mem['bytes'] / 1e9:.1f} GB in "
            f"{mem['bake_seconds']:.1f} s: peak RSS {mem['peak_rss_bytes'] / 2**20:.0f} MiB"
        )
    # Other processes' load, 1/5/15-minute averages (2 cores: above 2 means queueing).
    result["load_average"] = {"start": list(load_start), "end": list(os.getloadavg())}
    print(f"load average: {load_start[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
