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

from .dtypes import F64
from .evaluate import matrices
from .keyerror import Poser, error_times, key_times, measure_count, spread_times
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

#: Float64 bytes of posed vertices held at a time while measuring.
_CHUNK_BYTES = 32 * 2**20
#: Vertex poses (vertices x times of one clip) from which a measurement takes the compiled
#: kernel (:mod:`skin2gltf.fastcheck`), which pays for numba's import (about half a second).
COMPILED_POSES = 1_000_000
#: Times posed at once by the compiled kernel (their matrices are all it holds).
_KERNEL_TIMES = 256


# --- measuring ------------------------------------------------------------------------------------


def measure_times(reference: Animation, clip: Animation, rig: Rig) -> F64:
    """The times a delivered clip is measured at: every key time of either clip and the
    midpoints (:func:`skin2gltf.keyerror.error_times`), spread down to what
    :func:`skin2gltf.keyerror.measure_count` allows for the rig's size."""
    grid = error_times(reference, clip)
    count = measure_count(rig)
    return grid if grid.size <= count else spread_times(grid, count)


def _chunks(times: F64, vertices: int) -> list[F64]:
    step = max(1, _CHUNK_BYTES // max(1, 48 * vertices))
    return [times[a:a + step] for a in range(0, times.size, step)]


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


def worst_distance(a: Poser, clip_a: Animation, b: Poser, clip_b: Animation, times: F64
                   ) -> tuple[float, float]:
    """The largest distance of any vertex between rig ``a`` playing ``clip_a`` and rig ``b``
    playing ``clip_b`` (posers of flat views of rigs with the same meshes, vertex for vertex)
    at ``times``, and the bounding-box diagonal of ``a``'s vertices there, posed with numpy
    (:func:`_kernel_distance` is the same by the compiled kernel)."""
    vertices = sum(m.positions.shape[0] for m in a.rig.meshes)
    worst, lo, hi = 0.0, np.full(3, np.inf), np.full(3, -np.inf)
    for t in _chunks(np.asarray(times, np.float64), vertices):
        for xa, xb in zip(a.positions(clip_a, t), b.positions(clip_b, t), strict=True):
            if not xa.size:
                continue
            worst = max(worst, float(np.sqrt(np.einsum("fvi,fvi->fv", xa - xb, xa - xb).max())))
            flat = xa.reshape(-1, 3)
            lo, hi = np.minimum(lo, flat.min(axis=0)), np.maximum(hi, flat.max(axis=0))
    diagonal = float(np.linalg.norm(hi - lo)) if np.all(hi >= lo) else 0.0
    return worst, diagonal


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
    pa, pb = (None, None) if kernel is not None else (Poser(fa), Poser(fb))
    for (ref, clip), times in zip(pairs, grids, strict=True):
        worst, diagonal = (_kernel_distance(kernel, fa, ref, fb, clip, times) if pa is None
                           else worst_distance(pa, ref, pb, clip, times))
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
    p = Poser(flat).positions(Animation(None), np.zeros(1))
    pts = np.concatenate([x.reshape(-1, 3) for x in p]) if p else np.zeros((0, 3))
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if pts.size else 0.0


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
    key times of each and at rest. The skinning matrices and morph weights, the same for both,
    are computed once; the vertices by the compiled kernel for large work
    (:data:`COMPILED_POSES`), else posed with numpy."""

    def __init__(self, reference: Rig) -> None:
        self.flat = flat_view(reference)
        clips = [*reference.animations, Animation(None)]
        self.times = [(a, dense_key_times(a)) for a in clips]
        vertices = sum(m.positions.shape[0] for m in reference.meshes)
        poses = vertices * sum(t.size for _, t in self.times)
        self.kernel = _compiled(poses)
        self.poses = [(matrices(self.flat, a, t)[1], morph_weights(self.flat, a, t))
                      for a, t in self.times] if self.kernel is not None else None
        self.poser = Poser(self.flat) if self.kernel is None else None
        #: Posed with numpy: the reference's vertices, kept while they take under
        #: :data:`_CHUNK_BYTES` x 4 (each call then poses the candidate only).
        self.posed = [self.poser.positions(a, t) for a, t in self.times] if (
            self.poser is not None and 24 * poses <= 4 * _CHUNK_BYTES) else None

    def __call__(self, candidate: Rig) -> F64:
        fb = flat_view(candidate)
        worst = np.zeros(len(self.flat.meshes))
        if self.kernel is not None:
            for mats, morph in self.poses:
                got = [self.kernel.worst_and_box(xa, mats, morph[k], xb, mats, morph[k])[0]
                       for k, (xa, xb) in enumerate(zip(self.flat.meshes, fb.meshes,
                                                        strict=True))]
                worst = np.maximum(worst, got)
            return worst
        pb = Poser(fb)
        for i, (a, t) in enumerate(self.times):
            ref = self.posed[i] if self.posed is not None else self.poser.positions(a, t)
            got = [float(np.sqrt(np.einsum("fvi,fvi->fv", xa - xb, xa - xb).max()))
                   if xa.size else 0.0 for xa, xb in zip(ref, pb.positions(a, t), strict=True)]
            worst = np.maximum(worst, got)
        return worst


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
