"""From a rig to the HTML page (``preview -o rig.html``): what the page shows, computed here so
that the page and our stills agree.

The page (:mod:`skin2gltf.io.html_page` writes it; ``skin2gltf/web/page.js`` draws it) plays
the rig's GLB, as ``convert`` writes it, in three.js. Everything around the mesh comes from
here, through the stills' own functions: each clip's camera path (:func:`skin2gltf.render.
page_view`, the cameras :func:`skin2gltf.render.camera_path` gives, at the framing times of a
still), the floor, lights and colours of the stills, equation 17's colours and every vertex's
weights (for one joint's heat map, :func:`skin2gltf.preview.heat_colors`), the skeleton's
joints and bones (:func:`skin2gltf.preview.skeleton_joints`) and, with several ``methods``,
each deformer baked as a vertex cache (:func:`skin2gltf.evaluate.bake_chunks`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import render
from .deformers import Deformer
from .evaluate import bake_chunks
from .io import formats
from .io.gltf_write import glb_bytes
from .io.html_page import ArrayBlock, three_dir
from .limits import DEFAULT, Limits, check_posed_bytes
from .playback import FRAMING_SAMPLES, STILL, check_clip_time, clip_times, preview_times
from .preview import (
    camera_motion_for,
    check_request,
    framed_bounds,
    heat_colors,
    joint_index,
    render_preview,
    scene_arrays,
    skeleton_joints,
)
from .rig import Animation, Rig, mesh_key
from .skinning import flat_view, weight_colors

#: What ``preview`` makes of an ``.html`` output (beside ``still``, ``sheet``, ``movie``).
PAGE = "page"
#: The modes of every page; ``methods`` joins them for a page made with several deformers.
MODES = ("shaded", "wireframe", "weights", "skeleton")
#: Frames a second of each deformer's vertex cache (``--method a,b``).
BAKE_FPS = 30.0
#: The step of the arrow keys for a clip without two keys.
DEFAULT_STEP = 1.0 / 30.0


@dataclass(frozen=True)
class Page:
    """A page's content: its ``title``, ``data`` (JSON for the page's module), ``arrays`` (the
    binary block ``data['arrays']`` points into) and the rig's ``glb``."""

    title: str
    data: dict
    arrays: bytes
    glb: bytes


def _u8(colours: np.ndarray) -> np.ndarray:
    return np.round(np.clip(colours, 0.0, 1.0) * 255.0).astype(np.uint8)


def gltf_primitives(rig: Rig) -> dict[str, int]:
    """``"MESH/PRIMITIVE"`` (the glTF mesh and primitive indexes the GLB gives a part) -> the
    index of that part in ``rig.meshes``: the glTF writer's grouping (one glTF mesh per
    ``group`` or ungrouped part, written from the parts of the first node showing it)."""
    written: dict[tuple, int] = {}
    owner: dict[tuple, int | None] = {}
    count: list[int] = []
    out = {}
    for k, part in enumerate(rig.meshes):
        key = mesh_key(part, k)
        if key in written and owner[key] != part.node:
            continue
        if key not in written:
            owner[key], written[key] = part.node, len(count)
            count.append(0)
        mi = written[key]
        out[f"{mi}/{count[mi]}"] = k
        count[mi] += 1
    return out


def _weights(rig: Rig, arrays: ArrayBlock) -> dict[str, dict]:
    """Each glTF primitive's equation-17 colours and its weights (joints of the flat view's
    palette, weights as 16-bit fractions) for one joint's heat map."""
    flat = flat_view(rig)
    out = {}
    for key, k in gltf_primitives(rig).items():
        m = flat.meshes[k]
        j, w = np.asarray(m.joints), np.asarray(m.weights, dtype=np.float64)
        out[key] = {
            "colours": arrays.add(f"colours{k}", _u8(weight_colors(j, w))),
            "joints": arrays.add(f"joints{k}", j.astype(np.uint16)),
            "weights": arrays.add(f"weights{k}", np.round(np.clip(w, 0, 1) * 65535)
                                  .astype(np.uint16)),
            "influences": int(j.shape[1]) if j.ndim == 2 else 1,
        }
    return out


