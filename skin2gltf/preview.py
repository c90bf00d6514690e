"""From a rig to preview pictures: which times to show, posed arrays for the renderer.

This module joins the rig model to :mod:`skin2gltf.render` (which knows only arrays) and
:mod:`skin2gltf.io.images` (which knows image files).
"""

from __future__ import annotations

from collections.abc import Callable, MutableMapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import deformers
from .errors import Skin2GltfError
from .rig import Animation, Rig
from .skinning import sample_times, weight_colors, world_matrices

STILL, SHEET, MOVIE = "still", "sheet", "movie"
FRAMING_SAMPLES = 48  # poses sampled over the clip to frame the camera for stills
MAX_FRAMES = 10_000  # rendered frames of one movie
MAX_CELLS = 400  # cells of one contact sheet
FPS_RANGE = (0.01, 100.0)  # GIF stores whole centiseconds between frames


def output_kind(path: Path, sheet: tuple[int, int] | None,
                size: tuple[int, int] = (640, 480)) -> str:
    """``still`` or ``sheet`` for .png, ``movie`` for .gif/.mp4; raises on other names."""
    ext = path.suffix.lower()
    if ext == ".png":
        if sheet and sheet[0] * sheet[1] > MAX_CELLS:
            raise Skin2GltfError(f"--sheet: {sheet[0]}x{sheet[1]} is more than {MAX_CELLS} cells")
        return SHEET if sheet else STILL
    if ext in (".gif", ".mp4"):
        if sheet:
            raise Skin2GltfError(f"{path}: --sheet makes a .png contact sheet")
        if ext == ".mp4" and (size[0] % 2 or size[1] % 2):
            raise Skin2GltfError(f"--size: {size[0]}x{size[1]}: an .mp4 (H.264, yuv420p) needs "
                                 "an even width and height")
        return MOVIE
    raise Skin2GltfError(f"{path}: output must end in .png, .gif or .mp4")


def preview_times(
    animation: Animation | None,
    kind: str,
    *,
    time: float = 0.0,
    fps: float = 24.0,
    sheet: tuple[int, int] | None = None,
    start: float | None = None,
    end: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Times to pose (for framing) and indices of those to render.

    A still shows ``time`` (framed over the whole clip), a sheet ``cols * rows`` evenly spaced
    times from ``start`` to ``end`` (both included), a movie every frame at ``fps``.
    """
    duration = animation.duration if animation is not None else 0.0
    a = 0.0 if start is None else start
    b = duration if end is None else end
    if not (np.isfinite(a) and np.isfinite(b)) or a < 0 or b < a:
        raise Skin2GltfError(f"--start/--end: {a}..{b} is not a time range within the clip")
    if kind == STILL:
        if not np.isfinite(time) or time < 0:
            raise Skin2GltfError(f"--time: {time} is not a time of 0 or more")
        frame = np.linspace(0.0, max(duration, time), FRAMING_SAMPLES)
        times = np.unique(np.append(frame, time))
        return times, np.array([int(np.searchsorted(times, time))])
    if kind == SHEET:
        assert sheet is not None
        times = np.linspace(a, b, sheet[0] * sheet[1])
        return times, np.arange(times.size)
    if not np.isfinite(fps) or not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise Skin2GltfError(f"--fps: {fps:g} is not between {FPS_RANGE[0]:g} and "
                             f"{FPS_RANGE[1]:g}")
    if (b - a) * fps + 1 > MAX_FRAMES:
        raise Skin2GltfError(f"--fps: {fps:g} over {b - a:g} s is more than {MAX_FRAMES:,} "
                             "frames")
    times = a + sample_times(b - a, fps)
    return times, np.arange(times.size)


def scene_arrays(
    rig: Rig, animation: Animation | None, times: np.ndarray, method: str = "lbs",
    cache: MutableMapping[str, Any] | None = None,
) -> dict:
    """Posed arrays of all meshes merged: faces, positions (F, V, 3), colours, joints."""
    posed = deformers.pose(rig, animation, times, method, cache=cache)
    offsets = np.cumsum([0] + [m.positions.shape[0] for m in rig.meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(rig.meshes, offsets, strict=False)])
    colors = np.concatenate([weight_colors(m.joints, m.weights) for m in rig.meshes])
    world = world_matrices(rig.skeleton, animation, times)
    return {
        "faces": faces,
        "positions": np.concatenate(posed, axis=1),
        "times": np.asarray(times, dtype=np.float64),
        "colors": colors,
        "joints": world[:, :, :3, 3],
        "parents": rig.skeleton.parents,
    }


def render_preview(
    rig: Rig,
    kind: str,
    *,
    mode: str = "shaded",
    clip: str | None = None,
    time: float = 0.0,
    fps: float = 24.0,
    size: tuple[int, int] = (640, 480),
    sheet: tuple[int, int] | None = None,
    camera: str = "three-quarter",
    start: float | None = None,
    end: float | None = None,
    methods: Sequence[str] = ("lbs",),
    cache: MutableMapping[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """Images (H, W, 3) uint8 of a preview of ``kind`` (see :func:`output_kind`).

    A still or a sheet is one image; a movie one image per frame. With several ``methods``
    (deformers), each image shows them side by side, left to right, through one shared
    camera, each labelled with its name.
    """
    from . import render

    if not any(m.positions.shape[0] for m in rig.meshes):
        raise Skin2GltfError(f"rig {rig.name!r} has no mesh to show (BVH input: leave out "
                             "--body none)")
    animation = rig.animation(clip)
    times, shown = preview_times(animation, kind, time=time, fps=fps, sheet=sheet,
                                 start=start, end=end)
    for m in methods:
        deformers.check_method(m)
    arrays = [scene_arrays(rig, animation, times, m, cache) for m in methods]
    corners = np.concatenate([[a["positions"].min(axis=(0, 1)), a["positions"].max(axis=(0, 1))]
                              for a in arrays])
    total = len(methods) * len(shown)
    try:
        per_method = []
        for k, (m, a) in enumerate(zip(methods, arrays, strict=True)):
            scene = render.PreviewScene(**a, frame_also=corners,
                                        label=m if len(methods) > 1 else "")

            def step(done: int, _n: int, k: int = k) -> None:
                if progress is not None:
                    progress(k * len(shown) + done, total)

            per_method.append(render.render_frames(
                scene, mode=mode, size=size, camera=camera,
                frame_indices=[int(i) for i in shown], progress=step))
        frames = [np.concatenate(row, axis=1) for row in zip(*per_method, strict=True)]
        if kind == SHEET:
            assert sheet is not None
            return [render.contact_sheet(frames, sheet[0], sheet[1])]
    except render.RendererUnavailable as e:
        raise Skin2GltfError(f"preview: the renderer cannot start: {e}") from None
    except ValueError as e:
        raise Skin2GltfError(f"preview: {e}") from None
    return frames
