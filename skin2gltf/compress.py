"""How far a delivered file is from the input, and the bits that keep it within a budget: the
math of ``convert --compress`` (the integers are :mod:`skin2gltf.quantized`'s, the bytes
:mod:`skin2gltf.io.gltf_compress`'s, the steps :mod:`skin2gltf.deliver`'s).

Pure numpy on the model; no I/O. The promise: every vertex of every clip, posed as a viewer
poses the written file (its integers dequantized as ``KHR_mesh_quantization`` says, its keys as
the ``EXT_meshopt_compression`` filters decode them), stays within ``tolerance`` x the clip's
bounding-box diagonal of where the **input** puts it (:func:`delivery_errors`).
:func:`choose_geometry` picks the weight type and each grid's fewest position bits whose error
fits a budget.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .dtypes import F64, I64
from .evaluate import matrices
from .keyerror import (
    error_times,
    key_times,
    measure_count,
    mesh_part,
    posed_blocks,
    spread_times,
)
from .quantized import (
    POSITION_BITS,
    Geometry,
    PositionGrid,
    dequantize_weights,
    dequantized,
    grid_key,
    position_grids,
    quantize_weights,
)
from .rig import Animation, Rig
from .skinning import flat_view, morph_weights

#: Vertex poses (vertices x times, over every clip) from which a measurement takes the
#: compiled kernel (:mod:`skin2gltf.fastcheck`). Importing numba and loading the kernel from
#: its cache take about a second (numba's registries import scipy.linalg), and the kernel
#: poses a vertex about a fifth faster than the products of :func:`_posed_rows` on one BLAS
#: thread (RobotExpressive, 7k vertices at 950 times: 0.27 s and 0.33 s of CPU): it pays from
#: about a hundred million poses.
COMPILED_POSES = 100_000_000
#: Times posed at once while measuring (their matrices are all that is held per time).
_KERNEL_TIMES = 256
#: Float64 bytes of posed vertices (frames x 3 x vertices) held at a time while measuring:
#: at 4 MiB, RobotExpressive's check spent a fifth of its time in the kernel (fresh pages
#: for each block's temporaries); at 16 MiB hardly any, for the same products.
_POSED_BYTES = 16 * 2**20


# --- measuring ------------------------------------------------------------------------------------


def measure_times(reference: Animation, clip: Animation, rig: Rig) -> F64:
    """The times a delivered clip is measured at: every key time of either clip and the
    midpoints (:func:`skin2gltf.keyerror.error_times`), spread down to what
    :func:`skin2gltf.keyerror.measure_count` allows for the rig's size."""
    grid = error_times(reference, clip)
    count = measure_count(rig)
    return grid if grid.size <= count else spread_times(grid, count)


def _compiled(poses: int):
    """:mod:`skin2gltf.fastcheck` when ``poses`` vertex poses are worth numba's import and it
    has numba, else None."""
    if poses < COMPILED_POSES:
        return None
    from . import fastcheck

    return fastcheck if fastcheck.available() else None


def _kernel_distance(kernel, a: Rig, clip_a: Animation, b: Rig, clip_b: Animation, times: F64
                     ) -> tuple[float, float]:
    """:func:`worst_distance` by the compiled kernel, a few hundred times at a time."""
    worst, lo, hi = 0.0, np.full(3, np.inf), np.full(3, -np.inf)
    for s in range(0, times.size, _KERNEL_TIMES):
        t = times[s:s + _KERNEL_TIMES]
        ma, mb = matrices(a, clip_a, t)[1], matrices(b, clip_b, t)[1]
        wa, wb = morph_weights(a, clip_a, t), morph_weights(b, clip_b, t)
        for k, (xa, xb) in enumerate(zip(a.meshes, b.meshes, strict=True)):
            w, box = kernel.worst_and_box(xa, ma, wa[k], xb, mb, wb[k])
            worst, lo, hi = max(worst, w), np.minimum(lo, box[0]), np.maximum(hi, box[1])
    diagonal = float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0
    return worst, diagonal


