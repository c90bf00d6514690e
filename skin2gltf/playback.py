"""The time rule: what a time means for a clip, and which times are sampled.

One module decides it for every command: key poses into a clip (playback modes ``once``,
``loop``, ``pingpong``; interpolation; root motion), the clip's range and the check of every
time option against it (:func:`check_clip_time`), seams (:func:`is_seamless`), the sample
times of a bake or a report (:func:`sample_times`, :func:`clip_times`) and the times a preview
shows (:func:`preview_times`). Pure numpy. A key pose is the local translation and rotation of
every joint.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import quat
from .dtypes import F64
from .errors import Skin2GltfError
from .rig import Animation, Channel, Skeleton
from .skinning import sample_channel

PLAYBACKS = ("once", "loop", "pingpong")
TIME_TOLERANCE = 1e-9  # seconds (relative to the clip's length, when longer than 1 s)
INTERPOLATION_NAMES = {"linear": "LINEAR", "step": "STEP"}
MAX_SAMPLES = 1_000_000  # sample times of one evaluation: a bound against absurd --fps
STILL, SHEET, MOVIE = "still", "sheet", "movie"  # what a preview shows: see preview_times
FRAMING_SAMPLES = 48  # poses sampled over the clip to frame the camera for stills
MAX_FRAMES = 10_000  # rendered frames of one movie
FPS_RANGE = (0.01, 100.0)  # GIF stores whole centiseconds between frames


def key_order(count: int, playback: str) -> np.ndarray:
    """Indices of the keys in play order.

    ``once``: 0 1 .. K-1. ``loop``: 0 1 .. K-1 0 (the last key blends back into the first).
    ``pingpong``: 0 1 .. K-1 .. 1 0 (four keys play as 0 1 2 3 2 1 0). One key plays once.
    """
    if playback not in PLAYBACKS:
        raise Skin2GltfError(f"{playback!r} is not one of {', '.join(PLAYBACKS)}",
                             option="playback")
    fwd = np.arange(count)
    if count < 2 or playback == "once":
        return fwd
    if playback == "loop":
        return np.append(fwd, 0)
    return np.concatenate([fwd, fwd[-2::-1]])


def clip_from_keys(
    skeleton: Skeleton,
    key_translations: ArrayLike,
    key_rotations: ArrayLike,
    *,
    name: str = "clip",
    seconds_per_key: float = 1.0,
    playback: str = "loop",
    interpolation: str = "linear",
    root_motion: ArrayLike | None = None,
) -> Animation:
    """A clip playing key poses ``(K, N, 3)`` translations and ``(K, N, 4)`` xyzw rotations.

    One key every ``seconds_per_key`` seconds in the order of :func:`key_order`. A translation
    and a rotation channel is made for every joint whose keys are not all its rest pose.
    ``root_motion`` (3,) is added to every root joint's translation, growing linearly from 0 to
    the full offset over one forward pass (and back over the backward pass of ``pingpong``).
    """
    kt = np.asarray(key_translations, dtype=np.float64)
    kq = np.asarray(key_rotations, dtype=np.float64)
    n = len(skeleton)
    if kt.ndim != 3 or kt.shape[1:] != (n, 3) or kq.shape != kt.shape[:2] + (4,):
        raise Skin2GltfError(f"key poses must be (K, {n}, 3) and (K, {n}, 4)")
    if not seconds_per_key > 0 or not np.isfinite(seconds_per_key):
        raise Skin2GltfError(f"{seconds_per_key} is not a positive number",
                             option="seconds_per_key")
    if interpolation not in INTERPOLATION_NAMES:
        raise Skin2GltfError(f"{interpolation!r} is not one of {', '.join(INTERPOLATION_NAMES)}",
                             option="interpolation")
    kq = quat.make_continuous(kq, axis=0)
    order = key_order(kt.shape[0], playback)
    times = np.arange(order.size, dtype=np.float64) * seconds_per_key
    t_seq = kt[order].copy()
    q_seq = quat.make_continuous(kq[order], axis=0)

    moving = np.zeros(n, dtype=bool)
    if root_motion is not None:
        d = np.asarray(root_motion, dtype=np.float64).reshape(3)
        # Fraction of the forward pass reached at each key: up to 1 at the turning key, back
        # to 0 at the end of a pingpong.
        k = kt.shape[0]
        forward_keys = order.size - 1 if playback != "pingpong" else k - 1
        frac = np.arange(order.size) / max(forward_keys, 1)
        if playback == "pingpong":
            frac = np.minimum(frac, 2.0 - frac)
        roots = skeleton.parents < 0
        t_seq[:, roots] += frac[:, None, None] * d
        if np.any(d != 0.0):
            moving |= roots
    rest_t, rest_q = skeleton.translations, skeleton.rotations
    moving |= np.any(np.abs(t_seq - rest_t) > 1e-12, axis=(0, 2))
    same_rot = np.abs(np.sum(q_seq * rest_q, axis=-1)) > 1.0 - 1e-12
    moving |= ~np.all(same_rot, axis=0)

    kind = INTERPOLATION_NAMES[interpolation]
    channels: list[Channel] = []
    for j in np.flatnonzero(moving):
        channels.append(Channel(int(j), "translation", times, t_seq[:, j], kind))
        channels.append(Channel(int(j), "rotation", times, q_seq[:, j], kind))
    return Animation(name, channels)


def clip_range(animation: Animation | None) -> str:
    """The clip and its time range in words, for messages: ``clip 'walk' (0 to 3 s)``."""
    if animation is None:
        return "the bind pose (the rig has no clip: only time 0)"
    return f"{animation.title} (0 to {animation.duration:g} s)"


def check_clip_time(animation: Animation | None, t: float, option: str) -> float:
    """``t`` (seconds) when it lies within the clip (0 to its duration), else raise.

    The one rule for every time option (``time``, ``start``, ``end``): a time outside
    the clip is an error naming the clip's range, never silently clamped. A value within
    rounding (:data:`TIME_TOLERANCE`) of an end is taken as that end. ``option`` is the
    parameter the time came from (``"start"``), carried by the error as data.
    """
    duration = animation.duration if animation is not None else 0.0
    eps = TIME_TOLERANCE * max(1.0, duration)
    t = float(t)
    if not np.isfinite(t) or t < -eps or t > duration + eps:
        raise Skin2GltfError(f"{t:g} s is outside {clip_range(animation)}", option=option)
    return min(max(t, 0.0), duration)


def check_range(animation: Animation | None, start: float | None,
                end: float | None) -> tuple[float, float]:
    """``(start, end)`` seconds, each within the clip (:func:`check_clip_time`) and in order;
    ``start`` defaults to 0 and ``end`` to the clip's duration."""
    duration = animation.duration if animation is not None else 0.0
    a = 0.0 if start is None else check_clip_time(animation, start, "start")
    b = duration if end is None else check_clip_time(animation, end, "end")
    if b < a:
        raise Skin2GltfError(f"{b:g} s is before --start {a:g} s", option="end")
    return a, b


