"""Geometry as small integers: the position grids, weights that sum to exactly 1, and the rig as
a viewer sees it once stored so (``KHR_mesh_quantization``; used by ``convert --compress``).

Pure numpy on the model; no I/O, no evaluation (the compressed glTF writer,
:mod:`skin2gltf.io.gltf_compress`, takes its integers from here; :mod:`skin2gltf.compress`
chooses the bits and measures).

* Skinned positions share one uniform grid (:class:`PositionGrid`): ``p = offset + scale * q``
  with ``q`` unsigned integers of ``bits`` bits, the same ``scale`` on every axis (a skinning
  matrix then turns the rounding as it turns the mesh, and normals stay as they were). The
  writer folds the grid into the inverse bind matrices (``IBM' = IBM @ D``, as gltfpack does):
  glTF ignores a skinned mesh node's transform, so the node cannot carry it. Each rigid glTF
  mesh has a grid of its own.
* Weights are normalized unsigned bytes or shorts whose integers sum to exactly 255 or 65535 a
  vertex (:func:`quantize_weights`): the rounding's remainder goes on the largest weight.
* Morph position deltas are whole steps of the position grid (signed shorts).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from .dtypes import F64
from .rig import Channel, Mesh, Rig, mesh_key
from .skinning import sample_channel

#: Position bits tried, fewest first (stored as unsigned shorts whatever the bits).
POSITION_BITS = tuple(range(10, 17))


@dataclass(frozen=True)
class PositionGrid:
    """Skinned positions as ``offset + scale * q``, q in 0 .. 2**bits - 1 (see the module)."""

    offset: F64
    scale: float
    bits: int

    def quantize(self, positions: F64) -> NDArray[np.uint16]:
        """(V, 3) positions to (V, 3) uint16 grid steps (nearest, clipped to the grid)."""
        q = np.rint((np.asarray(positions, np.float64) - self.offset) / self.scale)
        return np.clip(q, 0, 2**self.bits - 1).astype(np.uint16)

    def dequantize(self, q: NDArray) -> F64:
        """Grid steps back to positions, in float64."""
        return self.offset + self.scale * np.asarray(q, np.float64)

    def deltas(self, deltas: F64) -> NDArray[np.int16] | None:
        """(V, 3) morph deltas as whole int16 steps of the grid, or None if one does not fit."""
        d = np.rint(np.asarray(deltas, np.float64) / self.scale)
        if d.size and np.abs(d).max() > 32767:
            return None
        return d.astype(np.int16)

    def matrix(self) -> F64:
        """The 4x4 ``D`` with ``D @ [q; 1] = [offset + scale q; 1]``."""
        d = np.eye(4) * self.scale
        d[:3, 3], d[3, 3] = self.offset, 1.0
        return d


def _grid(points: list[F64], bits: int) -> PositionGrid | None:
    if not points:
        return None
    allp = np.concatenate(points)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    extent = float((hi - lo).max())
    scale = extent / (2**bits - 1) if extent > 0 else 1.0
    return PositionGrid(lo, scale, bits)


#: The key of the one grid every skinned mesh shares (see :func:`position_grids`).
SKINNED = "skinned"


def grid_key(mesh: Mesh, index: int) -> object:
    """Which grid mesh part ``index`` of a rig is on: :data:`SKINNED`, or for a rigid part its
    glTF mesh (``("group", g)``, or ``("part", index)`` for a part of its own)."""
    if mesh.skin is not None:
        return SKINNED
    return mesh_key(mesh, index)


def foldable(rig: Rig, node: int) -> bool:
    """Whether a grid can go into the transform of ``node`` itself: it has no children and
    no clip moves it (its morph weights may be animated)."""
    moved = any(c.node == node and c.path != "weights" for a in rig.animations
                for c in a.channels)
    return not moved and not bool(np.any(rig.skeleton.parents == node))


def position_grids(rig: Rig, bits: int) -> dict[object, PositionGrid]:
    """Grids of ``bits`` bits: one over every skinned mesh's rest positions (the writer folds
    it into the inverse bind matrices), one per rigid glTF mesh (the writer puts it on a node
    of its own below the mesh's node, or, for a mesh with morph targets, whose node is the
    target of their weights' channel, into that node's transform: :func:`foldable`). A rigid
    mesh with morph targets on a node that is not foldable keeps float positions."""
    points: dict[object, list[F64]] = {}
    refused = set()
    for k, m in enumerate(rig.meshes):
        key = grid_key(m, k)
        if m.skin is None and m.targets and not foldable(rig, m.node):
            refused.add(key)
        if m.positions.size:
            points.setdefault(key, []).append(m.positions)
    grids = {key: _grid(p, bits) for key, p in points.items() if key not in refused}
    return {key: g for key, g in grids.items() if g is not None}


#: The step of a coarse 16-bit weight (:func:`quantize_weights`): a whole high byte.
COARSE_STEP = 256


def quantize_weights(weights: F64, bits: int, coarse: NDArray[np.bool_] | None = None
                     ) -> NDArray:
    """(V, K) weights (rows summing to 1) as normalized integers of ``bits`` (8 or 16) bits
    whose rows sum to exactly the type's largest value: rounded, and the remainder put on each
    row's largest weight. Returns uint8 or uint16 (V, K).

    ``coarse`` (V,) marks rows whose 16-bit weights are rounded to whole multiples of
    :data:`COARSE_STEP` instead (the largest then ends in 255, the others in 0): about 8 bits'
    precision, and low bytes the codec stores in next to nothing, for vertices whose joints
    move alike enough (:func:`skin2gltf.compress.coarse_weights` measures which)."""
    top = 2**bits - 1
    w = np.asarray(weights, np.float64)
    q = np.rint(w * top).astype(np.int64)
    if coarse is not None and bits == 16 and np.any(coarse):
        q[coarse] = np.rint(w[coarse] * (top / COARSE_STEP)).astype(np.int64) * COARSE_STEP
    if w.shape[1]:
        rows = np.arange(w.shape[0])
        big = np.argmax(w, axis=1)
        q[rows, big] += top - q.sum(axis=1)
        q[rows, big] = np.clip(q[rows, big], 0, top)
    return q.astype(np.uint8 if bits == 8 else np.uint16)


def dequantize_weights(q: NDArray) -> F64:
    """Normalized unsigned integers back to weights: ``c / max`` as glTF decodes them."""
    return np.asarray(q, np.float64) / float(np.iinfo(q.dtype).max)


@dataclass(frozen=True)
class Geometry:
    """How the geometry is stored: the position grids (:func:`position_grids`; a mesh whose
    key has none keeps float positions) and the weights' bits."""

    grids: dict[object, PositionGrid]
    weight_bits: int
    #: Per skinned mesh part index, the vertices whose 16-bit weights are coarse
    #: (:func:`quantize_weights`).
    coarse: dict[int, NDArray[np.bool_]] = field(default_factory=dict)

    def grid(self, mesh: Mesh, index: int) -> PositionGrid | None:
        """The grid of mesh part ``index``, or None."""
        return self.grids.get(grid_key(mesh, index))

    def weights(self, weights: F64, index: int) -> NDArray:
        """The weights of mesh part ``index`` as stored (:func:`quantize_weights`)."""
        return quantize_weights(weights, self.weight_bits, self.coarse.get(index))


