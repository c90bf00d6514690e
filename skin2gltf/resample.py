"""Clips on a uniform grid of key times: what ``--resample FPS`` writes.

Pure numpy on :class:`~skin2gltf.rig.Animation` and :class:`~skin2gltf.rig.Channel`; no I/O.
Channels are handled by their ``path`` alone (rotations are slerped, everything else follows the
source's own interpolation), so a new path only needs :func:`skin2gltf.skinning.sample_channel`
to know it.

* A LINEAR or CUBICSPLINE channel becomes LINEAR with one key on every grid time from the clip's
  start to its end, both included (the last step is shorter when the duration is not a whole
  number of frames), each value the source's own value there (``sample_channel``: slerp for
  LINEAR rotations, the glTF Hermite curve for CUBICSPLINE).
* A STEP channel stays STEP and keeps its own switch times (a key where the value changes, plus
  its first and last key): snapping a switch to the grid would move it in time.

So the clip's start and end (its duration), the first and last pose (a loop's seam) and every
translation at the grid times (root motion) are those of the source.

Between grid times the result is not: a clip keyed at 24 fps and resampled at 30 cuts the
corners of its curves between the new keys. :func:`resample_with_report` measures that error
against the input on the skinned mesh (:func:`skin2gltf.keyerror.clip_error`: every key time of
either clip and the midpoints) and warns above :data:`RESAMPLE_WARN` of the diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from . import quat
from .dtypes import F64
from .errors import Skin2GltfError
from .keyerror import ClipError, clip_error, key_times
from .playback import MAX_SAMPLES, key_spacing
from .quantize import NORMALIZED_PATHS, output_bytes
from .rig import Animation, Channel, Rig
from .skinning import sample_channel, with_max_influences

# A grid time within this many frames of the clip's end is the end: float noise in t * fps, and
# key times a glTF stores as float32 (which must stay strictly increasing).
_SNAP_FRAMES = 1e-3
#: Resampling that moves a vertex farther than this fraction of the diagonal from the input (a
#: millimetre on a figure a metre tall) is warned about.
RESAMPLE_WARN = 1e-3


def clip_range(animation: Animation) -> tuple[float, float]:
    """``(start, end)`` seconds of a clip: its earliest and latest key over all channels."""
    times = [c.times for c in animation.channels if c.times.size]
    if not times:
        return 0.0, 0.0
    return float(min(t[0] for t in times)), float(max(t[-1] for t in times))


def uniform_times(start: float, end: float, fps: float) -> F64:
    """Times ``start + i / fps`` up to ``end``, with ``end`` itself always the last time.

    Parameters
    ----------
    start, end : seconds, ``end >= start``.
    fps : keys per second, positive.

    Returns
    -------
    (K,) float64 strictly increasing; ``[start]`` when ``end == start``.
    """
    if not np.isfinite(fps) or fps <= 0:
        raise Skin2GltfError(f"{fps} is not a positive number of frames per second",
                             option="resample")
    span = float(end) - float(start)
    frames = span * fps
    if frames + 1 > MAX_SAMPLES:
        raise Skin2GltfError(f"{fps:g} fps makes {frames:.3g} keys; at most {MAX_SAMPLES:,}",
                             option="resample")
    whole = int(np.floor(frames + _SNAP_FRAMES))
    times = start + np.arange(whole + 1, dtype=np.float64) / fps
    if frames - whole > _SNAP_FRAMES:
        times = np.append(times, end)
    times[-1] = end
    return times


def step_switches(channel: Channel) -> Channel:
    """A STEP channel with only its first key, its keys where the value changes, and its last."""
    v = channel.values
    changed = np.any(v[1:] != v[:-1], axis=tuple(range(1, v.ndim)))
    keep = np.concatenate([[True], changed])
    keep[-1] = True
    return replace(channel, times=channel.times[keep], values=v[keep])


def resample_channel(channel: Channel, times: ArrayLike) -> Channel:
    """The channel sampled at ``times`` (K,) as LINEAR keys; STEP channels keep their switches.

    Values come from :func:`skin2gltf.skinning.sample_channel` (slerp for LINEAR rotations, the
    source's interpolation otherwise), so at every time in ``times`` the result equals the source.
    """
    if channel.interpolation == "STEP":
        return step_switches(channel)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    values = sample_channel(channel, t)
    return replace(channel, times=t, values=values, interpolation="LINEAR")


def resample_animation(animation: Animation, fps: float) -> Animation:
    """Every channel of the clip on one uniform grid at ``fps`` from its start to its end.

    All LINEAR channels share the same key times (so a glTF stores them once).
    """
    start, end = clip_range(animation)
    grid = uniform_times(start, end, fps)
    return replace(animation, channels=[resample_channel(c, grid) for c in animation.channels])


def resample_rig(rig: Rig, fps: float) -> Rig:
    """The rig with every clip resampled at ``fps`` (see :func:`resample_animation`)."""
    return replace(rig, animations=[resample_animation(a, fps) for a in rig.animations])


def key_count(animation: Animation) -> int:
    """Keys over all channels (a key of two channels at one time counts twice)."""
    return int(sum(c.times.shape[0] for c in animation.channels))


def animation_bytes(animations: list[Animation]) -> int:
    """Bytes of key data a glTF holds for these clips: float32 times, float32 or normalized
    integer values.

    Counted as :mod:`skin2gltf.io.gltf_write` stores them: one input accessor per distinct list
    of key times and one output accessor per distinct list of values (each shared by the
    samplers that use it; rotation and weights values as normalized integers where those hold
    them exactly, :func:`skin2gltf.quantize.output_bytes`), without the padding to 4 bytes
    between them.
    """
    inputs: set[bytes] = set()
    outputs: set[tuple] = set()
    total = 0
    for a in animations:
        for c in a.channels:
            key = c.times.astype("<f4").tobytes()
            if key not in inputs:
                inputs.add(key)
                total += len(key)
            values = c.values
            if c.path == "rotation" and c.interpolation != "CUBICSPLINE":
                values = quat.make_continuous(values, axis=0)
            out = (c.path in NORMALIZED_PATHS, values.shape[1:], values.tobytes())
            if out not in outputs:
                outputs.add(out)
                total += output_bytes(c.path, values)
    return total


@dataclass
class ResampleReport:
    """What :func:`resample_with_report` did to one clip: keys over all channels and bytes
    (:func:`animation_bytes`) before and after, and the error against the input clip."""

    clip: str
    fps: float
    keys_before: int
    keys_after: int
    bytes_before: int
    bytes_after: int
    error: ClipError


def key_rate(animation: Animation) -> float | None:
    """Keys per second of a clip whose distinct key times lie on a grid ``i / rate`` from 0
    (:func:`skin2gltf.playback.key_spacing`, the one frame-rate rule), rounded to a whole
    number within a thousandth; None when they do not."""
    dt = key_spacing(key_times(animation))
    if dt is None:
        return None
    rate = 1.0 / dt
    return float(round(rate)) if abs(rate - round(rate)) <= 1e-3 * rate else rate


def _loss_warning(animation: Animation, fps: float, error: ClipError) -> str:
    rate = key_rate(animation)
    if rate is None:
        keep = "its keys are not evenly spaced, so no rate keeps every one of them"
    else:
        keep = (f"its keys are {rate:g} a second, so --resample {rate:g} (or {2 * rate:g}) "
                f"keeps every one of them")
    return (f"{animation.title} resampled at {fps:g} fps is {error.relative:.3g} of the diagonal "
            f"off the input ({error.measured:.3g} m, warned above {RESAMPLE_WARN:g}): {keep}; "
            f"--simplify TOL without --resample makes the file smaller within TOL")


def resample_with_report(rig: Rig, fps: float, max_influences: int | None = 4
                         ) -> tuple[Rig, list[ResampleReport]]:
    """The rig resampled at ``fps`` (:func:`resample_rig`), one report per clip, and a line in
    ``rig.warnings`` for each clip that is more than :data:`RESAMPLE_WARN` of the diagonal off
    the input.

    The error is that of every vertex as a viewer shows the written file (each vertex's
    ``max_influences`` heaviest joints, renormalised; None: every influence), against the input
    clip played as a viewer plays it (:func:`skin2gltf.keyerror.clip_error`).
    """
    out = resample_rig(rig, fps)
    shown = rig if max_influences is None else with_max_influences(rig, max_influences)
    reports, warnings = [], []
    for a, b in zip(rig.animations, out.animations, strict=True):
        error = clip_error(shown, a, b)
        reports.append(ResampleReport(a.title, float(fps), key_count(a), key_count(b),
                                      animation_bytes([a]), animation_bytes([b]), error))
        if error.relative > RESAMPLE_WARN:
            warnings.append(_loss_warning(a, fps, error))
    return replace(out, warnings=[*rig.warnings, *warnings]), reports