def _stacked(mats: F64, used: I64) -> F64:
    """Skinning matrices (F, J, 3, 4) of the joints ``used`` as one (3F, 4U) array: frame f's
    row i of joint u's matrix in row 3f + i, columns 4u to 4u + 3."""
    return np.ascontiguousarray(mats[:, used].transpose(0, 2, 1, 3).reshape(3 * mats.shape[0],
                                                                            -1))


def _posed_rows(stacked: F64, ws: list[F64], scale: F64 | None, rows: slice) -> F64:
    """The vertices ``rows`` of one block of a mesh's rows ``ws`` (``W0`` and each morph
    target's ``W_i``, :func:`skin2gltf.keyerror.mesh_part`) posed by the ``stacked`` matrices
    (:func:`_stacked`) and morph weights ``scale`` (3F, T: each frame's thrice) or None:
    (3F, V'), coordinate i of frame f in row 3f + i, a column per vertex, so that the products
    and the sums over coordinates run along contiguous rows."""
    out = stacked @ ws[0][rows].T
    for i, w in enumerate(ws[1:]):
        if scale is not None and i < scale.shape[1]:
            out += (stacked @ w[rows].T) * scale[:, i, None]
    return out


def _row_steps(part: tuple, frames: int) -> list[tuple[list[F64], slice]]:
    """The blocks of a mesh's ``part`` as (rows, vertices) of at most :data:`_POSED_BYTES`
    when posed at ``frames`` times."""
    step = max(1, _POSED_BYTES // (24 * max(1, frames)))
    return [(ws, slice(v, min(v + step, r1 - r0))) for r0, r1, ws in part[1]
            for v in range(0, r1 - r0, step)]


def _repeated(morph: F64 | None) -> F64 | None:
    return None if morph is None else np.repeat(morph, 3, axis=0)


def _paired_rows(a: Rig, b: Rig) -> list[tuple[I64, tuple, tuple]]:
    """Per mesh of flat views ``a`` and ``b`` (the same meshes, vertex for vertex): the joints
    either moves it by, and each one's rows over them (blocks of the same vertices)."""
    out = []
    for ma, mb in zip(a.meshes, b.meshes, strict=True):
        used = np.union1d(ma.joints[ma.weights != 0.0], mb.joints[mb.weights != 0.0])
        out.append((used, mesh_part(ma, used), mesh_part(mb, used)))
    return out


def worst_distance(a: Rig, clip_a: Animation, b: Rig, clip_b: Animation, times: F64,
                   rows: list[tuple[I64, tuple, tuple]] | None = None) -> tuple[float, float]:
    """The largest distance of any vertex between flat view ``a`` playing ``clip_a`` and flat
    view ``b`` playing ``clip_b`` (the same meshes, vertex for vertex) at ``times``, and the
    bounding-box diagonal of ``a``'s vertices there; every vertex posed at every time, by
    products on their rows (``rows``: :func:`_paired_rows`, made when not given)
    (:func:`_kernel_distance` is the same by the compiled kernel)."""
    rows = _paired_rows(a, b) if rows is None else rows
    worst, lo, hi = 0.0, np.full(3, np.inf), np.full(3, -np.inf)
    times = np.asarray(times, np.float64)
    for s in range(0, times.size, _KERNEL_TIMES):
        t = times[s:s + _KERNEL_TIMES]
        ma, mb = matrices(a, clip_a, t)[1][..., :3, :], matrices(b, clip_b, t)[1][..., :3, :]
        wa, wb = morph_weights(a, clip_a, t), morph_weights(b, clip_b, t)
        for k, (used, pa, pb) in enumerate(rows):
            if not used.size:
                continue  # no joint moves it: both pose it at the origin
            sa, sb, ca, cb = _stacked(ma, used), _stacked(mb, used), _repeated(wa[k]), \
                _repeated(wb[k])
            for (ws_a, v), (ws_b, _) in zip(_row_steps(pa, t.size), _row_steps(pb, t.size),
                                            strict=True):
                xa = _posed_rows(sa, ws_a, ca, v)
                d = _posed_rows(sb, ws_b, cb, v) - xa
                d *= d
                worst = max(worst, float((d[0::3] + d[1::3] + d[2::3]).max()))
                lo = np.minimum(lo, [xa[i::3].min() for i in range(3)])
                hi = np.maximum(hi, [xa[i::3].max() for i in range(3)])
    diagonal = float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0
    return float(np.sqrt(worst)), diagonal


@dataclass
class DeliveryError:
    """The worst vertex error of one delivered clip against the input clip (metres), the
    input clip's bounding-box diagonal, and the times measured."""

    clip: str
    worst: float
    diagonal: float
    times: int

    @property
    def relative(self) -> float:
        """``worst`` as a fraction of the diagonal (0 without vertices)."""
        return self.worst / self.diagonal if self.diagonal > 0 else 0.0


def delivery_errors(reference: Rig, delivered: Rig, most: int | None = None
                    ) -> list[DeliveryError]:
    """Every clip of ``delivered`` (the rig as a viewer sees the written file) against the
    same clip of ``reference`` (the input as a viewer sees it), at :func:`measure_times` (at
    most ``most`` of them, spread over the clip, when given). A rig without clips is measured
    at its rest pose."""
    out = []
    pairs = list(zip(reference.animations, delivered.animations, strict=True))
    if not pairs:
        rest = Animation(None)
        pairs = [(rest, rest)]
    grids = [_measured_times(ref, clip, reference, most) for ref, clip in pairs]
    vertices = sum(m.positions.shape[0] for m in reference.meshes)
    kernel = _compiled(vertices * sum(t.size for t in grids))
    fa, fb = flat_view(reference), flat_view(delivered)
    rows = _paired_rows(fa, fb) if kernel is None else None
    for (ref, clip), times in zip(pairs, grids, strict=True):
        worst, diagonal = (_kernel_distance(kernel, fa, ref, fb, clip, times) if rows is None
                           else worst_distance(fa, ref, fb, clip, times, rows))
        out.append(DeliveryError(ref.title, worst, diagonal, int(times.size)))
    return out


def _measured_times(ref: Animation, clip: Animation, reference: Rig, most: int | None) -> F64:
    times = measure_times(ref, clip, reference)
    if most is not None and times.size > most:
        times = spread_times(times, most)
    return times if times.size else np.zeros(1)


#: Times of each clip at which the geometry is judged while it is chosen (the check after is
#: at every time :func:`measure_times` gives): rounding the rest positions and weights moves a
#: vertex by a similar amount in every pose, so a few poses spread over the clip tell the bits.
CHOOSE_TIMES = 24


def _joint_gains(flat: Rig) -> F64:
    """Per skin joint of the flat view (J,), the largest factor by which its skinning
    matrix's linear part (any clip, at up to :data:`CHOOSE_TIMES` times, and at rest)
    stretches a vector."""
    gains = np.zeros(flat.skins[0].joints.shape[0] if flat.skins else 0)
    for a in [*flat.animations, Animation(None)]:
        mats = matrices(flat, a, dense_key_times(a))[1][..., :3, :3]
        if mats.size:
            norms = np.linalg.norm(mats.reshape(-1, 3, 3), ord=2, axis=(1, 2))
            gains = np.maximum(gains, norms.reshape(mats.shape[:2]).max(axis=0))
    return gains


def grid_gains(reference: Rig, flat: Rig) -> dict[object, float]:
    """Per grid key, the largest stretch (:func:`_joint_gains`, at least 1) of any joint that
    moves a vertex on it: a vertex's posed position is a convex blend of its joints' matrices
    applied to it, so a rest position off by d is posed off by at most that times d. Per grid,
    not over the rig: a rigid mesh's node may scale its units (RobotExpressive's by 100) where
    the skinned meshes' matrices do not."""
    gains = _joint_gains(flat)
    out: dict[object, float] = {}
    for k, (m, fm) in enumerate(zip(reference.meshes, flat.meshes, strict=True)):
        used = np.unique(fm.joints[fm.weights != 0.0])
        g = float(gains[used].max()) if used.size and gains.size else 1.0
        key = grid_key(m, k)
        out[key] = max(out.get(key, 1.0), g)
    return out


def dense_key_times(animation: Animation) -> F64:
    """Up to :data:`CHOOSE_TIMES` of the clip's key times, spread over it (0 for none)."""
    keys = key_times(animation)
    return spread_times(keys, CHOOSE_TIMES) if keys.size > 1 else np.zeros(1)


def _rest_diagonal(flat: Rig) -> float:
    """The bounding-box diagonal of the flat view's vertices at rest, posed as
    :meth:`skin2gltf.keyerror.Poser.positions` poses them (the same rows and products,
    without the bounds a Poser makes for measuring clips)."""
    rest, t = Animation(None), np.zeros(1)
    mats = matrices(flat, rest, t)[1][..., :3, :]
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for m, w in zip(flat.meshes, morph_weights(flat, rest, t), strict=True):
        part = mesh_part(m, np.unique(m.joints[m.weights != 0.0]))
        for _, _, acc in posed_blocks(part, mats, w):
            pts = acc.reshape(-1, 3)
            lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    return float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0


def _position_errors(rig: Rig, grids: dict[object, PositionGrid]) -> dict[object, float]:
    """Per grid, the largest distance of a rest position from its place on it, plus as much
    for each morph target of the mesh (the deltas' rounding, per unit weight)."""
    worst: dict[object, float] = {}
    for k, m in enumerate(rig.meshes):
        key = grid_key(m, k)
        g = grids.get(key)
        if g is None or not m.positions.size:
            continue
        off = [g.dequantize(g.quantize(m.positions)) - m.positions]
        for tg in m.targets:
            d = g.deltas(tg["POSITION"])
            if d is not None:
                off.append(d * g.scale - tg["POSITION"])
        e = max(float(np.linalg.norm(o, axis=1).max()) for o in off) * (1 + len(m.targets))
        worst[key] = max(worst.get(key, 0.0), e)
    return worst


class MeshErrors:
    """How far each mesh of ``reference`` moves when stored otherwise: ``self(candidate)``, per
    mesh of ``reference`` (M,), the largest distance of any of its vertices between
    ``reference`` and ``candidate`` (the same skeleton and meshes, vertex for vertex, e.g.
    stored with fewer bits), both playing ``reference``'s clips, at up to :data:`CHOOSE_TIMES`
    key times of each and at rest.

    Both play the same matrices and morph weights, so neither is posed: skinning is linear in
    the rows of the product that poses a mesh (:class:`skin2gltf.keyerror.Poser`: weight
    times rest point, per joint, and the same for each morph target's deltas), and the
    candidate's vertices less the reference's are one product on the difference of their rows
    (:func:`_moved_by`). The matrices (of every clip's times, stacked) and the reference's rows
    are made once; a mesh the candidate stores as the reference does moves by 0."""

    def __init__(self, reference: Rig) -> None:
        self.flat = flat_view(reference)
        clips = [*reference.animations, Animation(None)]
        self.times = [(a, dense_key_times(a)) for a in clips]
        mats = [matrices(self.flat, a, t)[1][..., :3, :] for a, t in self.times]
        self.mats = np.concatenate(mats) if mats else np.zeros((0, 0, 3, 4))
        morphs = [morph_weights(self.flat, a, t) for a, t in self.times]
        self.morph = [None if m[0] is None else np.concatenate(m)
                      for m in zip(*morphs, strict=True)]
        self.used = [np.unique(m.joints[m.weights != 0.0]) for m in self.flat.meshes]
        self._rows: dict[tuple[int, bytes], object] = {}
        self._stacked: dict[bytes, F64] = {}

    def __call__(self, candidate: Rig) -> F64:
        fb = flat_view(candidate)
        worst = np.zeros(len(self.flat.meshes))
        for k, (ma, mb) in enumerate(zip(self.flat.meshes, fb.meshes, strict=True)):
            if ma.positions.size and self.mats.size and not _stored_alike(ma, mb):
                used = np.union1d(self.used[k], mb.joints[mb.weights != 0.0])
                key = used.tobytes()
                if (k, key) not in self._rows:
                    self._rows[k, key] = mesh_part(ma, used)
                if key not in self._stacked:
                    self._stacked[key] = _stacked(self.mats, used)
                worst[k] = _moved_by(self._rows[k, key], mesh_part(mb, used),
                                     self._stacked[key], self.morph[k])
        return worst


def _stored_alike(a, b) -> bool:
    """Whether flat-view meshes ``a`` and ``b`` pose alike: the same rest positions,
    influences and morph deltas."""
    return (np.array_equal(a.positions, b.positions) and np.array_equal(a.joints, b.joints)
            and np.array_equal(a.weights, b.weights)
            and all(np.array_equal(ta.get("POSITION"), tb.get("POSITION"))
                    for ta, tb in zip(a.targets, b.targets, strict=True)))


def _moved_by(part_a: tuple, part_b: tuple, stacked: F64, morph: F64 | None) -> float:
    """The largest distance between a mesh posed by its rows ``part_a`` and by ``part_b``
    (:func:`skin2gltf.keyerror.mesh_part`, over the same joints) at the ``stacked`` matrices
    (:func:`_stacked`) and morph weights (F, T) or None: the pose of the difference of the
    rows (skinning is linear in them)."""
    frames = stacked.shape[0] // 3
    diff = (part_a[0], [(r0, r1, [wb - wa for wa, wb in zip(ws_a, ws_b, strict=True)])
                        for (r0, r1, ws_a), (_, _, ws_b) in zip(part_a[1], part_b[1],
                                                                strict=True)])
    scale, worst = _repeated(morph), 0.0
    for ws, v in _row_steps(diff, frames):
        d = _posed_rows(stacked, ws, scale, v)
        d *= d
        worst = max(worst, float((d[0::3] + d[1::3] + d[2::3]).max()))
    return float(np.sqrt(worst))


def _with_weights(reference: Rig, bits: int, coarse: dict | None = None) -> Rig:
    geometry = Geometry({}, bits, coarse or {})
    meshes = [m if m.skin is None else
              replace(m, weights=dequantize_weights(geometry.weights(m.weights, k)))
              for k, m in enumerate(reference.meshes)]
    return replace(reference, meshes=meshes)


def _weight_error(measure: MeshErrors, reference: Rig, bits: int, coarse: dict | None = None
                  ) -> float:
    """The largest distance, over every clip at up to :data:`CHOOSE_TIMES` key times, that
    rounding the weights to ``bits`` bits (``coarse``: per mesh part, the vertices whose 16-bit
    weights are coarse) moves a vertex (:class:`MeshErrors`)."""
    if not any(m.skin is not None for m in reference.meshes):
        return 0.0
    return float(measure(_with_weights(reference, bits, coarse)).max(initial=0.0))


#: The share of the geometry's budget by which coarse 16-bit weights may move a vertex
#: (:func:`coarse_weights`), and the vertices posed at once to find them.
COARSE_SHARE = 0.5
_COARSE_VERTICES = 2048


def coarse_weights(reference: Rig, limit: float) -> dict[int, np.ndarray]:
    """Per skinned mesh part, the vertices whose weights may be coarse
    (:func:`skin2gltf.quantized.quantize_weights`): those that rounding them so moves by at
    most ``limit`` (metres) in every clip at up to :data:`CHOOSE_TIMES` key times and at rest,
    the move ``sum_i (c_i - w_i) M_i p`` of the rest position computed at each of those poses.
    A vertex whose joints move alike (most of a limb's) barely moves; one between joints that
    turn apart does."""
    flat = flat_view(reference)
    mats = [matrices(flat, a, dense_key_times(a))[1]
            for a in [*flat.animations, Animation(None)]]
    out = {}
    for k, (m, fm) in enumerate(zip(reference.meshes, flat.meshes, strict=True)):
        if m.skin is None or not fm.positions.size:
            continue
        w = fm.weights
        d = dequantize_weights(quantize_weights(w, 16, np.ones(len(w), bool))) - w
        p = np.c_[fm.positions, np.ones(len(w))]
        err = np.zeros(len(w))
        for s in range(0, len(w), _COARSE_VERTICES):
            part = slice(s, s + _COARSE_VERTICES)
            for mat in mats:
                x = np.einsum("tvkab,vb->tvka", mat[:, fm.joints[part]], p[part])[..., :3]
                moved = np.linalg.norm(np.einsum("vk,tvka->tva", d[part], x), axis=2)
                err[part] = np.maximum(err[part], moved.max(axis=0))
        out[k] = err <= limit
    return out


def _bounded_bits(reference: Rig, budget: float, diagonal: float, weight_error: float
                  ) -> tuple[dict[object, int], dict[object, float]]:
    """Per grid, the fewest bits whose bounded error (:func:`_position_errors` times
    :func:`grid_gains`, plus the weights') fits ``budget``, else 16; and that bound."""
    gains = grid_gains(reference, flat_view(reference))
    chosen: dict[object, int] = {}
    bounds: dict[object, float] = {}
    for bits in POSITION_BITS:
        for key, e in _position_errors(reference, position_grids(reference, bits)).items():
            error = e * gains[key] / diagonal + weight_error
            if key not in chosen and (error <= budget or bits == POSITION_BITS[-1]):
                chosen[key], bounds[key] = bits, error
    return chosen, bounds


def _grid_errors(measure: MeshErrors, reference: Rig, geometry: Geometry, diagonal: float
                 ) -> dict[object, float]:
    """Per grid, the measured error (:class:`MeshErrors`, relative) of ``reference`` stored
    with ``geometry``: the worst vertex on it, positions and weights rounded."""
    worst = measure(dequantized(reference, geometry)) / diagonal
    out: dict[object, float] = {}
    for k, m in enumerate(reference.meshes):
        key = grid_key(m, k)
        out[key] = max(out.get(key, 0.0), float(worst[k]))
    return out


def choose_geometry(reference: Rig, budget: float) -> tuple[Geometry, float]:
    """The smaller weight type, then for each grid the fewest position bits, whose error fits
    ``budget`` (relative to the rest pose's bounding-box diagonal); with the largest error
    (per grid: measured at its bits, or the bound for a grid that took no bit fewer).

    The weights take bytes when rounding them so moves no vertex by over half the budget
    (measured, :func:`_weight_error`), else shorts, coarse on the vertices they then move by
    under :data:`COARSE_SHARE` of it (:func:`coarse_weights`). Each grid starts at the fewest
    bits whose bound fits (:func:`_bounded_bits`: sure, but loose where morph targets or
    blending are), then takes a bit fewer while the error measured (:func:`_grid_errors`, at
    up to :data:`CHOOSE_TIMES` times a clip) still fits: all grids are tried together, as
    each vertex is on one grid. The file is checked after, at every time (:func:`delivery_errors`).
    """
    diagonal = _rest_diagonal(flat_view(reference)) or 1.0
    measure = MeshErrors(reference)
    light = _weight_error(measure, reference, 8) / diagonal
    coarse = {}
    if light <= budget / 2:
        weight_bits, weight_error = 8, light
    else:
        coarse = coarse_weights(reference, COARSE_SHARE * budget * diagonal)
        weight_bits, weight_error = 16, _weight_error(measure, reference, 16, coarse) / diagonal
    bits, errors = _bounded_bits(reference, budget, diagonal, weight_error)
    levels = {b: position_grids(reference, b) for b in POSITION_BITS}
    done = {key for key, b in bits.items() if b == POSITION_BITS[0]}
    while len(done) < len(bits):
        trial = {key: b - (key not in done) for key, b in bits.items()}
        measured = _grid_errors(measure, reference, Geometry(
            {key: levels[b][key] for key, b in trial.items()}, weight_bits, coarse), diagonal)
        for key in set(bits) - done:
            if measured.get(key, 0.0) <= budget:
                bits[key], errors[key] = trial[key], measured.get(key, 0.0)
            if measured.get(key, 0.0) > budget or bits[key] == POSITION_BITS[0]:
                done.add(key)
    worst = max(errors.values(), default=weight_error)
    return Geometry({key: levels[b][key] for key, b in bits.items()}, weight_bits,
                    coarse), worst
