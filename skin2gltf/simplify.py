"""Fewer keys, with the error bounded on the skinned mesh: what ``--simplify TOL`` does.

Pure numpy on a :class:`~skin2gltf.rig.Rig` and one of its clips; no I/O. The promise: every
vertex of the simplified clip stays within ``TOL`` times the bounding-box diagonal of the
unsimplified clip's vertices, at every time of a dense grid: every key time of the unsimplified
clip and three evenly spaced times between each two consecutive ones (:data:`SUBDIVISIONS`), or
only the midpoint in a clip with more than 1,000 key times (:data:`LONG_CLIP_KEYS`; a clip keyed
at 30 fps is then checked 60 times a second).

How, and why it is fast:

1. Each channel is reduced on its own, Douglas-Peucker style, against a per-key tolerance in the
   channel's own units: an angle for rotations (the distance budget over the lever arm, the
   farthest vertex that the node or any joint below it moves), a distance for translations, a
   factor for scales. Key values are the source's own; the first and last key stay (the loop
   seam, the root motion and the clip's duration do not move); a channel that stays within its
   tolerance of its first key keeps that one key (a clip that would lose its end this way keeps a
   second key at the end). STEP channels keep only the keys whose value moves away from the held
   one; CUBICSPLINE channels are first turned into LINEAR keys at the dense grid's times.
2. Verification on the dense grid with a bound, not with a full skinning per time: a vertex's
   linear-blend error is ``|sum_k w_k (G_k - G'_k) B_k^-1 p| <= max_k |(G_k - G'_k) c|`` over the
   corners ``c`` of the box that holds joint k's vertices in k's bind frame (the error is convex
   in the point and the weights sum to 1; weights that sum to more scale the bound). That is
   ``frames x joints x 8`` small products instead of ``frames x vertices x influences``. Where
   the bound exceeds the tolerance, the channels of the offending joint and its ancestors get
   half the tolerance at the keys around that time, are reduced again, and only the frames whose
   curves changed are bounded again. Last, of a few ways to share key times between channels
   (a glTF stores a list of times once for every sampler using it) the one with the fewest bytes
   that still passes the bound is taken.
3. Measurement with :func:`skin2gltf.deformers.pose`, the one evaluation of every vertex: at
   :data:`MEASURE_TIMES` times (half evenly spread, which also give the diagonal, half where the
   bound is largest) both clips are posed and the worst vertex distance is reported. Should it
   ever exceed the tolerance (a deformation the bound does not model, e.g. morph weights), all
   tolerances are quartered and the clip is simplified again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from . import quat
from .deformers import pose
from .errors import Skin2GltfError
from .resample import animation_bytes, key_count, resample_channel
from .rig import Animation, Channel, Rig
from .skinning import flat_view, rest_world, with_max_influences, world_matrices

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

SUBDIVISIONS = 4  # dense grid: every source key time and 3 evenly spaced times between two,
LONG_CLIP_KEYS = 1000  # ... or only the midpoint for clips with more distinct key times
MEASURE_TIMES = 64  # fewest times at which both clips are posed on every vertex
#: Vertex poses the measurement may spend: small rigs are measured at more times (up to
#: MAX_MEASURE_TIMES), which matters where the bound does not model the motion (morph weights).
MEASURE_BUDGET = 4_000_000
MAX_MEASURE_TIMES = 1024
_FIRST_SHARE = 0.5  # share of the tolerance each channel gets before verification
_MAX_PASSES = 40
_MAX_RETRIES = 3


@dataclass
class SimplifyReport:
    """What :func:`simplify_animation` did to one clip.

    Attributes
    ----------
    clip : the clip's name (None if unnamed).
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

    clip: str | None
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
    """
    k = times.shape[0]
    keep = np.ones(k, dtype=bool)
    if k == 1:
        return keep
    if np.all(_distance(path, np.broadcast_to(values[0], values.shape), values) <= eps):
        keep[1:] = False
        return keep
    idx = np.arange(k)
    step = interpolation == "STEP"
    while True:
        kept = np.flatnonzero(keep)
        m = kept.shape[0]
        if m <= 2:
            break
        seg = np.searchsorted(kept, idx, side="right") - 1  # kept key at or before each key
        worst = np.full(m, -np.inf)
        if step:
            # Removing kept key r makes the keys from it to the next kept one hold key r - 1.
            j = idx[(seg >= 1) & (seg <= m - 2)]
            r = seg[j]
            err = _distance(path, values[kept[r - 1]], values[j]) - eps[j]
            np.maximum.at(worst, r, err)
        else:
            # Key j lies in the span of kept key r = seg (right part) and r = seg + 1 (left part,
            # unless j is itself kept).
            for r, part in ((seg, (seg >= 1) & (seg <= m - 2)),
                            (seg + 1, (seg + 1 <= m - 2) & (kept[seg] != idx))):
                j = idx[part]
                rr = r[part]
                a, b = kept[rr - 1], kept[rr + 1]
                u = (times[j] - times[a]) / (times[b] - times[a])
                err = _distance(path, _between(path, values[a], values[b], u), values[j])
                np.maximum.at(worst, rr, err - eps[j])
        removable = worst <= 0.0
        removable[[0, m - 1]] = False
        pick = _independent(removable)
        if not pick.any():
            break
        keep[kept[pick]] = False
    return keep


def _candidates(channel: Channel, grid: F64) -> Channel:
    """The keys simplification chooses from: a CUBICSPLINE channel as LINEAR keys on the grid."""
    if channel.interpolation != "CUBICSPLINE":
        return channel
    t = grid[(grid >= channel.times[0]) & (grid <= channel.times[-1])]
    return resample_channel(channel, t)


# --- the rig: levers, boxes, bounds --------------------------------------------------------------


def _influences(rig: Rig) -> list[tuple[int, F64, float]]:
    """Per skin joint: (skeleton node, (P, 3) rest positions of the vertices it moves, the
    largest sum of absolute weights of those vertices (1 when weights are normalised))."""
    out = []
    for k, node in enumerate(rig.skins[0].joints):
        pts, sums = [], [0.0]
        for m in rig.meshes:
            on = np.any((m.joints == k) & (m.weights != 0.0), axis=1)
            pts.append(m.positions[on])
            if on.any():
                sums.append(float(np.abs(m.weights[on]).sum(axis=1).max()))
        out.append((int(node), np.concatenate(pts) if pts else np.zeros((0, 3)), max(sums)))
    return out


def _corners(rig: Rig, influences: list[tuple[int, F64, float]]) -> tuple[F64, F64]:
    """(J, 8, 4) homogeneous corners of each joint's vertex box in its bind frame, and (J,) the
    factor its bound is multiplied by (the weight sum; 0 for a joint that moves no vertex)."""
    corners = np.zeros((len(influences), 8, 4))
    corners[..., 3] = 1.0
    used = np.zeros(len(influences))
    bits = ((np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1).astype(bool)
    for k, (_, p, wsum) in enumerate(influences):
        if p.shape[0] == 0:
            continue
        ibm = rig.skins[0].inverse_binds[k]
        local = p @ ibm[:3, :3].T + ibm[:3, 3]
        lo, hi = local.min(axis=0), local.max(axis=0)
        corners[k, :, :3] = np.where(bits, hi, lo)
        used[k] = wsum
    return corners, used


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
    """Per channel, per key tolerance in the channel's units from a distance ``budget``."""
    world = rest_world(rig.skeleton)
    origins = world[:, :3, 3]
    scale = np.linalg.norm(world[:, :3, :3], axis=1).max(axis=1)
    points_of: dict[int, list[F64]] = {}
    for node, p, _ in influences:
        points_of.setdefault(node, []).append(p)
    out = []
    for c in channels:
        pts = [p for j in np.flatnonzero(below[c.node]) for p in points_of.get(int(j), [])]
        pts = np.concatenate(pts) if pts else np.zeros((0, 3))
        lever = float(np.linalg.norm(pts - origins[c.node], axis=1).max()) if len(pts) else 0.0
        lever = max(lever, 1e-9 * max(diagonal, 1e-12))
        parent = rig.skeleton.parents[c.node]
        if c.path == "rotation":
            e = budget / lever
        elif c.path == "translation":
            e = budget / (scale[parent] if parent >= 0 else 1.0)
        elif c.path == "scale":
            e = budget / lever
        else:
            # Morph weights: a vertex moves by sum_i |dw_i| |delta_i| <= sqrt(T) |dw| max|delta|,
            # with every target's deltas taken as no longer than the diagonal.
            width = c.values.shape[-1]
            e = budget / (np.sqrt(width) * max(diagonal, 1e-12))
        out.append(np.full(c.times.shape[0], e))
    return out


