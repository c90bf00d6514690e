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
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from . import evaluate
from .dtypes import F64, I64
from .rig import Animation, Mesh, Rig
from .skinning import flat_view, morph_weights, world_matrices

MEASURE_TIMES = 64  # fewest times at which both clips are posed on every vertex
#: Vertex poses a measurement may spend: small rigs are measured at more times (up to
#: MAX_MEASURE_TIMES), which matters where the bound does not model the motion (morph weights).
MEASURE_BUDGET = 4_000_000
MAX_MEASURE_TIMES = 1024
#: A mesh's joints (U,) and its blocks of rows (first, last + 1, [W0, W_1, ...]) (see Poser).
_Part = tuple[I64, list[tuple[int, int, list[F64]]]]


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
        self.parts = [self._part(m)[0] for m in rig.meshes]
        #: For measuring: each mesh in pieces (mesh index, part, bound), the vertices that one
        #: joint moves most each, so that a bound leaves out all but the pieces that matter.
        self.pieces: list[tuple[int, _Part, _Hull | None]] = [
            (i, *self._part(piece)) for i, m in enumerate(rig.meshes) for piece in _pieces(m)]
        self.stack = _Stack([h for _, _, h in self.pieces])

    def _part(self, m: Mesh) -> tuple[_Part, _Hull | None]:
        """The joints ``m`` uses, its blocks of rows of ``W0`` and ``W_i``, and its bound."""
        on = m.weights != 0.0
        used, local = np.unique(m.joints[on], return_inverse=True)
        vid = np.broadcast_to(np.arange(m.positions.shape[0])[:, None], m.joints.shape)[on]
        part = (used, _row_blocks(m, on, vid, local.reshape(-1), used.size))
        return part, _mesh_hull(m, on, vid, local.reshape(-1), used)

    def _mats(self, animation: Animation, times: F64) -> F64:
        return evaluate.matrices(self.rig, animation, times)[1][..., :3, :]

    def diagonal(self, animation: Animation, times: F64, mats: F64 | None = None) -> float:
        """Bounding-box diagonal of every vertex at every one of ``times`` (``mats``: the
        clip's skinning matrices (F, J, 3, 4) there, when the caller has them).

        Exact, without posing every vertex at every time: every mesh is posed at the (up to
        6) times where the pieces' box bounds (:func:`_pieces`, :meth:`_Hull.box`) reach
        furthest; then a piece whose bound at a time lies inside the box of what has been
        posed cannot widen it, and is posed only at the other times."""
        mats = self._mats(animation, times) if mats is None else mats
        morph = morph_weights(self.rig, animation, times)
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        lazy = []
        stacked = self.stack.box(mats)
        for k, (i, part, hull) in enumerate(self.pieces):
            if hull is None or not hull.positive:
                lo, hi = self._widen(part, mats, morph[i], lo, hi)
                continue
            c = self.stack.column.get(k)
            lazy.append((part, morph[i], *(hull.box(mats, morph[i]) if c is None else
                                           (stacked[0][:, c], stacked[1][:, c]))))
        if not lazy:
            return float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0
        low = np.min([x[2] for x in lazy], axis=0)
        high = np.max([x[3] for x in lazy], axis=0)
        first = np.unique(np.concatenate([low.argmin(axis=0), high.argmax(axis=0)]))
        for i, part in enumerate(self.parts):
            w = morph[i]
            lo, hi = self._widen(part, mats[first], None if w is None else w[first], lo, hi)
        for part, w, blo, bhi in lazy:
            margin = _MARGIN * max(float(np.abs(blo).max()), float(np.abs(bhi).max()))
            reach = np.any(blo < lo + margin, axis=1) | np.any(bhi > hi - margin, axis=1)
            reach[first] = False  # posed already
            todo = np.flatnonzero(reach)
            if todo.size:
                lo, hi = self._widen(part, mats[todo], None if w is None else w[todo], lo, hi)
        return float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0

    def _widen(self, part: _Part, mats: F64, morph: F64 | None, lo: F64, hi: F64
               ) -> tuple[F64, F64]:
        """The box ``lo``, ``hi`` (3,) grown to hold a mesh's ``part`` posed by ``mats``
        (F, J, 3, 4) with morph weights ``morph`` (F, T) or None."""
        for _, _, acc in posed_blocks(part, mats, morph):
            # Per coordinate, contiguous: numpy reduces an (N, 3) array along N some 20x slower.
            rows = np.ascontiguousarray(acc.reshape(-1, 3).T)
            lo, hi = np.minimum(lo, rows.min(axis=1)), np.maximum(hi, rows.max(axis=1))
        return lo, hi

    def positions(self, animation: Animation, times: F64) -> list[F64]:
        """Every mesh's (F, V, 3) vertices at ``times``."""
        mats = self._mats(animation, times)
        out = []
        for i, w in enumerate(morph_weights(self.rig, animation, times)):
            p = np.empty((times.size, self.rig.meshes[i].positions.shape[0], 3))
            for rows, frames, acc in posed_blocks(self.parts[i], mats, w):
                p[frames, rows] = acc.transpose(1, 0, 2)
            out.append(p)
        return out

    def worst(self, a: Animation, b: Animation, times: F64, mats_b: F64 | None = None
              ) -> float:
        """The largest distance of any vertex between clips ``a`` and ``b`` at ``times``
        (``mats_b``: ``b``'s skinning matrices (F, J, 3, 4) there, when the caller has them).

        Exact, without posing every vertex at every time: every mesh is posed at the time of
        the largest error bound of any piece (:func:`_pieces`, :meth:`_Hull.error`); then,
        most promising piece first, each piece at the times where its bound exceeds the
        largest distance found so far: the others cannot hold the largest."""
        ma = self._mats(a, times)
        mb = self._mats(b, times) if mats_b is None else mats_b
        wa, wb = morph_weights(self.rig, a, times), morph_weights(self.rig, b, times)
        lazy = []
        stacked = self.stack.error(ma - mb)
        for k, (i, part, hull) in enumerate(self.pieces):
            if hull is None:
                continue  # no joint moves these vertices: both clips pose them at the origin
            c = self.stack.column.get(k)
            lazy.append((i, part, hull.error(ma, mb, wa[i], wb[i]) if c is None
                         else stacked[:, c]))
        if not lazy:
            return 0.0
        top = np.array([int(np.argmax(np.max([x[2] for x in lazy], axis=0)))])
        worst = max(self._largest(part, ma, mb, wa[i], wb[i], top)
                    for i, part in enumerate(self.parts))
        for i, part, bound in sorted(lazy, key=lambda x: -float(x[2].max())):
            todo = np.flatnonzero(bound * (1.0 + _MARGIN) > worst)
            todo = todo[todo != top[0]]
            if todo.size:
                worst = max(worst, self._largest(part, ma, mb, wa[i], wb[i], todo))
        return float(np.sqrt(worst))

    def _largest(self, part: _Part, ma: F64, mb: F64, wa: F64 | None, wb: F64 | None,
                 frames: I64) -> float:
        """The largest squared distance of any vertex of a mesh's ``part`` between the poses
        ``ma``, ``wa`` and ``mb``, ``wb`` (matrices (F, J, 3, 4), morph weights (F, T) or None)
        at ``frames``: one product on the difference of the matrices without morph targets."""
        if wa is None or wb is None:
            blocks = (d for _, _, d in posed_blocks(part, ma[frames] - mb[frames], None))
        else:
            pairs = zip(posed_blocks(part, ma[frames], wa[frames]),
                        posed_blocks(part, mb[frames], wb[frames]), strict=True)
            blocks = (x[2] - y[2] for x, y in pairs)
        return max((squared_length(d) for d in blocks), default=0.0)



