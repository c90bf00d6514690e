"""How far one clip puts a rig's skinned vertices from another's: the error that ``--resample``
and ``--simplify`` report, and that ``--simplify`` keeps within its tolerance.

Pure numpy on a :class:`~skin2gltf.rig.Rig` and two of its clips; no I/O. The error of a clip
is always measured against the **input** clip as a viewer plays it (its own keys, LINEAR slerped
or lerped, STEP held, CUBICSPLINE as the glTF Hermite curve: :func:`skin2gltf.skinning
.sample_channel`), on every vertex of the skinned mesh (morph targets, then linear blend
skinning, as :func:`skin2gltf.evaluate.pose` gives it), as the largest distance of any vertex
at any of :func:`error_times`: every key time of either clip and the midpoint between each two
consecutive ones. Why those: between two consecutive times of that union neither clip has a
key, so every channel of both is one straight piece (a lerp, a slerp, or a held value); the
difference of two straight pieces is largest at one end of the span for translations, scales
and morph weights (exactly), and for rotations and chains of joints the bulge in between is of
second order, which the midpoint catches. An input clip with CUBICSPLINE channels bulges
inside its spans: there three evenly spaced times go between each two.

The diagonal is that of the input clip's vertices at the times measured. Posing every vertex
at every time costs ``times x vertices`` (a 34k-vertex character at 2,000 times is 70 million
vertex poses), so a rig is posed at most at as many times as :data:`MEASURE_BUDGET` vertex poses
allow (:func:`measure_count`: 64 to 1,024). Past that, a cheap upper bound on every joint's error
(:func:`bound_from_world`) is taken at every time, and every vertex is posed at half that many
times where the bound is largest and half spread over the clip (which also give the diagonal).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from . import evaluate
from .dtypes import F64, I64
from .rig import Animation, Rig
from .skinning import flat_view, morph_weights, world_matrices

MEASURE_TIMES = 64  # fewest times at which both clips are posed on every vertex
#: Vertex poses a measurement may spend: small rigs are measured at more times (up to
#: MAX_MEASURE_TIMES), which matters where the bound does not model the motion (morph weights).
MEASURE_BUDGET = 4_000_000
MAX_MEASURE_TIMES = 1024


def key_times(animation: Animation) -> F64:
    """(K,) the clip's distinct key times over every channel, increasing."""
    times = [c.times for c in animation.channels if c.times.size]
    return np.unique(np.concatenate(times)) if times else np.zeros(0)


def error_times(reference: Animation, clip: Animation) -> F64:
    """The times at which ``clip`` is compared with ``reference`` (see the module's notes).

    Returns
    -------
    (F,) float64 increasing: every key time of either clip and the midpoint between each two
    consecutive ones; three evenly spaced times between two where ``reference`` has a
    CUBICSPLINE channel.
    """
    keys = np.union1d(key_times(reference), key_times(clip))
    if keys.size < 2:
        return keys
    cubic = any(c.interpolation == "CUBICSPLINE" for c in reference.channels)
    u = np.arange(4 if cubic else 2) / (4 if cubic else 2)
    inner = keys[:-1, None] + u[None, :] * np.diff(keys)[:, None]
    return np.append(inner.reshape(-1), keys[-1])