def dequantized(rig: Rig, geometry: Geometry) -> Rig:
    """``rig`` as a viewer sees it once stored with ``geometry``: positions on their grid,
    morph position deltas in whole steps, weights rounded (the inverse bind matrices
    unchanged: ``IBM @ D @ q`` is ``IBM @ (offset + scale q)``). Normals and the other
    attributes are as they are (they do not move a vertex)."""
    meshes = [_dequantized_mesh(m, k, geometry) for k, m in enumerate(rig.meshes)]
    return replace(rig, meshes=meshes)


def _dequantized_mesh(m: Mesh, k: int, geometry: Geometry) -> Mesh:
    g = geometry.grid(m, k)
    positions = g.dequantize(g.quantize(m.positions)) if g is not None else m.positions
    targets = []
    for tg in m.targets:
        tg = dict(tg)
        d = g.deltas(tg["POSITION"]) if g is not None else None
        if d is not None:
            tg["POSITION"] = d * g.scale
        targets.append(tg)
    weights = m.weights
    if m.skin is not None:
        weights = dequantize_weights(geometry.weights(m.weights, k))
    return replace(m, positions=positions, weights=weights, targets=targets)


# --- key times shared between channels -----------------------------------------------------------

#: What a sampler input costs in a compressed file, in bytes (estimates tuned on the samples'
#: compressed files, only used to choose): its accessor's JSON, and a key time compressed.
INPUT_JSON_BYTES = 140.0
TIME_BYTES = 3.3
#: A key's value compressed, by path (weights: per morph target).
KEY_BYTES = {"rotation": 4.0, "translation": 5.0, "scale": 5.0, "weights": 1.5}
#: The most sets of key times of one clip that are tried in pairs (:func:`_time_groups`).
MAX_TIME_SETS = 128


