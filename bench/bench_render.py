"""Preview speed: whole commands in fresh processes against their floors, then frames in one.

Usage: ``python bench/bench_render.py [--runs N]`` prints two tables and writes
``bench/render.json``.

1. Start-up and clips (issue 26's targets): the wall time of ``skin2gltf preview`` in a fresh
   process, a still (640x480, CesiumMan from ../shared/samples and the bundled monster) and a
   58-frame 320x240 GIF of the monster, side by side with their floors in the same run
   (after an untimed turn that writes the compiled-module caches, as an install has them):
   ``python -c "import pyrender"`` and a bare OSMesa frame (a fresh process that imports
   pyrender, renders a one-triangle scene once at the still's supersampled 1280x960 and
   frees the context), and with the targets (1 s, 3 s). The monster's still and GIF are also
   timed "in one process": a process that imported OpenGL before the command renders in
   itself instead of in forked children (skin2gltf/render_process.py), as before them.
   Each is the best of ``--runs`` (6) runs, the commands taking turns run after run (on a
   shared machine the best of 3 moved by 10 % from one bench to the next).
2. Frames in one process: medians over 5 runs, after a warm-up that pays for importing
   pyrender and compiling shaders (``first_call_seconds``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf import render  # noqa: E402
from skin2gltf.monster import monster  # noqa: E402
from skin2gltf.preview import scene_arrays  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "render.json"
SAMPLES = Path(os.environ.get("SKIN2GLTF_SHARED") or ROOT.parent / "shared") / "samples" / "gltf"
MONSTER = ROOT / "fixtures" / "monster.obj"
#: The issue's targets, wall seconds on 2 quiet cores.
STILL_TARGET, GIF_TARGET = 1.0, 3.0
#: 58 frames at 24 fps: 0 to 57/24 s.
GIF_END = 57 / 24

BARE_FRAME = """
import os
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
import numpy as np
import pyrender
scene = pyrender.Scene()
scene.add(pyrender.Mesh([pyrender.Primitive(
    positions=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    indices=np.array([[0, 1, 2]], dtype=np.uint32))]))
