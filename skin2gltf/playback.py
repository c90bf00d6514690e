"""Turning a list of key poses into a clip: playback modes, interpolation, root motion.

Pure numpy. A key pose is the local translation and rotation of every joint.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import quat
from .errors import Skin2GltfError
from .rig import Animation, Channel, Skeleton

PLAYBACKS = ("once", "loop", "pingpong")
TIME_TOLERANCE = 1e-9  # seconds (relative to the clip's length, when longer than 1 s)
INTERPOLATION_NAMES = {"linear": "LINEAR", "step": "STEP"}


def key_order(count: int, playback: str) -> np.ndarray:
    """Indices of the keys in play order.

    ``once``: 0 1 .. K-1. ``loop``: 0 1 .. K-1 0 (the last key blends back into the first).
    ``pingpong``: 0 1 .. K-1 .. 1 0 (four keys play as 0 1 2 3 2 1 0). One key plays once.
    """
    if playback not in PLAYBACKS:
        raise Skin2GltfError(f"--playback: {playback!r} is not one of {', '.join(PLAYBACKS)}")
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
        raise Skin2GltfError(f"--seconds-per-key: {seconds_per_key} is not a positive number")
    if interpolation not in INTERPOLATION_NAMES:
        raise Skin2GltfError(
            f"--interpolation: {interpolation!r} is not one of {', '.join(INTERPOLATION_NAMES)}"
        )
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

    The one rule for every time option (``--time``, ``--start``, ``--end``): a time outside
    the clip is an error naming the clip's range, never silently clamped. A value within
    rounding (:data:`TIME_TOLERANCE`) of an end is taken as that end.
    """
    duration = animation.duration if animation is not None else 0.0
    eps = TIME_TOLERANCE * max(1.0, duration)
    t = float(t)
    if not np.isfinite(t) or t < -eps or t > duration + eps:
        raise Skin2GltfError(f"{option}: {t:g} s is outside {clip_range(animation)}")
    return min(max(t, 0.0), duration)


def is_seamless(skeleton: Skeleton, animation: Animation | None) -> bool:
    """True when the clip ends in the pose it starts in: a loop or a ping-pong.

    Every channel's value at the clip's end is compared with its value at 0, except root
    translations (root motion is travel, not pose). Such a clip, played over and over, shows
    its first frame again at the seam, so a movie of it leaves out the frame at the end.
    """
    from .skinning import sample_channel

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