def _clip_camera(rig: Rig, animation: Animation | None, chosen: Sequence[Deformer],
                 camera: str, size: tuple[int, int], motion: str | None, initial: bool,
                 limits: Limits, source: str) -> tuple[dict, dict]:
    """The still's camera over ``animation`` (as ``preview --time t`` places it at every t,
    sampled at the framing times of a still) with the floor it draws, for the page; and
    :func:`skin2gltf.render.page_view`'s whole answer."""
    times, _shown = preview_times(animation, STILL, time=0.0)
    arrays = [scene_arrays(rig, animation, times, d, limits=limits, source=source)
              for d in chosen]
    first = render.PreviewScene(**arrays[0])
    if motion is None:
        if initial:
            motion = camera_motion_for(rig, first)
        else:
            travel, extent = render.travel_and_size(first)
            motion = "follow" if travel > extent else "fixed"
    corners = framed_bounds(arrays, per_frame=motion == "follow")
    track = arrays[0]["positions"].mean(axis=1)
    scene = render.PreviewScene(**arrays[0], frame_also=corners, track=track)
    view = render.page_view(scene, camera, size, motion)
    poses = view["poses"] if motion == "follow" else view["poses"][:1]
    eyes, forward = poses[:, :3, 3], -poses[0, :3, 2]
    lo, hi = scene.positions.min(axis=1), scene.positions.max(axis=1)  # (F, 3) each
    if motion == "fixed":
        lo, hi = lo.min(axis=0, keepdims=True), hi.max(axis=0, keepdims=True)
    depth = float(np.mean((0.5 * (lo + hi) - eyes) @ forward))
    floor = view["floor"]
    return {
        "motion": motion, "times": times.tolist() if motion == "follow" else [0.0],
        "eyes": eyes.tolist(), "right": poses[0, :3, 0].tolist(), "up": poses[0, :3, 1].tolist(),
        "forward": forward.tolist(), "depth": depth, "yfov": view["yfov"],
        "aspect": view["aspect"], "near": view["near"], "far": view["far"],
        "scale": view["scale"],
        "floor": {"y": floor["y"], "xs": floor["xs"].tolist(), "zs": floor["zs"].tolist(),
                  "parity": "".join("1" if p else "0" for p in floor["parity"])},
    }, view


def _step(animation: Animation) -> float:
    """The arrow keys' step: the clip's usual key spacing, or :data:`DEFAULT_STEP`."""
    keys = [c.times for c in animation.channels if c.times.size]
    spacing = np.diff(np.unique(np.concatenate(keys))) if keys else np.zeros(0)
    spacing = spacing[spacing > 1e-6]
    return float(np.median(spacing)) if spacing.size else DEFAULT_STEP


def _bakes(rig: Rig, animations: Sequence[Animation], chosen: Sequence[Deformer],
           arrays: ArrayBlock, limits: Limits, source: str) -> dict:
    """Every deformer's vertex cache of every clip, at :data:`BAKE_FPS`, 16 bits over the
    cache's box, and the merged faces they share."""
    offsets = np.cumsum([0] + [m.positions.shape[0] for m in rig.meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(rig.meshes, offsets, strict=False)])
    clips = []
    for c, animation in enumerate(animations):
        times = clip_times(animation, BAKE_FPS)
        check_posed_bytes(times.size * len(chosen), int(offsets[-1]), len(rig.skeleton), limits,
                          source or f"rig {rig.name!r}")
        per_method = []
        for d in chosen:
            frames = np.concatenate([p.copy() for _f, p, _n in bake_chunks(rig, animation,
                                                                            times, d)])
            lo, hi = frames.min(axis=(0, 1)), frames.max(axis=(0, 1))
            step = np.where(hi > lo, (hi - lo) / 65535.0, 1.0)
            q = np.round((frames - lo) / step).astype(np.uint16)
            per_method.append({"buffer": arrays.add(f"bake{c}_{d.method}", q),
                               "frames": int(times.size), "fps": BAKE_FPS,
                               "lo": lo.tolist(), "step": step.tolist()})
        clips.append(per_method)
    arrays.add("faces", faces.astype(np.uint32))
    return {"names": [d.method for d in chosen], "vertices": int(offsets[-1]), "clips": clips}