def _bound(rig: Rig, anim: Animation, times: F64, ref_world: F64, corners: F64,
           factor: F64) -> F64:
    """(F, J) upper bound on how far any vertex of joint k moves between the clips.

    ``|sum_k w_k D_k p| <= (sum_k |w_k|) max_k |D_k p|``, and ``|D_k p|`` is convex in ``p``, so
    at most its largest value at a corner of the box holding joint k's vertices.
    """
    g = world_matrices(rig.skeleton, anim, times)[:, rig.skins[0].joints]
    d = (ref_world - g)[:, :, :3, :]
    moved = d @ np.swapaxes(corners, 1, 2)[None]  # (F, J, 3, 8)
    e = np.sqrt(np.einsum("fjac,fjac->fjc", moved, moved).max(axis=-1))
    return e * factor[None]


def _changed_span(times: F64, old: NDArray, new: NDArray) -> tuple[float, float] | None:
    """Times over which two key selections of one channel can give different curves."""
    diff = np.flatnonzero(old != new)
    if diff.size == 0:
        return None
    both = old | new
    kept = np.flatnonzero(both)
    a = kept[kept <= diff[0]]
    b = kept[kept >= diff[-1]]
    lo = times[a[-2]] if a.size > 1 else times[0]
    hi = times[b[1]] if b.size > 1 else times[-1]
    return float(lo), float(hi)