def is_seamless(skeleton: Skeleton, animation: Animation | None) -> bool:
    """True when the clip ends in the pose it starts in: a loop or a ping-pong.

    Every channel's value at the clip's end is compared with its value at 0, except root
    translations (root motion is travel, not pose). Such a clip, played over and over, shows
    its first frame again at the seam, so a movie of it leaves out the frame at the end.
    """
    if animation is None or animation.duration <= 0.0:
        return False
    ends = np.array([0.0, animation.duration])
    for c in animation.channels:
        if c.path == "translation" and skeleton.parents[c.node] < 0:
            continue
        a, b = sample_channel(c, ends)
        if c.path == "rotation":
            # The angle between the two, whatever their lengths: keys read from float32
            # are unit only to about 1e-7, and an end equal to the start is the same pose.
            scale = float(np.sqrt(float(np.dot(a, a)) * float(np.dot(b, b))))
            same = abs(float(np.dot(a, b))) >= (1.0 - 1e-12) * scale
        else:
            same = bool(np.allclose(a, b, rtol=1e-9, atol=1e-12))
        if not same:
            return False
    return True


def sample_times(duration: float, fps: float) -> F64:
    """Sample times ``0, 1/fps, ...`` up to and including ``duration`` when it falls on a frame.

    A clip of zero duration (a bind pose) gives the single time 0.
    """
    n = int(np.floor(duration * fps + 1e-6)) + 1
    return np.arange(n, dtype=np.float64) / fps


def clip_times(
    animation: Animation | None,
    fps: float,
    start: float | None = None,
    end: float | None = None,
) -> F64:
    """Sample times of a clip at ``fps`` from ``start`` (default 0) to ``end`` (default the
    clip's duration), both included when they fall on a sample.

    ``start`` and ``end`` must lie within the clip (0 to its duration) and in order; anything
    else raises a ``Skin2GltfError`` naming the option and the clip's range.
    """
    if not np.isfinite(fps) or fps <= 0:
        raise Skin2GltfError(f"{fps} is not a positive number", option="fps")
    a, b = check_range(animation, start, end)
    count = np.floor((b - a) * fps + 1e-6) + 1
    if count > MAX_SAMPLES:
        raise Skin2GltfError(f"{fps:g} samples {b - a:g} s {count:.3g} times; at most "
                             f"{MAX_SAMPLES:,}", option="fps")
    return a + sample_times(b - a, fps)


def check_bake_times(times: ArrayLike, where: object) -> F64:
    """``times`` (F,) float64 when they can be baked: at least one, finite and strictly
    increasing; else a ``Skin2GltfError`` said of ``where`` (the output file)."""
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.size == 0:
        raise Skin2GltfError(f"{where}: no times to bake")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise Skin2GltfError(f"{where}: bake times must be finite and strictly increasing")
    return t