def mesh_part(m: Mesh, used: I64) -> _Part:
    """A mesh's blocks of rows of ``W0`` and ``W_i`` (see :class:`Poser`) over the joints
    ``used`` (sorted palette indices, a superset of those ``m``'s nonzero weights name): two
    meshes of the same vertices and targets given one ``used`` get blocks of the same rows,
    which :func:`posed_blocks` poses in step."""
    on = m.weights != 0.0
    vid = np.broadcast_to(np.arange(m.positions.shape[0])[:, None], m.joints.shape)[on]
    return used, _row_blocks(m, on, vid, np.searchsorted(used, m.joints[on]), used.size)


def _row_blocks(m: Mesh, on: NDArray, vid: I64, local: I64, joints: int
                ) -> list[tuple[int, int, list[F64]]]:
    """``W0`` and ``W_i`` of ``m`` (influence ``on`` of vertex ``vid`` moved by its ``local``
    joint of ``joints``), in blocks of rows of at most :data:`Poser._ROWS_BYTES`."""
    v = m.positions.shape[0]
    points = [np.c_[m.positions, np.ones(v)]] + [
        np.c_[tg["POSITION"], np.zeros(v)] if "POSITION" in tg else np.zeros((v, 4))
        for tg in m.targets]
    rows = max(1, Poser._ROWS_BYTES // max(1, 32 * joints * len(points)))
    blocks = []
    for r0 in range(0, v, rows):
        r1 = min(v, r0 + rows)
        sel = (vid >= r0) & (vid < r1)
        ws = []
        for ph in points:
            w = np.zeros((r1 - r0, joints, 4))
            np.add.at(w, (vid[sel] - r0, local[sel]),
                      m.weights[on][sel, None] * ph[vid[sel]])  # repeated joints add
            ws.append(w.reshape(r1 - r0, -1))
        blocks.append((r0, r1, ws))
    return blocks


def posed_blocks(part: _Part, mats: F64, morph: F64 | None
                 ) -> Iterator[tuple[slice, slice, F64]]:
    """A mesh's ``part`` moved by matrices (F, J, 3, 4) with morph weights (F, T) or None,
    in blocks small enough to reduce while in cache: (vertices, frames, (V', F', 3))."""
    used, blocks = part
    f = mats.shape[0]
    for r0, r1, ws in blocks:
        step = max(1, Poser._OUT_BYTES // (24 * (r1 - r0)))
        for a in range(0, f, step):
            b = min(f, a + step)
            m = mats[a:b, used].transpose(1, 3, 0, 2).reshape(4 * used.size, -1)
            acc = _product(ws[0], m).reshape(r1 - r0, b - a, 3)
            for i, w in enumerate(ws[1:]):
                if morph is not None and i < morph.shape[1]:
                    acc += _product(w, m).reshape(r1 - r0, b - a, 3) * morph[a:b, i, None]
            yield slice(r0, r1), slice(a, b), acc

def _pieces(mesh: Mesh) -> list[Mesh]:
    """``mesh``'s vertices in pieces, one per joint that moves them most (its heaviest
    weight; the vertices no joint moves are one more piece), each with its morph deltas: a
    bound per piece is much tighter than one per mesh (on a walking character, only the feet
    reach the bottom of the box at every time). One piece: the mesh itself."""
    v = mesh.positions.shape[0]
    on = mesh.weights != 0.0
    heaviest = mesh.joints[np.arange(v), np.argmax(np.where(on, np.abs(mesh.weights), -1.0),
                                                   axis=1)] if v else np.zeros(0, np.int64)
    heaviest = np.where(on.any(axis=1), heaviest, -1)
    groups = np.unique(heaviest)
    if groups.size <= 1:
        return [mesh]
    out = []
    for g in groups:
        idx = np.flatnonzero(heaviest == g)
        out.append(replace(mesh, positions=mesh.positions[idx], faces=np.zeros((0, 3), np.int64),
                           joints=mesh.joints[idx], weights=mesh.weights[idx], normals=None,
                           uvs=None, attributes={},
                           targets=[{k: d[idx] for k, d in tg.items()} for tg in mesh.targets]))
    return out


#: Relative slack on the bounds that decide what :class:`Poser` may leave unposed: rounding in
#: the posed values and in the bounds is some 1e-16 of their size.
_MARGIN = 1e-12


def squared_length(d: F64) -> float:
    """The largest squared length of the (..., 3) vectors ``d``."""
    return float(np.einsum("...i,...i->...", d, d).max(initial=0.0))


@dataclass
class _Hull:
    """What bounds a mesh's skinned vertices without posing them.

    Attributes
    ----------
    corners : (U, 8, 4) per joint the mesh uses (``used``, palette indices), the homogeneous
        corners of the box that holds, at rest, the vertices that joint moves.
    factor : the largest sum of a vertex's absolute weights.
    positive : no vertex has a weight below 0.
    sums : the smallest and the largest sum of a vertex's weights (1 and 1 when normalised).
    extent, length : (T, 3) and (T,) per morph target, the largest absolute POSITION delta of
        any vertex along each axis and in length (zero rows for a target without deltas).

    Why the bounds hold. A vertex ``p`` is moved by ``x = sum_k w_k S_k [q; 1]`` with
    ``q = p + sum_i m_i d_i`` (morph weights ``m``, deltas ``d``); ``p`` lies in the box of
    every joint k that moves it, so ``q`` lies in that box grown by ``sum_i |m_i| extent_i`` on
    each side (:meth:`_boxes`).

    * Error of two poses (``S``, ``m``) and (``S'``, ``m'``): ``x - x' = sum_k w_k (D_k [q; 1]
      + S'_k [q - q'; 0])`` with ``D_k = S_k - S'_k``, so by the triangle inequality
      ``|x - x'| <= (sum_k |w_k|) max_k (|D_k [q; 1]| + |S'_k| sum_i |m_i - m'_i| length_i)``
      (``|S'_k|`` the Frobenius norm of its 3x3 part, at least its spectral norm).
      ``|D_k [q; 1]|`` is a convex function of ``q`` (a norm of an affine map), so its largest
      value on the grown box is at one of its 8 corners.
    * Box: with weights at least 0 that sum to ``s``, each coordinate of ``x`` is at most
      ``s Y``, ``Y`` the largest over k of that coordinate of ``S_k [q; 1]``, and ``s Y`` is at
      most the larger of ``s_min Y`` and ``s_max Y`` (linear in ``s``); that coordinate of
      ``S_k [q; 1]`` is a linear function of ``q``, whose largest value on the grown box is at
      a corner (likewise the smallest). A vertex that no joint moves is posed at the origin,
      which ``s_min = 0`` keeps inside.

    ``tests/test_keyerror_bounds.py`` checks both against every vertex of random rigs.
    """

    corners: F64
    factor: float
    positive: bool
    sums: tuple[float, float]
    used: I64
    extent: F64
    length: F64

    def _boxes(self, count: int, morph: F64 | None) -> F64:
        """(F or 1, U, 8, 4) the corners grown by the morph deltas at weights (F, T) or None."""
        if morph is None or self.length.size == 0:
            return self.corners[None]
        grow = np.abs(morph[:, : self.length.size]) @ self.extent  # (F, 3)
        bits = ((np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1) * 2.0 - 1.0
        out = np.repeat(self.corners[None], count, axis=0)
        out[..., :3] += bits[None, None] * grow[:, None, None, :]
        return out

    def _moved(self, mats: F64, morph: F64 | None) -> F64:
        """(F, U, 8, 3) the (grown) corners moved by the mesh's joints' ``mats`` (F, J, 3, 4)."""
        c = self._boxes(mats.shape[0], morph)
        return np.einsum("fuij,fucj->fuci", mats[:, self.used], np.broadcast_to(
            c, (mats.shape[0], *c.shape[1:])))

    def error(self, ma: F64, mb: F64, wa: F64 | None, wb: F64 | None) -> F64:
        """(F,) squared bound on the distance of any vertex between the poses ``ma``, ``wa``
        and ``mb``, ``wb`` (skinning matrices (F, J, 3, 4), morph weights (F, T) or None)."""
        moved = self._moved(ma - mb, wa)
        far = np.sqrt(np.einsum("fuci,fuci->fuc", moved, moved).max(axis=2))  # (F, U)
        if wa is not None and wb is not None and self.length.size:
            shift = np.abs(wa - wb)[:, : self.length.size] @ self.length  # (F,)
            far = far + np.linalg.norm(mb[:, self.used, :, :3], axis=(2, 3)) * shift[:, None]
        return (far.max(axis=1) * self.factor) ** 2

    def box(self, mats: F64, morph: F64 | None) -> tuple[F64, F64]:
        """(F, 3) bounds below and above every skinned vertex's coordinates at each time."""
        moved = self._moved(mats, morph)
        low, high = moved.min(axis=(1, 2)), moved.max(axis=(1, 2))
        s0, s1 = self.sums
        return np.minimum(s0 * low, s1 * low), np.maximum(s0 * high, s1 * high)


class _Stack:
    """The :class:`_Hull` bounds of many pieces without morph targets at once: one product
    for all their corners (a piece's own call costs more in numpy's overheads than in
    arithmetic). ``column[k]``: piece k's column in the results."""

    def __init__(self, hulls: list[_Hull | None]) -> None:
        self.column: dict[int, int] = {}
        corners, joints, factor, sums = [], [], [], []
        for k, h in enumerate(hulls):
            if h is None or h.length.size:
                continue
            self.column[k] = len(corners)
            corners.append(h.corners.reshape(-1, 4))
            joints.append(np.repeat(h.used, h.corners.shape[1]))
            factor.append(h.factor)
            sums.append(h.sums)
        self.starts = np.cumsum([0] + [c.shape[0] for c in corners])[:-1]
        self.corners = np.concatenate(corners) if corners else np.zeros((0, 4))
        self.joints = np.concatenate(joints) if joints else np.zeros(0, np.int64)
        self.factor = np.array(factor)
        self.sums = np.array(sums).reshape(-1, 2)
        self.by_joint = [(int(j), np.flatnonzero(self.joints == j))
                         for j in np.unique(self.joints)]

    def _moved(self, mats: F64) -> F64:
        """(F, C, 3) every corner moved by its joint's ``mats`` (F, J, 3, 4): one product per
        joint (gathering a matrix per corner and frame costs far more)."""
        out = np.empty((mats.shape[0], self.corners.shape[0], 3))
        for j, at in self.by_joint:
            out[:, at] = np.swapaxes(mats[:, j] @ self.corners[at].T, 1, 2)
        return out

    def error(self, diff: F64) -> F64:
        """(F, P) :meth:`_Hull.error` of each stacked piece."""
        if not self.column:
            return np.zeros((diff.shape[0], 0))
        moved = self._moved(diff)
        sq = np.einsum("fci,fci->fc", moved, moved)
        return np.maximum.reduceat(sq, self.starts, axis=1) * self.factor**2

    def box(self, mats: F64) -> tuple[F64, F64]:
        """(F, P, 3) and (F, P, 3): :meth:`_Hull.box` of each stacked piece."""
        if not self.column:
            empty = np.zeros((mats.shape[0], 0, 3))
            return empty, empty
        moved = self._moved(mats)
        low = np.minimum.reduceat(moved, self.starts, axis=1)
        high = np.maximum.reduceat(moved, self.starts, axis=1)
        s0, s1 = self.sums[None, :, :1], self.sums[None, :, 1:]
        return np.minimum(s0 * low, s1 * low), np.maximum(s0 * high, s1 * high)


def _mesh_hull(mesh: Mesh, on: NDArray, vid: I64, local: I64, used: I64) -> _Hull | None:
    """The :class:`_Hull` of ``mesh`` whose influences ``on`` (V, I) (of vertex ``vid`` on joint
    ``used[local]``, flattened) use the palette joints ``used``; None for a mesh without any."""
    count = used.size
    if count == 0:
        return None
    lo = np.full((count, 3), np.inf)
    hi = np.full((count, 3), -np.inf)
    p = mesh.positions[vid]
    np.minimum.at(lo, local, p)
    np.maximum.at(hi, local, p)
    bits = ((np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1).astype(bool)
    corners = np.ones((count, 8, 4))
    corners[..., :3] = np.where(bits[None], hi[:, None], lo[:, None])
    w = np.where(on, mesh.weights, 0.0)
    sums = w.sum(axis=1)
    deltas = [np.abs(tg["POSITION"]) if "POSITION" in tg else np.zeros((1, 3))
              for tg in mesh.targets]
    extent = np.array([d.max(axis=0, initial=0.0) for d in deltas]).reshape(-1, 3)
    length = np.array([np.linalg.norm(d, axis=1).max(initial=0.0) for d in deltas])
    return _Hull(corners, float(np.abs(w).sum(axis=1).max()), bool(np.all(w >= 0.0)),
                 (float(sums.min()), float(sums.max())), used, extent, length)