# --- the whole clip ------------------------------------------------------------------------------


def _mesh_error(ours: list[F64], theirs: list[F64]) -> float:
    pairs = zip(ours, theirs, strict=True)
    return max((float(np.linalg.norm(a - b, axis=-1).max()) for a, b in pairs if a.size),
               default=0.0)


def _diagonal(positions: list[F64]) -> float:
    pts = [p.reshape(-1, 3) for p in positions if p.size]
    if not pts:
        return 0.0
    allp = np.concatenate(pts)
    return float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0)))


def _select(cands: list[Channel], eps: list[F64]) -> list[NDArray]:
    return [reduce_keys(c.path, c.interpolation, c.times, c.values, e)
            for c, e in zip(cands, eps, strict=True)]


def _apply(animation: Animation, cands: list[Channel], keeps: list[NDArray],
           end: float) -> Animation:
    channels = [replace(c, times=c.times[k], values=c.values[k])
                for c, k in zip(cands, keeps, strict=True)]
    if channels and max(c.times[-1] for c in channels) < end:
        # Every channel that reached the end became constant: one keeps a key there too.
        i = next(i for i, c in enumerate(cands) if c.times[-1] == end)
        c = channels[i]
        channels[i] = replace(c, times=np.append(c.times, end), values=np.concatenate(
            [c.values, c.values[-1:]]))
    return replace(animation, channels=channels)


