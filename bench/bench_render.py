"""Preview rendering speed (issue targets: a 320x240 frame of the bundled monster in well
under a second; a one-second clip at 24 fps in seconds).

Usage: ``python bench/bench_render.py`` prints a table and writes ``bench/render.json``.
Times are medians over 5 runs in one process, after a warm-up that pays for importing
pyrender and compiling shaders (reported separately as ``first_call_seconds``).
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf import render  # noqa: E402
from skin2gltf.monster import monster  # noqa: E402
from skin2gltf.preview import scene_arrays  # noqa: E402

OUT = Path(__file__).resolve().parent / "render.json"


def timed(fn, runs: int = 5) -> float:
    samples = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main() -> None:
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
    OUT.write_text(json.dumps({"first_call_seconds": first, "cases": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