def preview_times(
    animation: Animation | None,
    kind: str,
    *,
    time: float = 0.0,
    fps: float = 24.0,
    sheet: tuple[int, int] | None = None,
    start: float | None = None,
    end: float | None = None,
    seamless: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Times to pose (for framing) and indices of those to render.

    A still (:data:`STILL`) shows ``time`` (framed over the whole clip), a sheet ``cols *
    rows`` evenly spaced times from ``start`` to ``end`` (both included), a movie every frame
    at ``fps`` from ``start`` to ``end``. Every time must lie within the clip (see
    :func:`check_clip_time`). A movie of a whole ``seamless`` clip (a loop or a ping-pong,
    :func:`is_seamless`) leaves out the frame at the end, which would repeat the first: it
    holds ``ceil(duration * fps)`` frames and plays for exactly the clip's duration.
    """
    duration = animation.duration if animation is not None else 0.0
    if kind == STILL:
        time = check_clip_time(animation, time, "time")
        frame = np.linspace(0.0, duration, FRAMING_SAMPLES)
        times = np.unique(np.append(frame, time))
        return times, np.array([int(np.searchsorted(times, time))])
    a, b = check_range(animation, start, end)
    if kind == SHEET:
        assert sheet is not None
        times = np.linspace(a, b, sheet[0] * sheet[1])
        return times, np.arange(times.size)
    if not np.isfinite(fps) or not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise Skin2GltfError(f"{fps:g} is not between {FPS_RANGE[0]:g} and {FPS_RANGE[1]:g}",
                             option="fps")
    if (b - a) * fps + 1 > MAX_FRAMES:
        raise Skin2GltfError(f"{fps:g} over {b - a:g} s is more than {MAX_FRAMES:,} frames",
                             option="fps")
    times = a + sample_times(b - a, fps)
    if seamless and a == 0.0 and b == duration and times.size > 1:
        times = times[times < duration - 1e-9 * max(1.0, duration)]
    return times, np.arange(times.size)


#: Frame rates a clip's key spacing is snapped to when every key is within float32 precision
#: of it (NTSC rates among them), with the rounded frame times BVH files write for them
#: (``0.0083333`` for 120 fps).
NICE_FPS = (1, 2, 4, 5, 6, 8, 10, 12, 15, 24000 / 1001, 24, 25, 30000 / 1001, 30, 48, 50,
            60000 / 1001, 60, 72, 90, 100, 120, 144, 240)
NICE_FRAME_TIMES = tuple(sorted({float(f"{1.0 / f:.{d}g}") for f in NICE_FPS for d in (4, 5, 6, 7)}
                                | {1.0 / f for f in NICE_FPS}))
_F32_EPS = float(np.finfo(np.float32).eps)


def _on_grid(keys: F64, dt: float, tolerance: F64) -> bool:
    """True when every key is a whole number of ``dt`` from 0 within ``tolerance`` (per key);
    the first key need not be at 0 (frames before it hold its pose)."""
    if not (np.isfinite(dt) and dt > 0.0):
        return False
    n = np.round(keys / dt)
    return bool(n[0] >= 0 and np.all(np.diff(n) > 0)
                and np.all(np.abs(keys - n * dt) <= tolerance))


def key_spacing(keys: F64, hint: float | None = None) -> float | None:
    """The frame time of keys (K,) that lie on a grid ``i * dt`` from 0, or None.

    Keys read from glTF are float32, so each may be off its frame by half a float32 step of its
    time: the tolerance is 1e-4 of a frame plus 2 float32 epsilons of the key's time. ``hint``
    (the source's own frame time) wins when the keys fit it and two of them are one frame
    apart. Else ``dt`` is the least-squares
    fit of ``t_i = n_i dt`` over all keys, snapped to a rate of :data:`NICE_FRAME_TIMES` when
    every key is within float32 precision of that rate's grid (the nearest such rate).
    """
    keys = np.asarray(keys, dtype=np.float64)
    if keys.size < 2:
        return None
    steps = np.diff(keys)
    # The source's frame time, unless the keys are on a coarser grid (a clip resampled to a
    # lower rate keeps its extras, but not one key a frame).
    if (hint is not None and steps.min() <= hint * (1.0 + 1e-3)
            and _on_grid(keys, hint, 1e-4 * hint + 2 * _F32_EPS * keys)):
        return float(hint)
    # The typical step, or the shortest where keys were dropped (a simplified clip).
    for dt0 in dict.fromkeys((float(np.median(steps)), float(steps.min()))):
        if not dt0 > 0.0:
            return None
        n = np.round(keys / dt0)
        dt = float(np.dot(n, keys) / np.dot(n, n))
        if _on_grid(keys, dt, 1e-4 * dt + 2 * _F32_EPS * keys):
            break
    else:
        return None
    precise = 2 * _F32_EPS * np.maximum(keys, dt)
    nice = [c for c in NICE_FRAME_TIMES if abs(c - dt) <= 1e-3 * dt and _on_grid(keys, c, precise)]
    return min(nice, key=lambda c: abs(c - dt)) if nice else dt