def build_page(
    rig: Rig,
    *,
    mode: str = "shaded",
    clip: str | None = None,
    time: float = 0.0,
    size: tuple[int, int] = (640, 480),
    camera: str = "three-quarter",
    camera_motion: str | None = None,
    methods: Sequence[str] = ("lbs",),
    deformer: Deformer | None = None,
    joint: str | None = None,
    limits: Limits = DEFAULT,
    source: str = "",
) -> Page:
    """The page of ``rig``, opening as ``preview RIG -o still.png`` with the same options
    shows it (``clip`` at ``time``, ``mode``, ``joint``, ``camera`` fitted for ``size``,
    ``camera_motion``); the user can change clip, time, mode and joint in the page. With
    several ``methods`` the page also offers them side by side (mode ``methods``, where it
    opens).

    Over 60 lines: it lists what the page holds, each part made by a function above.
    """
    three_dir()  # refused before any work when three.js is missing
    check_request(rig, mode, joint, camera_motion)
    slot = None if joint is None else joint_index(rig, joint)
    initial = rig.animation(clip)
    time = check_clip_time(initial, time, "time")
    chosen = [replace(deformer or Deformer(), method=m) for m in methods]
    check_posed_bytes(FRAMING_SAMPLES * len(chosen) * max(1, len(rig.animations)),
                      sum(m.positions.shape[0] for m in rig.meshes), len(rig.skeleton),
                      limits, source or f"rig {rig.name!r}")
    arrays = ArrayBlock()
    clips, gltf_index, rest = [], 0, None
    for animation in rig.animations:
        view, look = _clip_camera(rig, animation, chosen, camera, size, camera_motion,
                                  animation is initial, limits, source)
        clips.append({"name": animation.label, "duration": animation.duration,
                      "gltf": gltf_index if animation.channels else None,
                      "step": _step(animation), "camera": view})
        gltf_index += bool(animation.channels)
    if not clips:
        rest, look = _clip_camera(rig, None, chosen, camera, size, camera_motion, True,
                                  limits, source)
    nodes, parents = skeleton_joints(rig)
    names = [rig.skeleton.names[int(n)] for n in flat_view(rig).skins[0].joints]
    arrays.add("heat_lut", _u8(heat_colors(np.arange(256) / 255.0)))
    data = {
        "title": rig.name, "clips": clips, "rest_camera": rest,
        "clip": next((k for k, a in enumerate(rig.animations) if a is initial), 0),
        "time": time, "mode": "methods" if len(chosen) > 1 else mode,
        "modes": list(MODES) + (["methods"] if len(chosen) > 1 else []),
        "joint": slot, "joints": names,
        "camera_up": [0.0, 0.0, -1.0] if camera == "top" else [0.0, 1.0, 0.0],
        "skeleton": {"nodes": nodes.tolist(), "parents": parents.tolist()},
        "clay": not rig.scene.materials and not any("COLOR_0" in m.attributes
                                                    for m in rig.meshes),
        "primitives": _weights(rig, arrays),
        "methods": _bakes(rig, rig.animations, chosen, arrays, limits, source)
        if len(chosen) > 1 else None,
        "look": {k: _plain(look[k]) for k in ("lights", "ambient", "background", "clay", "faint",
                                              "wire", "ghost", "bone", "joint", "floor_lit",
                                              "floor_unlit")},
    }
    data["arrays"] = arrays.table
    return Page(title=rig.name or Path(source).stem or "rig", data=data, arrays=arrays.bytes(),
                glb=glb_bytes(rig))


def _plain(value: object) -> object:
    """``value`` with numpy arrays and tuples made JSON lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


#: The size of a rig's thumbnail on ``batch --html``'s index page.
THUMBNAIL_SIZE = (240, 180)


def write_page_and_thumbnail(rig: Rig, page: Path, thumbnail: Path, source: str = "") -> None:
    """``batch --html``'s outputs of one rig: its page (as ``preview RIG -o page``) and a
    small still (:data:`THUMBNAIL_SIZE`, at the start of the first clip) for the index."""
    built = build_page(rig, source=source)  # both made before either is written
    images = render_preview(rig, STILL, size=THUMBNAIL_SIZE, source=source)
    formats.PREVIEW_WRITERS[".html"].function(page, built)
    formats.PREVIEW_WRITERS[".png"].function(thumbnail, images, 24.0)
