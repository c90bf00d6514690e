"""Fewer keys, with the error bounded on the skinned mesh: what ``--simplify TOL`` does.

Pure numpy on a :class:`~skin2gltf.rig.Rig` and one of its clips; no I/O. The promise: every
vertex of the simplified clip stays within ``TOL`` times the bounding-box diagonal of the input
clip's vertices from where the input clip puts it (the clip itself, or the one it was resampled
from: ``reference``, so that TOL bounds the total), at every time of a dense grid: every key
time of the clip and three evenly spaced times between each two consecutive ones
(:data:`SUBDIVISIONS`), or only the midpoint in a clip with more than 1,000 key times
(:data:`LONG_CLIP_KEYS`; a clip keyed at 30 fps is then checked 60 times a second), and every
key time of the reference with the midpoints (:func:`skin2gltf.keyerror.error_times`), as the
keys are stored: rotations on the int16 lattice, played as they are (three.js) and normalised
(Babylon.js, Blender).

How, and why it is small and fast:

1. **Keys.** Each channel is reduced bottom-up against a per-key tolerance in its own units
   (:func:`reduce_keys`): an angle for rotations (the distance budget over the lever arm, the
   farthest vertex that the node or any joint below it moves), a distance for translations, a
   factor for scales, the budget shared among the channels of a chain (:func:`_initial_eps`).
   The first and last key stay (the loop seam, the root motion and the clip's duration do not
   move); a channel that stays within its tolerance of its first key keeps that one key, and one
   that stays within it of its node's rest value is left out (the node's own value then holds).
   STEP channels keep only the keys whose value moves away from the held one; CUBICSPLINE
   channels are first turned into LINEAR keys at the dense grid's times.
2. **Shared key times.** A glTF stores a list of key times once for every sampler using it, so
   channels on the same source times may share one reduction (:func:`reduce_shared_keys`) where
   that costs fewer bytes than each its own (:func:`_share_times`; a hand-keyed clip's channels
   bend at the same times). Channels that move exactly alike (the two sides of a symmetric rig)
   are simplified as one, so that the writer stores their keys once.
3. **Values.** The values at the kept keys are not the source's own but a least-squares fit to
   every source key (:func:`fit_keys`; slerp-exact for rotations, weighted by each key's
   tolerance), which halves the error of a chord through a curve. Rotations are then put on the
   int16 lattice (:func:`skin2gltf.quantize.snorm16_rotations`: 8 bytes a key instead of 16)
   unless the channel's tolerance is too small for that (:data:`QUANT_ANGLE`).
4. **Verification** on the dense grid with a bound, not with a full skinning per time: a
   vertex's linear-blend error is ``|sum_k w_k (G_k - G'_k) B_k^-1 p| <= max_k |(G_k - G'_k) c|``
   over the corners ``c`` of the box that holds joint k's vertices in k's bind frame (the error is
   convex in the point and the weights sum to 1; weights that sum to more scale the bound). That
   is ``frames x joints x 8`` small products instead of ``frames x vertices x influences``. The
   first tolerances are generous (:data:`_FIRST_SHARE`); where the bound exceeds the clip's
   tolerance, the channels of the offending joint and its ancestors get a smaller tolerance at the
   keys around that time, in proportion to the excess, and only there are keys chosen and fitted
   again (between the kept keys around them) and the frames bounded again. Against a reference
   (a resampled clip's input), the bound of the unsimplified keys themselves is what they cannot
   do better than: the first tolerances share what it leaves of the clip's (:func:`_limit`).
5. **Measurement** of every vertex (:class:`skin2gltf.keyerror.Poser`, linear blend skinning
   as matrix products)
   at up to :data:`MAX_MEASURE_TIMES` times (half evenly spread, which also give the diagonal,
   half where the bound is largest); the worst vertex distance is reported. Should it ever exceed
   the tolerance (a deformation the bound does not model, e.g. morph weights), all tolerances are
   quartered and the clip is simplified again. The measurement and the diagonal are exact but
   pose only the pieces of each mesh (the vertices one joint moves most) at the times where a
   bound of their own, morph deltas included, cannot rule them out (``Poser.worst``,
   ``Poser.diagonal``).
6. **Every clip at once.** :func:`simplify_rig` prepares the rig once (flat view, Poser, joint
   boxes, subtree masks: :class:`_Prepared`) and hands the clips, most keys first, to a map
   (``map_clips``; the CLI's is :func:`skin2gltf.workers.parallel_map`, one forked process per
   CPU): each clip's result depends on nothing but its own keys, so the rig is the same.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import quat, transforms
from .dtypes import F64, I64
from .errors import Skin2GltfError
from .keyerror import (
    MAX_MEASURE_TIMES,
    MEASURE_BUDGET,
    MEASURE_TIMES,
    error_times,
    measure_count,
    spread_times,
)
from .keyerror import Poser as _Poser
from .keyerror import bound_from_world as _bound_from_world
from .keyerror import corners as _corners
from .keyerror import influences as _influences
from .quantize import snorm16_rotations
from .resample import animation_bytes, key_count, resample_channel
from .rig import PATH_WIDTH, Animation, Channel, Rig
from .skinning import (
    flat_view,
    forward_kinematics,
    rest_world,
    sample_channel,
    with_max_influences,
    world_matrices,
)

SUBDIVISIONS = 4  # dense grid: every source key time and 3 evenly spaced times between two,
LONG_CLIP_KEYS = 1000  # ... or only the midpoint for clips with more distinct key times
__all__ = ["MAX_MEASURE_TIMES", "MEASURE_BUDGET", "MEASURE_TIMES", "SimplifyReport",
           "dense_times", "fit_keys", "reduce_keys", "reduce_shared_keys", "simplify_animation",
           "simplify_rig"]
#: Each channel's first tolerance, as a share of the clip's (divided among the channels of a
#: chain, see :func:`_initial_eps`): generous, since verification then tightens it where the
#: mesh moves too far, and only there.
_FIRST_SHARE = 4.0
#: About the largest rotation (radians) that putting a unit quaternion on the int16 lattice
#: costs (:func:`skin2gltf.quantize.snorm16_rotations`); a rotation channel whose tolerance falls
#: below :data:`_QFLOOR` times this keeps float32 keys.
QUANT_ANGLE = 1e-4
_QFLOOR = 0.5
_MIN_WEIGHT_RATIO = 1e-5  # a key's fit weight is (largest tolerance / its own)^2, at most 1e10
_MAX_PASSES = 40
#: What a list of key times costs a glTF beyond its 4 bytes a key: its accessor and buffer view
#: in the JSON (about 160 bytes as :mod:`skin2gltf.io.gltf_write` writes them, with min and
#: max). A channel that leaves a shared list of times for its own pays it.
TIMES_ACCESSOR_BYTES = 160
_MAX_RETRIES = 3


@dataclass
class SimplifyReport:
    """What :func:`simplify_animation` did to one clip.

    Attributes
    ----------
    clip : the clip in words (``clip 'walk'``, ``clip 0`` if unnamed).
    keys_before, keys_after : keys over all channels.
    bytes_before, bytes_after : float32 key bytes as a glTF stores them
        (:func:`skin2gltf.resample.animation_bytes`).
    diagonal : bounding-box diagonal of the unsimplified clip's vertices (metres).
    tolerance : the allowed vertex error, metres (TOL x diagonal).
    bound : the largest error bound over the dense grid, metres (<= tolerance).
    measured : the worst vertex distance between the two clips measured with ``pose``, metres.
    dense_times : times in the dense grid; measured_times : times posed on every vertex.
    passes : verification passes on the dense grid.
    """

    clip: str
    keys_before: int
    keys_after: int
    bytes_before: int
    bytes_after: int
    diagonal: float
    tolerance: float
    bound: float
    measured: float
    dense_times: int
    measured_times: int
    passes: int


def dense_times(animation: Animation, subdivisions: int | None = None) -> F64:
    """Every key time of the clip and ``subdivisions - 1`` evenly spaced times between two.

    ``subdivisions`` defaults to :data:`SUBDIVISIONS`, or 2 above :data:`LONG_CLIP_KEYS` key times.

    Returns
    -------
    (F,) float64 strictly increasing.
    """
    keys = np.unique(np.concatenate([c.times for c in animation.channels] or [np.zeros(1)]))
    if subdivisions is None:
        subdivisions = SUBDIVISIONS if keys.size <= LONG_CLIP_KEYS else 2
    if keys.size < 2 or subdivisions < 2:
        return keys
    u = np.arange(subdivisions) / subdivisions
    inner = keys[:-1, None] + u[None, :] * np.diff(keys)[:, None]
    return np.append(inner.reshape(-1), keys[-1])


# --- one channel ---------------------------------------------------------------------------------


def _distance(path: str, a: F64, b: F64) -> F64:
    """Per-key distance (n,) between values (n, C): an angle for rotations, else Euclidean."""
    if path == "rotation":
        sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
        chord = np.linalg.norm(a - sign * b, axis=-1)
        return 4.0 * np.arcsin(np.minimum(chord / 2.0, 1.0))
    return np.linalg.norm(a - b, axis=-1)


def _between(path: str, va: F64, vb: F64, u: F64) -> F64:
    """Values at fractions ``u`` (n,) between keys ``va`` and ``vb`` (n, C), as glTF does."""
    if path == "rotation":
        return quat.slerp(va, vb, u)
    return va + u[:, None] * (vb - va)


def _independent(removable: NDArray) -> NDArray:
    """Every other entry of each run of True: no two neighbours are removed in one round."""
    n = removable.shape[0]
    start = removable & ~np.concatenate([[False], removable[:-1]])
    first = np.maximum.accumulate(np.where(start, np.arange(n), 0))
    return removable & ((np.arange(n) - first) % 2 == 0)


def reduce_keys(path: str, interpolation: str, times: F64, values: F64, eps: F64) -> NDArray:
    """Which keys to keep so that the kept ones reproduce every key within ``eps``.

    Parameters
    ----------
    path : the channel's path ('rotation' is compared by angle, others by Euclidean distance).
    interpolation : 'LINEAR' or 'STEP'.
    times : (K,) key times; values : (K, C) key values (xyzw for rotations).
    eps : (K,) the largest error allowed at each key, in the path's units (radians for rotations).

    Returns
    -------
    (K,) bool mask. The first key is always kept, and the last unless the channel stays within
    ``eps`` of its first key everywhere (then only the first is kept).

    Notes
    -----
    Bottom-up, in rounds, all in numpy: each round finds every kept key whose removal keeps
    every source key of the merged span within ``eps`` (a LINEAR span is interpolated between
    its two ends, a STEP span holds the key before), and removes every other one of each run of
    such keys, so that no two merged spans overlap unchecked. About log2(K) rounds of O(K) work.
    :func:`reduce_shared_keys` does the same for channels that share their key times.
    """
    return reduce_shared_keys([path], interpolation, times, [values], [eps])


def reduce_shared_keys(paths: list[str], interpolation: str, times: F64, values: list[F64],
                       eps: list[F64], keep: NDArray | None = None,
                       free: NDArray | None = None) -> NDArray:
    """One set of keys for several channels on the same key ``times`` (K,): a key goes only if
    every channel still reproduces each of its keys within its own ``eps`` without it.

    ``paths``, ``values`` ((K, C) each) and ``eps`` ((K,) each) are per channel; see
    :func:`reduce_keys`, which this is for one channel. With ``free`` (K,) bool, only those
    keys are reconsidered: the others keep their state in ``keep`` (K,) bool (the free ones
    start kept), so the keys change only between the kept keys around the free ones. Returns
    the (K,) bool mask.
    """
    k = times.shape[0]
    if free is not None:
        keep = np.asarray(keep, dtype=bool) | free
    else:
        keep = np.ones(k, dtype=bool)
    if k == 1:
        return keep
    if free is None and all(np.all(_distance(p, np.broadcast_to(v[0], v.shape), v) <= e)
                            for p, v, e in zip(paths, values, eps, strict=True)):
        keep[1:] = False
        return keep
    # Keys whose error a removal can change: all, or (with ``free``) those between the kept
    # keys around the free ones, which is where every free key's spans lie.
    idx = np.arange(k) if free is None else np.flatnonzero(free)
    step = interpolation == "STEP"
    while True:
        kept = np.flatnonzero(keep)
        m = kept.shape[0]
        if m <= 2 or idx.size == 0:
            break
        seg = np.searchsorted(kept, idx, side="right") - 1  # kept key at or before each key
        worst = np.full(m, -np.inf)
        for path, v, e in zip(paths, values, eps, strict=True):
            if step:
                # Removing kept key r makes the keys from it to the next kept one hold r - 1.
                sel = (seg >= 1) & (seg <= m - 2)
                j, r = idx[sel], seg[sel]
                np.maximum.at(worst, r, _distance(path, v[kept[r - 1]], v[j]) - e[j])
                continue
            # Key j lies in the span of kept key r = seg (right part) and r = seg + 1 (left
            # part, unless j is itself kept).
            for r, part in ((seg, (seg >= 1) & (seg <= m - 2)),
                            (seg + 1, (seg + 1 <= m - 2) & (kept[seg] != idx))):
                j = idx[part]
                rr = r[part]
                a, b = kept[rr - 1], kept[rr + 1]
                u = (times[j] - times[a]) / (times[b] - times[a])
                err = _distance(path, _between(path, v[a], v[b], u), v[j])
                np.maximum.at(worst, rr, err - e[j])
        removable = worst <= 0.0
        removable[[0, m - 1]] = False
        if free is not None:
            removable &= free[kept]
        pick = _independent(removable)
        if not pick.any():
            break
        keep[kept[pick]] = False
    return keep


def _normal_rows(times: F64, values: F64, knots: NDArray, keys: NDArray, weights: F64,
                 slerp: bool) -> tuple[F64, F64, F64]:
    """Normal equations of the least-squares fit of knot values to ``keys`` (indices, with
    their ``weights``), over every knot: diagonal (M + 1,), off-diagonal (M,) between knot s
    and s + 1, right-hand sides (M + 1, C), M = len(knots) - 1 (see :func:`fit_keys`)."""
    m = knots.shape[0] - 1
    seg = np.clip(np.searchsorted(knots, keys, side="right") - 1, 0, m - 1)
    t0, t1 = times[knots[seg]], times[knots[seg + 1]]
    u = (times[keys] - t0) / (t1 - t0)
    a = 1.0 - u
    if slerp:
        # slerp(qa, qb, u) = (sin((1 - u) th) qa + sin(u th) qb) / sin th: linear in the two
        # keys for the angle th between them, taken from the source keys at the knots.
        qa, qb = values[knots[:-1]], values[knots[1:]]
        cos = np.clip(np.sum(qa * qb, axis=1) / (np.linalg.norm(qa, axis=1)
                                                 * np.linalg.norm(qb, axis=1)), -1.0, 1.0)
        th = np.arccos(cos)[seg]
        big = th > 1e-6
        sin = np.sin(np.where(big, th, 1.0))
        a = np.where(big, np.sin(a * th) / sin, a)
        u = np.where(big, np.sin(u * th) / sin, u)
    w = weights
    v = values[keys]
    diag = np.bincount(seg, w * a * a, m + 1) + np.bincount(seg + 1, w * u * u, m + 1)
    off = np.bincount(seg, w * a * u, m)
    rhs = np.stack([np.bincount(seg, w * a * v[:, i], m + 1)
                    + np.bincount(seg + 1, w * u * v[:, i], m + 1)
                    for i in range(v.shape[1])], axis=1)
    return diag, off, rhs


def _solve_tridiagonal(systems: list[tuple[F64, F64, F64]]) -> list[F64]:
    """Solutions of symmetric positive definite tridiagonal systems ``(diag, off, rhs)``
    (n,), (n - 1,), (n, C): the Thomas algorithm run on many systems at once, in groups of
    similar length (each padded with identity rows to its group's longest)."""
    out: list[F64] = [np.zeros((0, 0))] * len(systems)
    order = sorted(range(len(systems)), key=lambda i: systems[i][0].shape[0])
    start = 0
    while start < len(order):
        shortest = max(1, systems[order[start]][0].shape[0])
        stop = start
        while stop < len(order) and systems[order[stop]][0].shape[0] <= 2 * shortest:
            stop += 1
        group = order[start:stop]
        for i, x in zip(group, _thomas([systems[i] for i in group]), strict=True):
            out[i] = x
        start = stop
    return out


def _thomas(systems: list[tuple[F64, F64, F64]]) -> list[F64]:
    big, width = max(d.shape[0] for d, _, _ in systems), max(r.shape[1] for _, _, r in systems)
    count = len(systems)
    diag = np.ones((count, big))
    off = np.zeros((count, big))
    rhs = np.zeros((count, big, width))
    for i, (d, o, r) in enumerate(systems):
        diag[i, : d.shape[0]] = d
        off[i, : o.shape[0]] = o
        rhs[i, : r.shape[0], : r.shape[1]] = r
    cp = np.zeros((count, big))
    dp = np.empty((count, big, width))
    cp[:, 0] = off[:, 0] / diag[:, 0]
    dp[:, 0] = rhs[:, 0] / diag[:, 0, None]
    for i in range(1, big):
        denom = diag[:, i] - off[:, i - 1] * cp[:, i - 1]
        cp[:, i] = off[:, i] / denom
        dp[:, i] = (rhs[:, i] - off[:, i - 1, None] * dp[:, i - 1]) / denom[:, None]
    x = dp
    for i in range(big - 2, -1, -1):
        x[:, i] -= cp[:, i, None] * x[:, i + 1]
    return [x[i, : d.shape[0], : r.shape[1]] for i, (d, _, r) in enumerate(systems)]


def fit_keys(times: F64, values: F64, knots: NDArray, first: F64 | None = None,
             last: F64 | None = None, weights: F64 | None = None, slerp: bool = False) -> F64:
    """Values at the ``knots`` whose piecewise-linear curve is closest to every key.

    Parameters
    ----------
    times : (K,) increasing key times; values : (K, C) key values.
    knots : (M,) increasing indices into ``times``, the first 0 and the last K - 1.
    first, last : (C,) values the end knots keep (default: ``values[0]`` and ``values[-1]``).
    weights : (K,) positive weight of each key's squared error (default all 1).
    slerp : ``f`` between two knots is their slerp rather than their linear blend (for
        rotations: ``values`` xyzw in one hemisphere), with the angle between them that the
        source keys at the knots have; the knots come out near unit length, not normalised.

    Returns
    -------
    (M, C): the end knots as given, the others minimising
    ``sum_k weights[k] |f(times[k]) - values[k]|^2`` over every key, with ``f`` linear between
    consecutive knots. The normal equations are tridiagonal (each key touches the two knots
    around it) and positive definite (each knot is a key).
    """
    values = np.asarray(values, dtype=np.float64)
    knots = np.asarray(knots, dtype=np.int64)
    w = np.ones(times.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    first = values[0] if first is None else np.asarray(first, dtype=np.float64)
    last = values[-1] if last is None else np.asarray(last, dtype=np.float64)
    m = knots.shape[0] - 1
    out = np.empty((m + 1, values.shape[1]))
    out[0], out[m] = first, last
    if m >= 2:
        diag, off, rhs = _normal_rows(times, values, knots, np.arange(times.shape[0]), w, slerp)
        rhs[1] -= off[0] * first
        rhs[m - 1] -= off[m - 1] * last
        (out[1:m],) = _solve_tridiagonal([(diag[1:m], off[1 : m - 1], rhs[1:m])])
    return out


def _candidates(channel: Channel, grid: F64) -> Channel:
    """The keys simplification chooses from: a CUBICSPLINE channel as LINEAR keys on the grid."""
    if channel.interpolation != "CUBICSPLINE":
        return channel
    t = grid[(grid >= channel.times[0]) & (grid <= channel.times[-1])]
    return resample_channel(channel, t)


# --- the rig: levers, boxes, bounds --------------------------------------------------------------


def _subtree_masks(parents: I64) -> NDArray:
    """(N, N) bool: ``m[a, j]`` when node j is a or below a."""
    n = parents.shape[0]
    m = np.eye(n, dtype=bool)
    for j in range(n):
        p = parents[j]
        while p >= 0:
            m[p, j] = True
            p = parents[p]
    return m


def _initial_eps(rig: Rig, channels: list[Channel], budget: float, diagonal: float,
                 influences: list[tuple[int, F64, float]], below: NDArray) -> list[F64]:
    """Per channel, per key tolerance in the channel's units from a distance ``budget``.

    The budget is shared by the channels that move a vertex: a channel gets ``budget /
    sqrt(n)``, with n the most channels on any chain from a root to a joint below it (errors of
    a chain's joints seldom peak together; verification corrects where they do).
    """
    world = rest_world(rig.skeleton)
    origins = world[:, :3, 3]
    scale = np.linalg.norm(world[:, :3, :3], axis=1).max(axis=1)
    # Each joint's vertices where the rest pose puts them (world_rest B^-1 p), in the frame of
    # the node origins: a mesh's own space may be scaled or moved from the skeleton's (an FBX
    # export's centimetres under a 100x armature), which would make the lever meaningless.
    binds = rig.skins[0].inverse_binds
    points_of: dict[int, list[F64]] = {}
    for k, (node, p, _) in enumerate(influences):
        if p.shape[0]:
            posed = world[node] @ binds[k]
            points_of.setdefault(node, []).append(p @ posed[:3, :3].T + posed[:3, 3])
    counts = np.zeros(below.shape[0])
    for c in channels:
        if c.path in PATH_WIDTH:
            counts[c.node] += 1
    chain = counts @ below  # channels on each node's chain from its root
    moving = np.zeros(below.shape[0], dtype=bool)
    moving[list(points_of)] = True
    out = []
    for c in channels:
        depth = chain[below[c.node] & moving].max(initial=1.0) if c.path in PATH_WIDTH else 1.0
        budget_c = budget / np.sqrt(max(depth, 1.0))
        pts = [p for j in np.flatnonzero(below[c.node]) for p in points_of.get(int(j), [])]
        pts = np.concatenate(pts) if pts else np.zeros((0, 3))
        lever = float(np.linalg.norm(pts - origins[c.node], axis=1).max()) if len(pts) else 0.0
        lever = max(lever, 1e-9 * max(diagonal, 1e-12))
        parent = rig.skeleton.parents[c.node]
        if c.path == "rotation":
            e = budget_c / lever
        elif c.path == "translation":
            e = budget_c / (scale[parent] if parent >= 0 else 1.0)
        elif c.path == "scale":
            e = budget_c / lever
        else:
            # Morph weights: a vertex moves by sum_i |dw_i| |delta_i| <= sqrt(T) |dw| max|delta|,
            # with every target's deltas taken as no longer than the diagonal.
            width = c.values.shape[-1]
            e = budget / (np.sqrt(width) * max(diagonal, 1e-12))
        out.append(np.full(c.times.shape[0], e))
    return out


# --- the clip's keys: which, shared how, with which values ---------------------------------------


class _Keys:
    """The simplified clip being built: per group of channels one key mask, per channel values.

    A group is channels that share one list of key times (LINEAR channels with the same source
    times, or channels that move alike); most groups are one channel. A channel's values at its
    kept keys are the least-squares fit (:func:`fit_keys`) to its source keys, then, for
    rotations, normalised and put on the int16 lattice
    (:func:`~skin2gltf.quantize.snorm16_rotations`) unless the channel's tolerance is too small
    for that. A group whose mask is empty is left out: each channel's node's rest value
    already gives it.
    """

    def __init__(self, cands: list[Channel], rest: list[F64 | None], eps: list[F64],
                 quantized: NDArray, unit: list[bool],
                 groups: tuple[list[list[int]], list[NDArray | None]],
                 twins: list[list[int]]) -> None:
        self.cands, self.rest, self.eps, self.quantized = cands, rest, eps, quantized
        self.unit, self.twins = unit, twins
        self.groups, known = groups
        self.group_of = np.empty(len(cands), dtype=np.int64)
        for g, members in enumerate(self.groups):
            self.group_of[members] = g
        self.source = [quat.make_continuous(c.values, axis=0) if c.path == "rotation"
                       else c.values for c in cands]
        self.values = [np.array(v) for v in self.source]
        self.masks = [self.choose(g) if m is None else m for g, m in enumerate(known)]
        self.refit([(c, 0, -1) for c in range(len(cands))])

    def choose(self, g: int, near: NDArray | None = None) -> NDArray:
        """Group ``g``'s key mask for the current tolerances (empty: the channel is left out);
        with ``near`` (key indices), only between the kept keys around those."""
        members = self.groups[g]
        c0 = self.cands[members[0]]
        if near is not None and self.masks[g].sum() >= 2:
            old = self.masks[g]
            kept = np.flatnonzero(old)
            pos = np.searchsorted(kept, near)
            lo = kept[np.clip(pos - 1, 0, kept.size - 1)]  # kept key before (or at the start)
            hi = kept[np.clip(np.searchsorted(kept, near, side="right"), 0, kept.size - 1)]
            edge = np.zeros(old.size + 1, dtype=np.int64)
            np.add.at(edge, lo + 1, 1)
            np.add.at(edge, hi, -1)
            free = np.cumsum(edge)[:-1] > 0
            free[near] = True
            free[[0, old.size - 1]] = False
            return reduce_shared_keys([self.cands[c].path for c in members], c0.interpolation,
                                      c0.times, [self.cands[c].values for c in members],
                                      [self.eps[c] for c in members], old, free)
        if all(self.rest[c] is not None and np.all(_distance(
                self.cands[c].path, np.broadcast_to(self.rest[c], self.cands[c].values.shape),
                self.cands[c].values) <= self.eps[c]) for c in members):
            return np.zeros(c0.times.shape[0], dtype=bool)
        return reduce_shared_keys([self.cands[c].path for c in members], c0.interpolation,
                                  c0.times, [self.cands[c].values for c in members],
                                  [self.eps[c] for c in members])

    def _stored(self, c: int, v: F64, fitted: bool) -> F64:
        """Values ``v`` of channel ``c`` as they are to be stored: a rotation on the int16
        lattice, or (fitted to unit keys) normalised; other values as they are."""
        if self.cands[c].path != "rotation":
            return v
        if self.quantized[c]:
            return snorm16_rotations(quat.normalize(v))
        return quat.normalize(v) if fitted and self.unit[c] else v

    def refit(self, spans: list[tuple[int, int, int]]) -> None:
        """New values for channels ``c`` at their kept keys from ``lo`` to ``hi`` (indices into
        their source keys, both kept), for each ``(c, lo, hi)``; ``hi`` -1 is the last key. The
        kept keys at ``lo`` and ``hi`` keep their values unless the span is the whole channel.
        All spans of a channel are one least-squares problem (:func:`fit_keys`), in which the
        kept keys outside the spans and at their ends are held; all channels are solved at once.
        """
        parts: dict[int, list[tuple[int, int]]] = {}
        for c, lo, hi in spans:
            parts.setdefault(c, []).append((lo, self.cands[c].times.shape[0] - 1 if hi < 0
                                            else hi))
        systems, todo = [], []
        for c, ranges in parts.items():
            cand, src, out = self.cands[c], self.source[c], self.values[c]
            mask = self.masks[self.group_of[c]]
            k = cand.times.shape[0]
            if not mask.any():
                continue
            whole = any(lo == 0 and hi == k - 1 for lo, hi in ranges)
            if whole:
                ranges = [(0, k - 1)]
            if cand.interpolation == "STEP" or mask.sum() == 1:
                for lo, hi in ranges:
                    kept = np.flatnonzero(mask[lo : hi + 1]) + lo
                    inner = kept if whole else kept[(kept > lo) & (kept < hi)]
                    out[inner] = self._stored(c, src[inner], False)
                continue
            if whole:
                out[[0, k - 1]] = self._stored(c, src[[0, k - 1]], False)
            system = self._system(c, mask, ranges)
            if system is not None:
                systems.append(system[0])
                todo.append((c, system[1]))
        for (c, inner), x in zip(todo, _solve_tridiagonal(systems), strict=True):
            self.values[c][inner] = self._stored(c, x, True)

    def _system(self, c: int, mask: NDArray, ranges: list[tuple[int, int]]
                ) -> tuple[tuple[F64, F64, F64], I64] | None:
        """The normal equations for channel ``c``'s kept keys inside ``ranges`` (the others
        held at their values) and those keys' indices; None if there are none."""
        cand, src, out = self.cands[c], self.source[c], self.values[c]
        k = cand.times.shape[0]
        inside = np.zeros(k, dtype=bool)
        free = np.zeros(k, dtype=bool)
        for lo, hi in ranges:
            inside[lo : hi + 1] = True
            free[lo + 1 : hi] = True
        knots = np.flatnonzero(mask)
        unknown = free[knots]
        if not unknown.any():
            return None
        held = out[knots]
        if cand.path == "rotation":  # the stored keys in the source's hemisphere
            held = held * np.where(np.sum(held * src[knots], axis=1) < 0, -1.0, 1.0)[:, None]
        # Each key weighs by its tolerance: where that was tightened the curve keeps closer to
        # the source (a tolerance of 0 holds it there).
        e = self.eps[c]
        top = e.max()
        weights = (top / np.maximum(e, top * _MIN_WEIGHT_RATIO)) ** 2 if top > 0 else \
            np.ones(k)
        j = np.flatnonzero(inside)
        diag, off, rhs = _normal_rows(cand.times, src, knots, j, weights[j],
                                      cand.path == "rotation")
        u = np.flatnonzero(unknown)
        # Held neighbours move to the right-hand side; unknowns couple only when adjacent.
        prev_held = (u >= 1) & ~unknown[np.maximum(u - 1, 0)]
        next_held = (u + 1 < knots.size) & ~unknown[np.minimum(u + 1, knots.size - 1)]
        r = rhs[u].copy()
        r[prev_held] -= off[u[prev_held] - 1, None] * held[u[prev_held] - 1]
        r[next_held] -= off[u[next_held], None] * held[u[next_held] + 1]
        o = np.where(u[1:] == u[:-1] + 1, off[np.minimum(u[:-1], off.size - 1)], 0.0)
        return (diag[u], o, r), knots[u]

    def animation(self, animation: Animation, end: float) -> Animation:
        """The clip with the kept keys and their values (left-out channels omitted)."""
        start = min(float(c.times[0]) for c in self.cands)
        channels, kept_of = [], []
        for c, cand in enumerate(self.cands):
            mask = self.masks[self.group_of[c]]
            if mask.any():
                channels.append(replace(cand, times=cand.times[mask], values=self.values[c][mask]))
                kept_of.append(c)
        if not channels or min(ch.times[0] for ch in channels) > start or max(
                ch.times[-1] for ch in channels) < end:
            channels = self._span(channels, kept_of, start, end)
        return replace(animation, channels=channels)

    def _span(self, channels: list[Channel], kept_of: list[int], start: float,
              end: float) -> list[Channel]:
        """The clip keeps its start and end (its duration): some channel with keys there, its
        value at both the one it already has (an omitted one's, its rest value)."""
        full = [c for c, cand in enumerate(self.cands)
                if cand.times[0] == start and cand.times[-1] == end]
        c = full[0] if full else 0
        cand = self.cands[c]
        if c in kept_of:
            i = kept_of.index(c)
            ch = channels[i]
        else:
            value = self.rest[c] if self.rest[c] is not None else self.values[c][0]
            ch = replace(cand, times=cand.times[:1], values=np.asarray(value)[None])
            i = len(channels)
            channels = [*channels, ch]
        times, values = ch.times, ch.values
        if times[0] > start:
            times, values = np.append(start, times), np.concatenate([values[:1], values])
        if times[-1] < end:
            times, values = np.append(times, end), np.concatenate([values, values[-1:]])
        channels[i] = replace(ch, times=times, values=values)
        return channels


# --- the whole clip ------------------------------------------------------------------------------


def _normalised(animation: Animation) -> Animation:
    """The clip as a viewer that normalises rotation keys plays it (Babylon.js, Blender)."""
    return replace(animation, channels=[
        replace(c, values=quat.normalize(c.values)) if c.path == "rotation"
        and c.interpolation != "CUBICSPLINE" else c for c in animation.channels])


def _rest_values(rig: Rig, cands: list[Channel]) -> list[F64 | None]:
    """Per channel the node's rest value of its path (None for morph weights)."""
    sk = rig.skeleton
    rest = {"translation": sk.translations, "rotation": sk.rotations, "scale": sk.scales}
    return [rest[c.path][c.node] if c.path in rest else None for c in cands]


def _twin_sets(cands: list[Channel]) -> list[list[int]]:
    """Sets of channels with the same path, interpolation, key times and values (such as the
    two sides of a symmetric rig moving alike): simplified as one, they keep the same keys and
    values, which the writer stores once for both."""
    sets: dict[tuple, list[int]] = {}
    for i, c in enumerate(cands):
        sets.setdefault((c.path, c.interpolation, c.times.tobytes(), c.values.tobytes()),
                        []).append(i)
    return list(sets.values())


def _same_for_twins(keys: _Keys, members: list[int]) -> set[int]:
    """The smallest tolerance of each key, and int16 only if all, for every set of twins among
    ``members``; returns the channels whose rotations thereby became float32."""
    changed: set[int] = set()
    for twins in keys.twins:
        if len(twins) < 2 or twins[0] not in members:
            continue
        e = np.minimum.reduce([keys.eps[c] for c in twins])
        q = bool(all(keys.quantized[c] for c in twins))
        for c in twins:
            keys.eps[c] = e.copy()
            if keys.quantized[c] and not q:
                keys.quantized[c] = False
                changed.add(c)
    return changed


def _share_times(cands: list[Channel], eps: list[F64], rest: list[F64 | None],
                 bytes_per_key: list[int], twins: list[list[int]]
                 ) -> tuple[list[list[int]], list[NDArray | None]]:
    """Groups of channels that are to share one list of key times, and the key masks of those
    that keep their own (as :meth:`_Keys.choose` would give them; None for the others).

    A glTF stores a list of key times once for all the samplers that use it (4 bytes a key), so
    channels whose key times coincide (a clip keyed by hand, or resampled) are cheaper sharing
    the keys that any of them needs than each keeping its own: for each set of LINEAR channels
    with the same source times, the shared reduction (:func:`reduce_shared_keys`) is tried,
    channels that would cost more in it than on their own leave it (those that barely move
    first), and it is kept if it costs less than its members on their own. A list of times of
    its own costs a channel :data:`TIMES_ACCESSOR_BYTES` of JSON too. Twins (see
    :func:`_twin_sets`) count once and stay together.
    """
    own = [0] * len(cands)
    masks: dict[int, NDArray] = {}
    for t in twins:
        c, e = cands[t[0]], eps[t[0]]
        if all(rest[i] is not None and np.all(_distance(
                c.path, np.broadcast_to(rest[i], c.values.shape), c.values) <= e) for i in t):
            masks[t[0]] = np.zeros(c.times.shape[0], dtype=bool)  # left out
        else:
            masks[t[0]] = reduce_keys(c.path, c.interpolation, c.times, c.values, e)
        own[t[0]] = int(masks[t[0]].sum())
    families: dict[bytes, list[int]] = {}
    for t in twins:
        c = cands[t[0]]
        if c.interpolation == "LINEAR" and own[t[0]] > 1:
            families.setdefault(c.times.tobytes(), []).append(t[0])
    grouped: list[list[int]] = []
    for members in families.values():
        n = 0
        # The shared reduction keeps at least as many keys as its busiest member alone: those
        # that would cost more in it even then are left out before trying it.
        most = max(own[i] for i in members)
        members = [i for i in members if most * bytes_per_key[i] <= own[i] * (
            4 + bytes_per_key[i]) + TIMES_ACCESSOR_BYTES]
        while len(members) > 1:
            c0 = cands[members[0]]
            n = int(reduce_shared_keys([cands[i].path for i in members], "LINEAR", c0.times,
                                       [cands[i].values for i in members],
                                       [eps[i] for i in members]).sum())
            stay = [i for i in members if n * bytes_per_key[i] <= own[i] * (
                4 + bytes_per_key[i]) + TIMES_ACCESSOR_BYTES]
            if stay == members:
                break
            members = stay
        if len(members) > 1 and n * (4 + sum(bytes_per_key[i] for i in members)) < sum(
                own[i] * (4 + bytes_per_key[i]) + TIMES_ACCESSOR_BYTES for i in members) - \
                TIMES_ACCESSOR_BYTES:
            grouped.append(members)
    of = {t[0]: t for t in twins}
    inside = {i for g in grouped for i in g}
    alone = [t for t in twins if t[0] not in inside]
    return ([[c for i in g for c in of[i]] for g in grouped] + alone,
            [None] * len(grouped) + [masks[t[0]] for t in alone])


def _key_spans(old: NDArray, new: NDArray, also: NDArray) -> list[tuple[int, int]]:
    """Disjoint spans of key indices, each from a key kept in both masks to the next such key,
    that hold every key where the masks differ and every key of ``also`` (indices)."""
    changed = np.union1d(np.flatnonzero(old != new), also)
    if changed.size == 0:
        return []
    both = np.flatnonzero(old & new)
    pos = np.searchsorted(both, changed)
    if both.size == 0 or pos.min() == 0 or np.searchsorted(both, changed, side="right").max() \
            >= both.size:
        return [(0, old.shape[0] - 1)]
    lo = both[pos - 1]
    hi = both[np.searchsorted(both, changed, side="right")]
    spans: list[tuple[int, int]] = []
    for a, b in sorted(set(zip(lo.tolist(), hi.tolist(), strict=True))):
        if spans and a < spans[-1][1]:
            spans[-1] = (spans[-1][0], max(spans[-1][1], b))
        else:
            spans.append((a, b))
    return spans


class _Bound:
    """The error bound of candidate clips against the clip on the dense grid (see
    :func:`_bound_from_world`), as a viewer plays the keys as they are and, once :attr:`both` is
    set, also as one that normalises rotation keys: the larger of the two.

    The candidate's local node matrices at every grid time are kept, so that a new candidate
    that differs in some nodes' channels over some frames is bounded again by sampling only
    those channels at those frames (then forward kinematics and the bound at those frames).
    """

    def __init__(self, rig: Rig, animation: Animation, grid: F64, corners: F64,
                 factor: F64) -> None:
        self.rig, self.animation, self.grid = rig, animation, grid
        self.corners, self.factor = corners, factor
        self.joints = rig.skins[0].joints
        self.ref = world_matrices(rig.skeleton, animation, grid)[:, self.joints]
        self.ref_n: F64 | None = None
        self.local: dict[bool, F64] = {}
        self.both = False

    def _local(self, anim: Animation, idx: NDArray, nodes: NDArray, normalised: bool) -> F64:
        """(len(idx), len(nodes), 4, 4) local matrices of ``nodes`` at grid frames ``idx``."""
        sk = self.rig.skeleton
        times = self.grid[idx]
        where = {int(n): i for i, n in enumerate(nodes)}
        trs = {"translation": np.repeat(sk.translations[nodes][None], idx.size, axis=0),
               "rotation": np.repeat(sk.rotations[nodes][None], idx.size, axis=0),
               "scale": np.repeat(sk.scales[nodes][None], idx.size, axis=0)}
        for c in anim.channels:
            if c.path in trs and c.node in where:
                v = sample_channel(c, times)
                if normalised and c.path == "rotation":
                    v = quat.normalize(v)
                trs[c.path][:, where[c.node]] = v
        return transforms.matrix_from_trs(trs["translation"], trs["rotation"], trs["scale"])

    def _world(self, anim: Animation, idx: NDArray, nodes: NDArray | None,
               normalised: bool) -> F64:
        n = self.rig.skeleton.parents.shape[0]
        if normalised not in self.local:
            self.local[normalised] = self._local(anim, np.arange(self.grid.size), np.arange(n),
                                                 normalised)
        elif nodes is None or nodes.size:
            nodes = np.arange(n) if nodes is None else nodes
            self.local[normalised][idx[:, None], nodes[None, :]] = self._local(
                anim, idx, nodes, normalised)
        world = forward_kinematics(self.rig.skeleton.parents, self.local[normalised][idx])
        return world[:, self.joints]

    def __call__(self, anim: Animation, idx: NDArray | None = None,
                 nodes: NDArray | None = None) -> F64:
        """The bound (len(idx), J) of ``anim`` at grid frames ``idx`` (default all); ``nodes``:
        the only nodes whose channels changed since the last call (default: any)."""
        idx = np.arange(self.grid.size) if idx is None else idx
        out = _bound_from_world(self._world(anim, idx, nodes, False), self.ref[idx],
                                self.corners, self.factor)
        if self.both:
            out = np.maximum(out, _bound_from_world(self._world(anim, idx, nodes, True),
                                                    self._reference_normalised()[idx],
                                                    self.corners, self.factor))
        return out

    def _reference_normalised(self) -> F64:
        if self.ref_n is None:
            unit = all(np.allclose(np.linalg.norm(c.values, axis=-1), 1.0, rtol=0, atol=1e-12)
                       for c in self.animation.channels if c.path == "rotation")
            self.ref_n = self.ref if unit else world_matrices(
                self.rig.skeleton, _normalised(self.animation), self.grid)[:, self.joints]
        return self.ref_n

    def normalised(self, anim: Animation) -> F64:
        """The bound at every grid frame as a viewer that normalises rotation keys plays
        ``anim`` against the clip played that way."""
        ref = self._reference_normalised()
        idx = np.arange(self.grid.size)
        if False in self.local:
            # Only the nodes with rotations off unit length differ from the keys as they are.
            nodes = np.unique([c.node for c in anim.channels if c.path == "rotation" and not
                               np.allclose(np.linalg.norm(c.values, axis=-1), 1.0, rtol=0,
                                           atol=1e-12)]).astype(np.int64)
            self.local[True] = self.local[False].copy()
            world = self._world(anim, idx, nodes, True)
        else:
            self.local.pop(True, None)
            world = self._world(anim, idx, None, True)
        return _bound_from_world(world, ref, self.corners, self.factor)

    def reset(self) -> None:
        """Forget the candidate (the next call bounds a new one from scratch)."""
        self.local.clear()

    def skinning(self, times: F64) -> F64:
        """The clip's skinning matrices (F, J, 3, 4) at ``times`` (grid times), from the world
        frames kept: the same as :func:`skin2gltf.evaluate.matrices` gives (each time's frames
        are its own), without sampling and chaining the nodes again."""
        idx = np.searchsorted(self.grid, times)
        return (self.ref[idx] @ self.rig.skins[0].inverse_binds)[..., :3, :]


def _tighten(keys: _Keys, bound: F64, limit: F64, grid: F64, below_skin: NDArray,
             late: bool) -> tuple[list[tuple[float, float]], NDArray]:
    """Smaller tolerances near the frames where ``bound`` (F, J) exceeds ``limit`` (F, J) for
    every channel that moves a joint there, new keys for their groups, new values where those
    changed.

    A key's tolerance is scaled by ``0.9 limit / bound`` (at least 0.25, at most 0.8) of the
    worst frame next to it, or set to 0 when ``late``; keys are chosen again only between the
    kept keys around those. A rotation whose tolerance falls below ``_QFLOOR x QUANT_ANGLE``
    (what int16 costs) is stored in float32 from then on. Returns the time spans over which the
    clip changed and the nodes whose channels changed."""
    fail = bound > limit
    ratio = limit / np.maximum(bound, 1e-300)
    spans: list[tuple[float, float]] = []
    refits: list[tuple[int, int, int]] = []
    for g, members in enumerate(keys.groups):
        whole: set[int] = set()
        touched = False
        tightened = []
        for c in members:
            cand = keys.cands[c]
            sub = below_skin[cand.node]
            frames = np.flatnonzero(fail[:, sub].any(axis=1))
            if frames.size == 0:
                continue
            touched = True
            worst = ratio[frames][:, sub].min(axis=1)
            factor = np.zeros(frames.size) if late else np.clip(0.9 * worst, 0.25, 0.8)
            at = np.searchsorted(cand.times, grid[frames])
            near = np.clip(np.concatenate([at - 1, at, at + 1]), 0, cand.times.size - 1)
            scale = np.ones(cand.times.size)
            np.minimum.at(scale, near, np.tile(factor, 3))
            keys.eps[c] *= scale
            tightened.append(near)
            if keys.quantized[c] and keys.eps[c][near].min() < _QFLOOR * QUANT_ANGLE:
                keys.quantized[c] = False
                whole.add(c)
        if not touched:
            continue
        whole |= _same_for_twins(keys, members)
        old = keys.masks[g]
        near = np.unique(np.concatenate(tightened))
        keys.masks[g] = new = keys.choose(g, near)
        parts = _key_spans(old, new, near)
        for c in members:
            times = keys.cands[c].times
            if c in whole:
                refits.append((c, 0, -1))
                spans.append((float(times[0]), float(times[-1])))
                continue
            for lo, hi in parts:
                refits.append((c, lo, hi))
                spans.append((float(times[lo]), float(times[hi])))
    keys.refit(refits)
    nodes = np.unique([keys.cands[c].node for c, _, _ in refits]).astype(np.int64)
    return spans, nodes


def simplify_animation(
    rig: Rig,
    animation: Animation,
    tolerance: float,
    *,
    reference: Animation | None = None,
    subdivisions: int | None = None,
    measure_times: int | None = None,
) -> tuple[Animation, SimplifyReport]:
    """The clip with fewer keys, every vertex within ``tolerance`` x diagonal of the input.

    Parameters
    ----------
    rig : the rig the clip plays on (its meshes and skin give the levers and the bound).
    animation : the clip whose keys are simplified; its channels may be LINEAR, STEP or
        CUBICSPLINE.
    tolerance : allowed vertex error as a fraction of the input clip's bounding-box diagonal
        (e.g. 1e-4), positive.
    reference : the input clip the error is measured against, when ``animation`` was made from
        it (e.g. resampled: :func:`skin2gltf.resample.resample_animation`); default
        ``animation`` itself. The promise is kept against it: the dense grid then also holds
        every key time of the reference and the midpoints (:func:`skin2gltf.keyerror
        .error_times`), and the error that ``animation``'s own keys already have there is
        part of the total.
    subdivisions : density of the dense grid (steps between two source key times; default
        :data:`SUBDIVISIONS`, 2 for clips of over :data:`LONG_CLIP_KEYS` key times).
    measure_times : times at which both clips are posed on every vertex for the report
        (default: :data:`MEASURE_BUDGET` vertex poses, from :data:`MEASURE_TIMES` to
        :data:`MAX_MEASURE_TIMES` times).

    Returns
    -------
    The simplified clip (LINEAR and STEP channels, a subset of the clip's channels in their
    order: a channel that stays at its node's rest value is left out) and a
    :class:`SimplifyReport`.

    Raises
    ------
    Skin2GltfError : ``animation``'s keys themselves are already more than ``tolerance`` off
        ``reference`` (nothing is left to simplify with).
    """
    if not np.isfinite(tolerance) or tolerance <= 0:
        raise Skin2GltfError(f"{tolerance} is not a positive tolerance", option="simplify")
    return _simplify_clip(_Prepared.of(rig), animation, tolerance, reference, subdivisions,
                          measure_times)


@dataclass
class _Prepared:
    """What every clip of one rig needs, made once: the flat view (one palette skin for every
    skin and rigid mesh: the levers and the bound see them all), its :class:`~skin2gltf
    .keyerror.Poser`, each joint's vertices (:func:`~skin2gltf.keyerror.influences`) and box
    corners, and the subtree masks (all nodes, and skin joints below each node)."""

    rig: Rig
    poser: _Poser
    influences: list[tuple[int, F64, float]]
    corners: F64
    used: F64
    below: NDArray
    below_skin: NDArray

    @classmethod
    def of(cls, rig: Rig) -> _Prepared:
        flat = flat_view(rig)
        influences = _influences(flat)
        corners, used = _corners(flat, influences)
        below = _subtree_masks(flat.skeleton.parents)
        return cls(flat, _Poser(flat), influences, corners, used, below,
                   below[:, flat.skins[0].joints])


def _simplify_clip(prep: _Prepared, animation: Animation, tolerance: float,
                   reference: Animation | None, subdivisions: int | None,
                   measure_times: int | None) -> tuple[Animation, SimplifyReport]:
    """:func:`simplify_animation` on a rig made ready by :class:`_Prepared`."""
    rig, poser = prep.rig, prep.poser
    ref = animation if reference is None else reference
    measure_times = measure_count(rig) if measure_times is None else measure_times
    grid = dense_times(animation, subdivisions)
    if reference is not None:
        grid = np.union1d(grid, error_times(reference, animation))
    spread = spread_times(grid, measure_times // 2)
    bounder = _Bound(rig, ref, grid, prep.corners, prep.used)
    diagonal = poser.diagonal(ref, spread, bounder.skinning(spread))
    if not animation.channels or diagonal == 0.0:
        return animation, _report(animation, animation, tolerance, diagonal, 0.0, 0.0,
                                  grid.size, 0, 0)
    simple, bound, measured, n_measured, passes = _search(
        prep, animation, ref, bounder, spread, tolerance, diagonal, measure_times)
    return simple, _report(animation, simple, tolerance, diagonal, bound, measured, grid.size,
                           n_measured, passes)


def _report(animation: Animation, simple: Animation, tolerance: float, diagonal: float,
            bound: float, measured: float, dense: int, n_measured: int,
            passes: int) -> SimplifyReport:
    """The :class:`SimplifyReport` of ``simple`` made of ``animation``."""
    return SimplifyReport(animation.title, key_count(animation), key_count(simple),
                          animation_bytes([animation]), animation_bytes([simple]), diagonal,
                          tolerance * diagonal, bound, measured, dense, n_measured, passes)


def _search(prep: _Prepared, animation: Animation, ref: Animation, bounder: _Bound,
            spread: F64, tolerance: float, diagonal: float, measure_times: int
            ) -> tuple[Animation, float, float, int, int]:
    """:func:`simplify_animation`'s work on a clip with channels and a size: the keys chosen
    with generous first tolerances (:func:`_first_keys`), tightened until the bound holds on
    the dense grid (``bounder``'s, :func:`_verified`), then measured on every vertex at
    ``spread`` and where the bound is largest; all tolerances quartered and the search run
    again while the measurement exceeds the tolerance. Returns the simplified clip, the
    largest bound, the measured error (metres), the number of times measured and the
    verification passes."""
    tol, grid = tolerance * diagonal, bounder.grid
    end = max(float(c.times[-1]) for c in animation.channels)
    cands = [_candidates(c, grid) for c in animation.channels]
    rig, poser, influences, below = prep.rig, prep.poser, prep.influences, prep.below
    rest = _rest_values(rig, cands)
    below_skin = prep.below_skin  # (N, J): skin joint j is node a or below it
    limit, left = _limit(animation, cands, ref, bounder, poser, spread, tolerance, diagonal,
                         measure_times)
    unit = [c.path == "rotation" and bool(np.all(np.abs(
        np.linalg.norm(c.values, axis=-1) - 1.0) <= 1e-6)) for c in cands]
    share = _FIRST_SHARE
    for _retry in range(_MAX_RETRIES + 1):
        keys = _first_keys(rig, cands, rest, unit, share * left, diagonal, influences, below)
        simple, bound, passes = _verified(keys, animation, end, bounder, limit, grid,
                                          below_skin)
        worst_bound = float(bound.max(initial=0.0))
        top = grid[np.argsort(bound.max(axis=1))[::-1][: max(1, measure_times // 2)]]
        top = np.setdiff1d(top, spread)
        chosen = np.union1d(spread, top)
        measured = poser.worst(simple, ref, chosen, bounder.skinning(chosen))
        if measured <= tol and np.all(bound <= limit):
            break
        share *= 0.25
    else:
        raise Skin2GltfError(f"could not keep {animation.title} within {tolerance:g} of the "
                             f"diagonal (measured {measured / diagonal:.3g})", option="simplify")
    return simple, worst_bound, measured, spread.size + top.size, passes


def _first_keys(rig: Rig, cands: list[Channel], rest: list[F64 | None], unit: list[bool],
                budget: float, diagonal: float, influences: list[tuple[int, F64, float]],
                below: NDArray) -> _Keys:
    """The keys chosen with the first tolerances (:func:`_initial_eps`, ``budget`` metres
    shared among each chain), rotations quantized where their tolerance allows, twin channels
    given one tolerance and one quantization."""
    eps = _initial_eps(rig, cands, budget, diagonal, influences, below)
    quantized = np.array([u and bool(e.min() >= _QFLOOR * QUANT_ANGLE)
                          for u, e in zip(unit, eps, strict=True)])
    bpk = [2 * 4 if q else 4 * int(np.prod(c.values.shape[1:]))
           for q, c in zip(quantized, cands, strict=True)]
    twins = _twin_sets(cands)
    for t in twins:
        e = np.minimum.reduce([eps[c] for c in t])
        for c in t:
            eps[c] = e.copy()
        quantized[t] = quantized[t].all()
    return _Keys(cands, rest, [e.copy() for e in eps], quantized, unit,
                 _share_times(cands, eps, rest, bpk, twins), twins)


def _verified(keys: _Keys, animation: Animation, end: float, bounder: _Bound, limit: F64,
              grid: F64, below_skin: NDArray) -> tuple[Animation, F64, int]:
    """Tighten ``keys`` (:func:`_tighten`) until their bound on the dense ``grid`` keeps
    within ``limit`` (as stored, and normalised too where rotations are quantized), at most
    :data:`_MAX_PASSES` passes, bounding again only the frames the changed keys span. Returns
    the clip, its bound (F, J) and the passes."""
    bounder.both = False
    bounder.reset()
    simple = keys.animation(animation, end)
    bound = bounder(simple)
    passes = 1
    while passes < _MAX_PASSES:
        if not np.any(bound > limit):
            if bounder.both or not keys.quantized.any():
                break
            bounder.both = True  # passes as stored: check it normalised too
            bound = np.maximum(bound, bounder.normalised(simple))
            continue
        spans, nodes = _tighten(keys, bound, limit, grid, below_skin,
                                passes >= _MAX_PASSES // 2)
        simple = keys.animation(animation, end)
        passes += 1
        if not spans:
            continue
        idx = _frames_within(grid, spans)
        bound[idx] = bounder(simple, idx, nodes)
    return simple, bound, passes


def _frames_within(grid: F64, spans: list[tuple[float, float]]) -> I64:
    """Indexes of the ``grid`` times inside any of the closed ``spans`` (lo, hi)."""
    lo, hi = np.array(spans).T
    edge = np.zeros(grid.size + 1, dtype=np.int64)
    np.add.at(edge, np.searchsorted(grid, lo, side="left"), 1)
    np.add.at(edge, np.searchsorted(grid, hi, side="right"), -1)
    return np.flatnonzero(np.cumsum(edge)[:-1] > 0)


def _limit(animation: Animation, cands: list[Channel], ref: Animation, bounder: _Bound,
           poser: _Poser, spread: F64, tolerance: float, diagonal: float,
           measure_times: int) -> tuple[F64, float]:
    """What the bound of a simplified clip may reach, (F, J) over the dense grid, and the
    distance budget left for simplifying.

    Keys chosen from ``cands`` cannot come closer to ``ref`` than ``cands`` themselves: played
    against the clip they were taken from they are exact (every LINEAR and STEP key is its
    own), but CUBICSPLINE channels taken as LINEAR keys on the grid, or a clip resampled from
    ``ref``, are off by their own error. That error's bound ``e0`` is what is left out of
    ``tol``: the first tolerances share ``tol - max e0`` (at least a quarter of ``tol``), and
    where ``e0`` itself exceeds ``tol`` (the bound is larger than the error it bounds) the
    limit there is ``e0``, which keeping every key meets, and the measurement decides. Raises
    when the measured error of ``cands`` already exceeds ``tol``."""
    tol = tolerance * diagonal
    shape = (bounder.grid.size, bounder.joints.size)
    if ref is animation and all(c.interpolation != "CUBICSPLINE" for c in animation.channels):
        return np.full(shape, tol), tol
    full = replace(animation, channels=cands)
    e0 = bounder(full)
    bounder.reset()
    if e0.max(initial=0.0) > tol:
        top = bounder.grid[np.argsort(e0.max(axis=1))[::-1][: max(1, measure_times // 2)]]
        chosen = np.union1d(spread, top)
        measured = poser.worst(full, ref, chosen, bounder.skinning(chosen))
        if measured > tol:
            raise Skin2GltfError(
                f"{animation.title} is already {measured / diagonal:.3g} of the diagonal off "
                f"the input before simplifying (resampled at another rate than its keys), more "
                f"than {tolerance:g}: give a larger tolerance, or leave out --resample (or "
                f"resample at the input's own key rate)", option="simplify")
    # The float32 that a glTF stores limits how closely the keys can come: a hair of slack.
    limit = np.maximum(tol, e0 * (1.0 + 1e-9))
    return limit, max(tol - float(e0.max(initial=0.0)), 0.25 * tol)


def simplify_rig(rig: Rig, tolerance: float, max_influences: int | None = 4,
                 reference: Rig | None = None, *,
                 map_clips: Callable[[Callable[[int], Any], list[int]], list[Any]] | None = None
                 ) -> tuple[Rig, list[SimplifyReport]]:
    """Every clip of the rig simplified (see :func:`simplify_animation`), with one report each.

    The error is measured on what a viewer shows of the written file: each vertex's
    ``max_influences`` heaviest joints, renormalised (None: every influence as the rig has it),
    against ``reference``'s clips (the input, e.g. before resampling: the same clips in the same
    order) or, by default, the rig's own. ``map_clips(work, indices)`` returns
    ``[work(i) for i in indices]`` (default: exactly that, in this process), e.g.
    :func:`skin2gltf.workers.parallel_map` to simplify clips in parallel; each clip's result
    does not depend on the others', so the rig is the same either way. The clips are handed
    to it longest first (most keys), which evens out a parallel map's load.
    """
    shown = rig if max_influences is None else with_max_influences(rig, max_influences)
    inputs = rig.animations if reference is None else reference.animations
    if len(inputs) != len(rig.animations):
        # A caller's mistake, not bad input: the CLI's reference is the same rig before
        # resampling, clip for clip. So a ValueError, which no command turns into its message.
        raise ValueError("simplify_rig: the reference must have the rig's clips")
    if rig.animations and (not np.isfinite(tolerance) or tolerance <= 0):
        raise Skin2GltfError(f"{tolerance} is not a positive tolerance", option="simplify")
    if not rig.animations:
        return replace(rig, animations=[]), []
    prep = _Prepared.of(shown)
    pairs = list(zip(rig.animations, inputs, strict=True))

    def work(i: int) -> tuple[Animation, SimplifyReport]:
        a, ref = pairs[i]
        return _simplify_clip(prep, a, tolerance, None if ref is a else ref, None, None)

    order = sorted(range(len(pairs)), key=lambda i: -key_count(pairs[i][0]))
    results = dict(zip(order, (map_clips or _serial)(work, order), strict=True))
    out = [results[i] for i in range(len(pairs))]
    return replace(rig, animations=[s for s, _ in out]), [r for _, r in out]


def _serial(work: Callable[[int], Any], items: list[int]) -> list[Any]:
    return [work(i) for i in items]