pose = np.eye(4)
pose[2, 3] = 3.0
scene.add(pyrender.PerspectiveCamera(yfov=1.0), pose=pose)
renderer = pyrender.OffscreenRenderer(1280, 960)
renderer.render(scene)
renderer.delete()
"""


def preview(*args: object, one_process: bool = False) -> list[str]:
    """``skin2gltf preview ARGS -q`` in a fresh process; with ``one_process``, one that has
    imported OpenGL first, so it renders in itself (no render processes)."""
    first = "import OpenGL.GL; " if one_process else ""
    return [sys.executable, "-c", f"{first}from skin2gltf.cli import main; main()", "preview",
            *map(str, args), "-q"]


def commands(folder: Path) -> dict[str, list[str] | None]:
    """What part 1 times: the floors, then the previews (None: its input is missing)."""
    cesium = SAMPLES / "CesiumMan.glb"
    gif = ["--size", "320x240", "--end", f"{GIF_END:.6f}"]
    return {
        "import pyrender": [sys.executable, "-c", "import pyrender"],
        "bare OSMesa frame": [sys.executable, "-c", BARE_FRAME],
        "still CesiumMan 640x480": (preview(cesium, "-o", folder / "c.png")
                                    if cesium.is_file() else None),
        "still monster 640x480": preview(MONSTER, "-o", folder / "m.png"),
        "GIF monster 58 frames 320x240": preview(MONSTER, "-o", folder / "m.gif", *gif),
        "  in one process: still monster": preview(MONSTER, "-o", folder / "m1.png",
                                                   one_process=True),
        "  in one process: GIF monster": preview(MONSTER, "-o", folder / "m1.gif", *gif,
                                                 one_process=True),
    }


def _child_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def wall_times(runs: int) -> list[dict]:
    """Best wall time (and the CPU time, user + system, of that run) of each command over
    ``runs`` turns, in fresh processes."""
    # As installed: compiled modules cached (pip writes them; PYTHONDONTWRITEBYTECODE would
    # have every run compile skin2gltf's modules again), written by an untimed first turn.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    with tempfile.TemporaryDirectory() as tmp:
        cmds = commands(Path(tmp))
        best: dict[str, tuple[float, float]] = {}
        for cmd in cmds.values():
            if cmd is not None:
                subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
        for _ in range(runs):
            for name, cmd in cmds.items():
                if cmd is None:
                    continue
                cpu, start = _child_cpu(), time.perf_counter()
                subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
                took = (time.perf_counter() - start, _child_cpu() - cpu)
                best[name] = min(best.get(name, took), took)
    rows = []
    for name in cmds:
        target = (STILL_TARGET if name.startswith("still") else
                  GIF_TARGET if name.startswith("GIF") else None)
        wall, cpu = best.get(name, (None, None))
        rows.append({"case": name, "best_wall_seconds": wall, "cpu_seconds": cpu,
                     "target_seconds": target, "missing": cmds[name] is None})
    return rows


def print_wall(rows: list[dict], runs: int) -> None:
    floor = {r["case"]: r["best_wall_seconds"] for r in rows}
    imp, bare = floor["import pyrender"], floor["bare OSMesa frame"]
    print(f"start-up and clips, fresh processes, best of {runs}; load average "
          f"{os.getloadavg()[0]:.2f}")
    print(f"{'case':<32} {'wall s':>8} {'cpu s':>7} {'target s':>9} {'x target':>9} "
          f"{'x import':>9} {'x bare frame':>13}")
    for r in rows:
        t = r["best_wall_seconds"]
        if t is None:
            print(f"{r['case']:<32} {'skipped: input missing':>30}")
            continue
        target = r["target_seconds"]
        cells = [f"{target:>9.1f}" if target else f"{'':>9}",
                 f"{t / target:>9.2f}" if target else f"{'':>9}",
                 f"{t / imp:>9.2f}", f"{t / bare:>13.2f}"]
        print(f"{r['case']:<32} {t:>8.2f} {r['cpu_seconds']:>7.2f} " + " ".join(cells))


def timed(fn, runs: int = 5) -> float:
    samples = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6, help="turns of part 1 (best of them)")
    runs = parser.parse_args().runs
    wall = wall_times(runs)
    print_wall(wall, runs)
    print()
    rig = monster()
    clip = rig.animations[0]
    times = np.arange(24) / 24.0 * min(1.0, clip.duration)
    scene = render.PreviewScene(**scene_arrays(rig, clip, times))
    start = time.perf_counter()
    render.render_frames(scene, size=(320, 240), frame_indices=[0])
    first = time.perf_counter() - start
    rows = []
    for mode in render.MODES:
        frame = timed(lambda mode=mode: render.render_frames(scene, mode=mode, size=(320, 240),
                                                             frame_indices=[5]))
        clip_s = timed(lambda mode=mode: render.render_frames(scene, mode=mode, size=(320, 240)),
                       runs=3)
        rows.append({"mode": mode, "vertices": int(scene.positions.shape[1]),
                     "frame_320x240_seconds": frame, "clip_24_frames_seconds": clip_s})
    print(f"monster: {scene.positions.shape[1]} vertices; first call {first:.2f} s "
          "(import + shaders)")
    print(f"{'mode':<10} {'one frame s':>12} {'24-frame clip s':>16}")
    for r in rows:
        print(f"{r['mode']:<10} {r['frame_320x240_seconds']:>12.3f} "
              f"{r['clip_24_frames_seconds']:>16.2f}")
    OUT.write_text(json.dumps({"runs": runs, "load_average": os.getloadavg()[0],
                               "start_up_and_clips": wall, "first_call_seconds": first,
                               "cases": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
