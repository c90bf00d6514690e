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
    grid_key,
    position_grids,
    quantize_weights,
)
from .rig import Animation, Rig
from .skinning import flat_view

#: Float64 bytes of posed vertices held at a time while measuring.
_CHUNK_BYTES = 32 * 2**20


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


def worst_distance(a: Poser, clip_a: Animation, b: Poser, clip_b: Animation, times: F64
                   ) -> tuple[float, float]:
    """The largest distance of any vertex between rig ``a`` playing ``clip_a`` and rig ``b``
    playing ``clip_b`` (posers of flat views of rigs with the same meshes, vertex for vertex)
    at ``times``, and the bounding-box diagonal of ``a``'s vertices there."""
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
    pa, pb = Poser(flat_view(reference)), Poser(flat_view(delivered))
    for ref, clip in pairs:
        times = measure_times(ref, clip, reference)
        if most is not None and times.size > most:
            times = spread_times(times, most)
        if times.size == 0:
            times = np.zeros(1)
        worst, diagonal = worst_distance(pa, ref, pb, clip, times)
        out.append(DeliveryError(ref.title, worst, diagonal, int(times.size)))
    return out


#: Times of each clip at which the geometry is judged while it is chosen (the check after is
#: at every time :func:`measure_times` gives): rounding the rest positions and weights moves a
#: vertex by a similar amount in every pose, so a few poses spread over the clip tell the bits.
CHOOSE_TIMES = 24


def _skinning_gain(flat: Rig) -> float:
    """The largest factor by which any skinning matrix's linear part (any clip, at up to
    :data:`CHOOSE_TIMES` times, and at rest) stretches a vector: a rest position off by d is
    posed off by at most that times d."""
    gain = 1.0
    for a in [*flat.animations, Animation(None)]:
        times = dense_key_times(a)
        mats = matrices(flat, a, times)[1][..., :3, :3]
        if mats.size:
            gain = max(gain, float(np.linalg.norm(mats.reshape(-1, 3, 3), ord=2, axis=(1, 2))
                                   .max()))
    return gain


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


def _weight_error(reference: Rig, bits: int) -> float:
    """The largest distance, over every clip at up to :data:`CHOOSE_TIMES` key times, that
    rounding the weights to ``bits`` bits moves a vertex: skinning is linear in the weights,
    so that is the rig posed with the rounding's differences as weights."""
    meshes = []
    for m in reference.meshes:
        if m.skin is None:
            continue
        delta = dequantize_weights(quantize_weights(m.weights, bits)) - m.weights
        if np.any(delta):  # weights the type holds exactly move nothing
            meshes.append(replace(m, weights=delta, targets=[
                {"POSITION": np.zeros_like(m.positions)} for _ in m.targets]))
    if not meshes:
        return 0.0
    poser, worst = Poser(flat_view(replace(reference, meshes=meshes))), 0.0
    for a in [*reference.animations, Animation(None)]:
        for x in poser.positions(a, dense_key_times(a)):
            if x.size:
                worst = max(worst, float(np.linalg.norm(x, axis=2).max()))
    return worst


def choose_geometry(reference: Rig, budget: float) -> tuple[Geometry, float]:
    """The smaller weight type, then for each grid the fewest position bits, whose error fits
    ``budget`` (relative to the rest pose's bounding-box diagonal); with the largest error (a
    grid's and the weights', added). The position error is bounded (:func:`_position_errors`
    times :func:`_skinning_gain`), the weights' measured (:func:`_weight_error`); the file is
    checked after, at every time (:func:`delivery_errors`). A grid that nothing fits gets 16
    bits, the weights 16 where 8 take over half the budget."""
    flat = flat_view(reference)
    diagonal = _rest_diagonal(flat) or 1.0
    gain = _skinning_gain(flat)
    light = _weight_error(reference, 8) / diagonal
    weight_bits, weight_error = (8, light) if light <= budget / 2 else (
        16, _weight_error(reference, 16) / diagonal)
    chosen: dict[object, tuple[PositionGrid, float]] = {}
    for bits in POSITION_BITS:
        grids = position_grids(reference, bits)
        for key, e in _position_errors(reference, grids).items():
            error = e * gain / diagonal + weight_error
            if key not in chosen and (error <= budget or bits == POSITION_BITS[-1]):
                chosen[key] = (grids[key], error)
    worst = max((e for _, e in chosen.values()), default=weight_error)
    return Geometry({key: g for key, (g, _) in chosen.items()}, weight_bits), worst