def measure_count(rig: Rig) -> int:
    """How many times every vertex of ``rig`` is posed for one measurement: as many as
    :data:`MEASURE_BUDGET` vertex poses allow, from :data:`MEASURE_TIMES` to
    :data:`MAX_MEASURE_TIMES`."""
    vertices = max(1, sum(m.positions.shape[0] for m in rig.meshes))
    return int(np.clip(MEASURE_BUDGET // vertices, MEASURE_TIMES, MAX_MEASURE_TIMES))


def spread_times(grid: F64, count: int) -> F64:
    """About ``count`` of ``grid``'s times, evenly spread (its first and last among them)."""
    return grid[np.unique(np.linspace(0, grid.size - 1, max(2, count)).round().astype(np.int64))]


@dataclass
class ClipError:
    """How far a clip is from the input clip (see :func:`clip_error`).

    Attributes
    ----------
    clip : the clip's name (None if unnamed).
    diagonal : bounding-box diagonal of the input clip's vertices, metres.
    measured : the largest distance of any vertex between the two clips, metres, at the
        ``measured_times`` of the ``times`` (every one when the rig is small).
    bound : an upper bound on that distance at every one of the ``times``, metres.
    times, measured_times : how many times were bounded, and posed on every vertex.
    """

    clip: str | None
    diagonal: float
    measured: float
    bound: float
    times: int
    measured_times: int

    @property
    def relative(self) -> float:
        """``measured`` as a fraction of ``diagonal`` (0 for a rig without vertices)."""
        return self.measured / self.diagonal if self.diagonal > 0 else 0.0


def clip_error(rig: Rig, reference: Animation, clip: Animation,
               times: F64 | None = None) -> ClipError:
    """How far ``clip`` puts ``rig``'s vertices from where ``reference`` (the input) puts them.

    Parameters
    ----------
    rig : the rig as a viewer shows it (e.g. :func:`skin2gltf.skinning.with_max_influences`).
    reference : the input clip; clip : the clip to judge (resampled, simplified).
    times : (F,) the times to compare at; default :func:`error_times`.

    Returns
    -------
    :class:`ClipError`, distances in the rig's units (metres).
    """
    flat = flat_view(rig)
    grid = error_times(reference, clip) if times is None else np.asarray(times, np.float64)
    poser = Poser(flat)
    count = measure_count(flat)
    if not flat.meshes or not flat.skins or grid.size == 0:
        return ClipError(clip.name, 0.0, 0.0, 0.0, int(grid.size), 0)
    joints = flat.skins[0].joints
    box, factor = corners(flat, influences(flat))
    ref_world = world_matrices(flat.skeleton, reference, grid)[:, joints]
    world = world_matrices(flat.skeleton, clip, grid)[:, joints]
    bound = bound_from_world(world, ref_world, box, factor).max(axis=1, initial=0.0)
    if grid.size <= count:
        chosen = grid
        diagonal = poser.diagonal(reference, grid)
    else:
        spread = spread_times(grid, count // 2)
        top = grid[np.argsort(bound)[::-1][: count // 2]]
        chosen = np.union1d(spread, top)
        diagonal = poser.diagonal(reference, spread)
    measured = poser.worst(clip, reference, chosen)
    return ClipError(clip.name, diagonal, measured, float(bound.max(initial=0.0)),
                     int(grid.size), int(chosen.size))


# --- the pieces: a bound per joint, every vertex posed -------------------------------------------


def influences(rig: Rig) -> list[tuple[int, F64, float]]:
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


def corners(rig: Rig, influences: list[tuple[int, F64, float]]) -> tuple[F64, F64]:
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


def bound_from_world(world: F64, ref_world: F64, corners: F64, factor: F64) -> F64:
    """(F, J) upper bound on how far any vertex of joint k moves between two clips whose skin
    joints' world frames are ``world`` and ``ref_world`` (F, J, 4, 4).

    ``|sum_k w_k D_k p| <= (sum_k |w_k|) max_k |D_k p|``, and ``|D_k p|`` is convex in ``p``, so
    at most its largest value at a corner of the box holding joint k's vertices.
    """
    d = (ref_world - world)[:, :, :3, :]
    moved = d @ np.swapaxes(corners, 1, 2)[None]  # (F, J, 3, 8)
    e = np.sqrt(np.einsum("fjac,fjac->fjc", moved, moved).max(axis=-1))
    return e * factor[None]


def _product(a: F64, b: F64) -> F64:
    """``a @ b``; for a short inner dimension numpy's own loop (einsum), which stays on one
    core: a threaded BLAS took up to 10x as long on such shapes on a busy machine."""
    return np.einsum("ik,kj->ij", a, b) if a.shape[1] <= 16 else a @ b


class Poser:
    """Every vertex of a flat-view rig at many times, as :func:`skin2gltf.evaluate.pose` gives
    it (morph targets, then linear blend skinning), computed for measuring.

    Why a skinning of its own rather than :func:`skin2gltf.evaluate.evaluate`: a measurement
    poses the rig at up to a thousand times, twice (both clips), for every candidate key that
    ``--simplify`` tries, and only needs the largest distance and the bounding box, never the
    posed arrays; and the difference of two clips without morph targets is one product on the
    difference of their matrices. Its matrices are evaluate's (:func:`skin2gltf.evaluate
    .matrices`); its positions equal evaluate's to rounding (``tests/test_evaluate.py``).

    Skinning is linear in the matrices and in the points: a mesh's vertices at F times are
    ``W0 @ S + sum_i w_i(t) (W_i @ S)``, matrix products with ``S`` (4U, 3F) the 3x4 matrices of
    the U joints the mesh uses at every time, ``W0[v, 4u + i] = w_vu [p_v; 1][i]`` and ``W_i``
    the same for morph target i's POSITION deltas (as directions, ``[d; 0]``). BLAS products
    instead of gathering a matrix per vertex, influence and frame. The difference of two clips
    without morph targets is the same product on the difference of their matrices.
    """

    _ROWS_BYTES = 16 * 2**20  # float64 blocks of W rows
    _OUT_BYTES = 2 * 2**20  # results per block of rows and frames, reduced while in cache

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.parts: list[tuple[I64, list[tuple[int, int, list[F64]]]]] = []
        for m in rig.meshes:
            v = m.positions.shape[0]
            on = m.weights != 0.0
            used, local = np.unique(m.joints[on], return_inverse=True)
            local = local.reshape(-1)
            vid = np.broadcast_to(np.arange(v)[:, None], m.joints.shape)[on]
            points = [np.c_[m.positions, np.ones(v)]] + [
                np.c_[tg["POSITION"], np.zeros(v)] if "POSITION" in tg else np.zeros((v, 4))
                for tg in m.targets]
            rows = max(1, self._ROWS_BYTES // max(1, 32 * used.size * len(points)))
            blocks = []
            for r0 in range(0, v, rows):
                r1 = min(v, r0 + rows)
                sel = (vid >= r0) & (vid < r1)
                ws = []
                for ph in points:
                    w = np.zeros((r1 - r0, used.size, 4))
                    np.add.at(w, (vid[sel] - r0, local[sel]),
                              m.weights[on][sel, None] * ph[vid[sel]])  # repeated joints add
                    ws.append(w.reshape(r1 - r0, -1))
                blocks.append((r0, r1, ws))
            self.parts.append((used, blocks))

    def _blocks(self, mi: int, mats: F64, morph: F64 | None
                ) -> Iterator[tuple[slice, slice, F64]]:
        """Mesh ``mi`` moved by matrices (F, J, 3, 4) with morph weights (F, T) or None, in
        blocks small enough to reduce while in cache: (vertices, frames, (V', F', 3) values)."""
        used, blocks = self.parts[mi]
        f = mats.shape[0]
        for r0, r1, ws in blocks:
            step = max(1, self._OUT_BYTES // (24 * (r1 - r0)))
            for a in range(0, f, step):
                b = min(f, a + step)
                m = mats[a:b, used].transpose(1, 3, 0, 2).reshape(4 * used.size, -1)
                acc = _product(ws[0], m).reshape(r1 - r0, b - a, 3)
                for i, w in enumerate(ws[1:]):
                    if morph is not None and i < morph.shape[1]:
                        acc += _product(w, m).reshape(r1 - r0, b - a, 3) * morph[a:b, i, None]
                yield slice(r0, r1), slice(a, b), acc

    def _mats(self, animation: Animation, times: F64) -> F64:
        return evaluate.matrices(self.rig, animation, times)[1][..., :3, :]

    def diagonal(self, animation: Animation, times: F64) -> float:
        """Bounding-box diagonal of every vertex at every one of ``times``."""
        mats = self._mats(animation, times)
        morph = morph_weights(self.rig, animation, times)
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for i, w in enumerate(morph):
            for _, _, acc in self._blocks(i, mats, w):
                flat = acc.reshape(-1, 3)
                lo, hi = np.minimum(lo, flat.min(axis=0)), np.maximum(hi, flat.max(axis=0))
        return float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0

    def positions(self, animation: Animation, times: F64) -> list[F64]:
        """Every mesh's (F, V, 3) vertices at ``times``."""
        mats = self._mats(animation, times)
        out = []
        for i, w in enumerate(morph_weights(self.rig, animation, times)):
            p = np.empty((times.size, self.rig.meshes[i].positions.shape[0], 3))
            for rows, frames, acc in self._blocks(i, mats, w):
                p[frames, rows] = acc.transpose(1, 0, 2)
            out.append(p)
        return out

    def worst(self, a: Animation, b: Animation, times: F64) -> float:
        """The largest distance of any vertex between clips ``a`` and ``b`` at ``times``."""
        ma, mb = self._mats(a, times), self._mats(b, times)
        wa, wb = morph_weights(self.rig, a, times), morph_weights(self.rig, b, times)
        worst = 0.0
        for i, m in enumerate(self.rig.meshes):
            if m.targets:
                pairs = zip(self._blocks(i, ma, wa[i]), self._blocks(i, mb, wb[i]), strict=True)
                diffs = (x[2] - y[2] for x, y in pairs)
            else:
                diffs = (d for _, _, d in self._blocks(i, ma - mb, None))
            for d in diffs:
                worst = max(worst, float(np.einsum("vfi,vfi->vf", d, d).max()))
        return float(np.sqrt(worst))