def _fewest_bytes(rig: Rig, animation: Animation, cands: list[Channel], keeps: list[NDArray],
                  end: float, grid: F64, ref_world: F64, corners: F64, factor: F64, tol: float,
                  bound: F64) -> tuple[Animation, F64]:
    """The cheapest in bytes of a few key sharings that still passes the bound.

    A glTF stores one list of key times for all samplers that share it, so a channel that keeps
    most of its keys is cheaper with all of them (sharing the source's times), and channels that
    keep similar keys are cheaper sharing their union. Keys added this way come from the source,
    but the result is bounded again on the whole grid before it is taken.
    """
    full = [np.ones_like(k) for k in keeps]
    union = [k.copy() for k in keeps]
    groups: dict[bytes, list[int]] = {}
    for i, c in enumerate(cands):
        if c.interpolation == "LINEAR":
            groups.setdefault(c.times.tobytes(), []).append(i)
    for members in groups.values():
        u = np.logical_or.reduce([keeps[i] for i in members])
        for i in members:
            union[i] = u

    def cheaper(a: list[NDArray], b: list[NDArray]) -> list[NDArray]:
        # per channel: own times and values, or values only on a list of times shared anyway
        out = []
        for c, ka, kb in zip(cands, a, b, strict=True):
            width = int(np.prod(c.values.shape[1:]))
            own = int(ka.sum()) * (1 + width)
            out.append(kb if int(kb.sum()) * width < own else ka)
        return out

    options = [keeps, cheaper(keeps, full), union, cheaper(keeps, union)]
    made = [_apply(animation, cands, o, end) for o in options]
    order = sorted(range(len(options)), key=lambda i: (animation_bytes([made[i]]), i))
    for i in order:
        if i == 0:
            return made[0], bound
        b = _bound(rig, made[i], grid, ref_world, corners, factor)
        if not np.any(b > tol):
            return made[i], b
    return made[0], bound


