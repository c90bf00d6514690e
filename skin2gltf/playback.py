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