def _key_cost(channel: Channel) -> float:
    per = KEY_BYTES[channel.path]
    return per * channel.values.shape[-1] if channel.path == "weights" else per


def _cost(times: F64, per: float, elsewhere: set[bytes]) -> float:
    """Bytes of a sampler input of float32 ``times`` and its channels' keys (``per`` bytes a
    key); an input with the times of one in another clip is that one (the writer shares it)."""
    shared = times.astype("<f4").tobytes() in elsewhere
    return times.size * per + (0.0 if shared else INPUT_JSON_BYTES + times.size * TIME_BYTES)


def _time_groups(channels: list[Channel], elsewhere: set[bytes]) -> list[F64]:
    """Each channel's key times (float32) after merging, greedily, the two sets of times whose
    union saves the most bytes (:func:`_cost`) while one does; ``elsewhere``: the sets of
    times of the other clips. CUBICSPLINE channels keep their own, as do those two of whose
    keys round to one float32 time; a clip with over
    :data:`MAX_TIME_SETS` sets of times keeps them all (the pairs grow as their square)."""
    sets: dict[bytes, list] = {}
    for c in channels:
        t32 = c.times.astype("<f4")
        entry = sets.setdefault(t32.tobytes(), [t32.astype(np.float64), 0.0, []])
        entry[1] += _key_cost(c)
        entry[2].append(c)
    groups = {k: tuple(e) for k, e in enumerate(sets.values())
              if not any(c.interpolation == "CUBICSPLINE" for c in e[2])
              and np.unique(e[0]).size == e[0].size}  # no two keys on one float32 time
    if len(groups) > MAX_TIME_SETS:
        groups = {}

    def merged(a: int, b: int) -> tuple[float, F64]:
        (ta, pa, _), (tb, pb, _) = groups[a], groups[b]
        t = np.union1d(ta, tb)
        return _cost(ta, pa, elsewhere) + _cost(tb, pb, elsewhere) - _cost(
            t, pa + pb, elsewhere), t

    pairs = {(a, b): merged(a, b) for a in groups for b in groups if a < b}
    while pairs:
        (a, b), (saved, t) = max(pairs.items(), key=lambda item: item[1][0])
        if saved <= 0:
            break
        new = max(groups) + 1
        groups[new] = (t, groups[a][1] + groups[b][1], groups[a][2] + groups[b][2])
        del groups[a], groups[b]
        pairs = {k: v for k, v in pairs.items() if a not in k and b not in k}
        pairs.update({(k, new): merged(k, new) for k in groups if k != new})
    times = {id(c): g[0] for g in groups.values() for c in g[2]}
    return [times.get(id(c), c.times.astype("<f4").astype(np.float64)) for c in channels]


def _on_times(channel: Channel, t32: F64) -> Channel:
    """``channel`` keyed at the float32 times ``t32`` (a superset of its own in float32): its
    own keys as they are, the others its value there (:func:`skin2gltf.skinning.sample_channel`:
    slerp for rotations, as viewers play them; the previous key for STEP)."""
    own = np.isin(t32, channel.times.astype("<f4").astype(np.float64))
    if own.all():
        return channel
    times = np.array(t32)
    times[own] = channel.times
    values = np.empty((t32.size, *channel.values.shape[1:]))
    values[own] = channel.values
    values[~own] = sample_channel(channel, t32[~own])
    return replace(channel, times=times, values=values)


def shared_key_times(rig: Rig) -> Rig:
    """``rig`` with the channels of each clip put on shared key times where that makes the
    compressed file smaller (:func:`_time_groups`): a sampler input's accessor costs more JSON
    than a few keys do. A viewer plays each clip as before: a key added on a channel is its
    value at that time."""
    sets = [{c.times.astype("<f4").tobytes() for c in a.channels} for a in rig.animations]
    clips = []
    for i, a in enumerate(rig.animations):
        elsewhere = set().union(*(t for k, t in enumerate(sets) if k != i))
        groups = _time_groups(a.channels, elsewhere)
        clips.append(replace(a, channels=[_on_times(c, t) for c, t in
                                          zip(a.channels, groups, strict=True)]))
    return replace(rig, animations=clips)