def simplify_animation(
    rig: Rig,
    animation: Animation,
    tolerance: float,
    *,
    subdivisions: int | None = None,
    measure_times: int | None = None,
) -> tuple[Animation, SimplifyReport]:
    """The clip with fewer keys, every vertex within ``tolerance`` x diagonal of the original.

    Parameters
    ----------
    rig : the rig the clip plays on (its meshes and skin give the levers and the bound).
    animation : the clip; its channels may be LINEAR, STEP or CUBICSPLINE.
    tolerance : allowed vertex error as a fraction of the unsimplified clip's bounding-box
        diagonal (e.g. 1e-4), positive.
    subdivisions : density of the dense grid (steps between two source key times; default
        :data:`SUBDIVISIONS`, 2 for clips of over :data:`LONG_CLIP_KEYS` key times).
    measure_times : times at which both clips are posed on every vertex for the report
        (default: :data:`MEASURE_BUDGET` vertex poses, from :data:`MEASURE_TIMES` to
        :data:`MAX_MEASURE_TIMES` times).

    Returns
    -------
    The simplified clip (LINEAR and STEP channels, the same nodes and paths, in the same order)
    and a :class:`SimplifyReport`.
    """
    if not np.isfinite(tolerance) or tolerance <= 0:
        raise Skin2GltfError(f"--simplify: {tolerance} is not a positive tolerance")
    # One palette skin for every skin and rigid mesh: the levers and the bound see them all.
    rig = flat_view(rig)
    if measure_times is None:
        vertices = max(1, sum(m.positions.shape[0] for m in rig.meshes))
        measure_times = int(np.clip(MEASURE_BUDGET // vertices, MEASURE_TIMES,
                                    MAX_MEASURE_TIMES))
    before_keys = key_count(animation)
    before_bytes = animation_bytes([animation])
    grid = dense_times(animation, subdivisions)
    spread = grid[np.unique(np.linspace(0, grid.size - 1, max(2, measure_times // 2)).round()
                            .astype(np.int64))]
    ref_spread = pose(rig, animation, spread)
    diagonal = _diagonal(ref_spread)
    tol = tolerance * diagonal
    if not animation.channels or diagonal == 0.0:
        rep = SimplifyReport(animation.name, before_keys, before_keys, before_bytes,
                             before_bytes, diagonal, tol, 0.0, 0.0, grid.size, 0, 0)
        return animation, rep

    end = max(float(c.times[-1]) for c in animation.channels)
    cands = [_candidates(c, grid) for c in animation.channels]
    influences = _influences(rig)
    corners, used = _corners(rig, influences)
    below = _subtree_masks(rig.skeleton.parents)
    below_skin = below[:, rig.skins[0].joints]  # (N, J): skin joint j is node a or below it
    ref_world = world_matrices(rig.skeleton, animation, grid)[:, rig.skins[0].joints]
    share = _FIRST_SHARE
    for _retry in range(_MAX_RETRIES + 1):
        eps = _initial_eps(rig, cands, share * tol, diagonal, influences, below)
        keeps = _select(cands, eps)
        simple = _apply(animation, cands, keeps, end)
        bound = _bound(rig, simple, grid, ref_world, corners, used)
        passes = 1
        while passes < _MAX_PASSES:
            fail = bound > tol
            if not fail.any():
                break
            changed: list[tuple[float, float]] = []
            for ci, c in enumerate(cands):
                frames = np.flatnonzero(fail[:, below_skin[c.node]].any(axis=1))
                if frames.size == 0:
                    continue
                at = np.searchsorted(c.times, grid[frames])
                near = np.unique(np.clip(np.concatenate([at - 1, at, at + 1]), 0,
                                         c.times.size - 1))
                eps[ci][near] *= 0.5 if passes < _MAX_PASSES // 2 else 0.0
                new = reduce_keys(c.path, c.interpolation, c.times, c.values, eps[ci])
                span = _changed_span(c.times, keeps[ci], new)
                keeps[ci] = new
                if span is not None:
                    changed.append(span)
            simple = _apply(animation, cands, keeps, end)
            passes += 1
            if not changed:
                continue
            redo = np.zeros(grid.size, dtype=bool)
            for lo, hi in changed:
                redo |= (grid >= lo) & (grid <= hi)
            idx = np.flatnonzero(redo)
            bound[idx] = _bound(rig, simple, grid[idx], ref_world[idx], corners, used)
        simple, bound = _fewest_bytes(rig, animation, cands, keeps, end, grid, ref_world,
                                      corners, used, tol, bound)
        worst_bound = float(bound.max(initial=0.0))
        top = grid[np.argsort(bound.max(axis=1))[::-1][: max(1, measure_times // 2)]]
        top = np.setdiff1d(top, spread)
        measured = max(_mesh_error(pose(rig, simple, spread), ref_spread),
                       _mesh_error(pose(rig, simple, top), pose(rig, animation, top))
                       if top.size else 0.0)
        if measured <= tol:
            break
        share *= 0.25
    else:
        raise Skin2GltfError(f"--simplify: could not keep clip {animation.name!r} within "
                             f"{tolerance:g} of the diagonal (measured {measured / diagonal:.3g})")
    report = SimplifyReport(animation.name, before_keys, key_count(simple), before_bytes,
                            animation_bytes([simple]), diagonal, tol, worst_bound, measured,
                            grid.size, spread.size + top.size, passes)
    return simple, report


def simplify_rig(rig: Rig, tolerance: float, max_influences: int | None = 4
                 ) -> tuple[Rig, list[SimplifyReport]]:
    """Every clip of the rig simplified (see :func:`simplify_animation`), with one report each.

    The error is measured on what a viewer shows of the written file: each vertex's
    ``max_influences`` heaviest joints, renormalised (None: every influence as the rig has it).
    """
    shown = rig if max_influences is None else with_max_influences(rig, max_influences)
    out, reports = [], []
    for a in rig.animations:
        s, r = simplify_animation(shown, a, tolerance)
        out.append(s)
        reports.append(r)
    return replace(rig, animations=out), reports
