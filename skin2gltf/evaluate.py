"""The one frame loop: posed vertices (and normals) of a rig at many times, a chunk at a time.

Every command that poses a rig over time asks the same question: "where is every vertex of
this rig at these times, with this deformer?" :func:`evaluate` answers it once, a chunk of
frames at a time so that memory stays bounded; bake (:func:`bake_chunks`, the float32 form the
cache writers take), quality, preview and :func:`pose` consume its chunks. Which times to ask
for is the time rule's business (:mod:`skin2gltf.playback`), how a mesh is skinned the
deformer's (:class:`skin2gltf.deformers.Deformer`), and writing the chunks the writers'
(:mod:`skin2gltf.io.caches`, :mod:`skin2gltf.io.gltf_morph`).

Each chunk is evaluated as glTF plays a rig: the clip's channels sampled at the chunk's times,
forward kinematics, skinning matrices of the flat view's palette
(:func:`skin2gltf.skinning.flat_view`: every skin and every rigid mesh), then per mesh its
morph targets and the deformer. Pure numpy, no I/O; float64 (the bake's output float32).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .deformers import DEFORMERS, Deformer, check_method
from .dtypes import F64
from .errors import Skin2GltfError
from .rig import Animation, Rig
from .skinning import flat_view, morph_weights, skinning_matrices, with_normals, world_matrices

#: Target size of the output of one chunk of baked frames (positions plus normals).
CHUNK_BYTES = 64 << 20

#: Baked frames chunk by chunk: (first frame, positions (n, V, 3), normals (n, V, 3) or None).
Chunks = Iterator[tuple[int, np.ndarray, np.ndarray | None]]


@dataclass
class Frames:
    """One chunk of evaluated frames.

    Attributes
    ----------
    start : index of the chunk's first frame among all the times asked for.
    times : (n,) seconds.
    world : (n, N, 4, 4) ``world_from_joint`` of every node.
    skin : (n, J, 4, 4) skinning matrices of the flat view's palette.
    positions : per mesh, (n, V, 3) float64 world positions; None when not asked for.
    normals : per mesh, (n, V, 3) unit normals (None for a mesh without normals); None when
        not asked for.
    """

    start: int
    times: F64
    world: F64
    skin: F64
    positions: list[F64] | None
    normals: list[F64 | None] | None


def as_deformer(deformer: Deformer | str) -> Deformer:
    """``deformer`` itself, or the :class:`~skin2gltf.deformers.Deformer` of a method name."""
    return deformer if isinstance(deformer, Deformer) else Deformer(deformer)


def iter_frame_chunks(times: F64, frames_per_chunk: int) -> Iterator[tuple[int, F64]]:
    """Split ``times`` into consecutive chunks: yields ``(start_index, chunk_times)``."""
    for a in range(0, times.shape[0], frames_per_chunk):
        yield a, times[a : a + frames_per_chunk]


def matrices(flat: Rig, animation: Animation | None, times: ArrayLike) -> tuple[F64, F64]:
    """World frames (F, N, 4, 4) of every node and skinning matrices (F, J, 4, 4) of the flat
    view ``flat`` at ``times`` (F,)."""
    world = world_matrices(flat.skeleton, animation, times)
    return world, skinning_matrices(flat, world)


def evaluate(
    rig: Rig,
    animation: Animation | None,
    times: ArrayLike,
    deformer: Deformer | str = "lbs",
    *,
    normals: bool = False,
    frames_per_chunk: int | None = None,
    positions: bool = True,
) -> Iterator[Frames]:
    """Evaluate ``rig`` playing ``animation`` at ``times`` (F,), chunk by chunk.

    Parameters
    ----------
    rig : the rig (any number of skins and rigid meshes; its flat view is evaluated, whose
        meshes are ``rig.meshes`` in order).
    animation : the clip (None: the rest pose at every time).
    times : (F,) seconds, e.g. from :func:`skin2gltf.playback.clip_times`.
    deformer : a :class:`~skin2gltf.deformers.Deformer` or a method name.
    normals : also skin unit normals (a mesh without its own gets area-weighted ones).
    frames_per_chunk : frames evaluated at once (default: all of them in one chunk).
    positions : False: only the times and matrices of each chunk, for a caller that skins
        with a kernel of its own (the bake's fused LBS).

    Yields
    ------
    :class:`Frames`, in order, covering every time once.
    """
    d = as_deformer(deformer)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    flat = flat_view(with_normals(rig) if normals else rig)
    per = frames_per_chunk or max(1, t.shape[0])
    if per < 1:
        raise Skin2GltfError(f"frames_per_chunk: {per} is less than 1")
    for a, chunk in iter_frame_chunks(t, per):
        world, skin = matrices(flat, animation, chunk)
        pos = nrm = None
        if positions:
            done = d.deform(flat, skin, normals=normals,
                            morph=morph_weights(flat, animation, chunk))
            pos = [x[0] for x in done] if normals else done
            nrm = [x[1] for x in done] if normals else None
        yield Frames(a, chunk, world, skin, pos, nrm)


def pose(
    rig: Rig, animation: Animation | None, t: ArrayLike, deformer: Deformer | str = "lbs"
) -> list[F64]:
    """Positions of every mesh at times ``t`` (F,): a list of (F, V, 3), world space.

    :func:`evaluate` in one chunk: morph targets, then every skin by ``deformer``; rigid
    meshes move with their node.
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    for frames in evaluate(rig, animation, t, deformer):
        assert frames.positions is not None
        return frames.positions
    return [np.zeros((0, m.positions.shape[0], 3)) for m in rig.meshes]


def default_frames_per_chunk(vertices: int, normals: bool) -> int:
    """Frames per chunk keeping one baked chunk's output near :data:`CHUNK_BYTES`."""
    per_frame = max(1, vertices) * 12 * (2 if normals else 1)
    return max(1, CHUNK_BYTES // per_frame)


def _joined_skin(flat: Rig, normals: bool) -> tuple[F64, np.ndarray, F64, F64 | None]:
    """All meshes concatenated: positions (V, 3), joints and weights (V, K), normals (V, 3)."""
    k = max((m.joints.shape[1] for m in flat.meshes), default=1)
    pos, joi, wei, nrm = [], [], [], []
    for m in flat.meshes:
        pad = k - m.joints.shape[1]
        pos.append(m.positions)
        joi.append(np.pad(m.joints, ((0, 0), (0, pad))))
        wei.append(np.pad(m.weights, ((0, 0), (0, pad))))
        if normals:
            assert m.normals is not None  # bake_chunks gives every mesh normals
            nrm.append(m.normals)
    return (np.concatenate(pos), np.concatenate(joi), np.concatenate(wei),
            np.concatenate(nrm) if normals else None)


def _fused_blender(flat: Rig, d: Deformer, normals: bool):
    """The fused kernel of ``d``'s method for the flat view's meshes, concatenated: LBS's
    (:mod:`skin2gltf.fastskin`) or DQS's and CoR's (:mod:`skin2gltf.fastrigid`, with the CoR
    centres of each mesh from its store, as the numpy deformer takes them)."""
    from . import fastrigid, fastskin  # numba loads only when a bake runs

    skin = _joined_skin(flat, normals)
    if d.method == "lbs":
        return fastskin.Blender(*skin)
    centres = (fastrigid.centres_of(flat.meshes, d.sigma, d.cache) if d.row.needs_centres
               else None)
    return fastrigid.RigidBlender(d.method, *skin, centres=centres)


def bake_chunks(rig: Rig, animation: Animation | None, times: ArrayLike,
                deformer: Deformer | str = "lbs", *, normals: bool = False,
                frames_per_chunk: int | None = None) -> Chunks:
    """:func:`evaluate` as the cache writers take it: yields ``(first_frame, positions,
    normals)``, every mesh's vertices concatenated in order.

    ``positions`` and ``normals`` are (n, V, 3) float32 views of buffers reused by the next
    chunk (copy them to keep them); ``normals`` is None unless asked for. A chunk holds about
    :data:`CHUNK_BYTES` unless ``frames_per_chunk`` says otherwise. LBS of a rig without morph
    targets runs on the fused float32 kernel of :mod:`skin2gltf.fastskin`, DQS and CoR on that of
    :mod:`skin2gltf.fastrigid`; a rig with morph targets gets the deformer's float64 result,
    rounded.
    """
    d = as_deformer(deformer)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    flat = flat_view(with_normals(rig) if normals else rig)
    fused = (DEFORMERS[check_method(d.method)].fused
             and not any(m.targets for m in flat.meshes))
    v = sum(int(m.positions.shape[0]) for m in flat.meshes)
    per = frames_per_chunk or default_frames_per_chunk(v, normals)
    if per < 1:
        raise Skin2GltfError(f"frames_per_chunk: {per} is less than 1")
    per = min(per, t.shape[0])
    blender = _fused_blender(flat, d, normals) if fused else None
    pbuf = np.empty((per, v, 3), dtype=np.float32)
    nbuf = np.empty((per, v, 3), dtype=np.float32) if normals else None
    for frames in evaluate(flat, animation, t, d, normals=normals, frames_per_chunk=max(per, 1),
                           positions=not fused):
        n = frames.times.shape[0]
        out = pbuf[:n]
        nout = None if nbuf is None else nbuf[:n]
        if blender is not None:
            blender.into(out, frames.skin, nout)
        else:
            assert frames.positions is not None
            out[:] = np.concatenate(frames.positions, axis=1)
            if nout is not None:
                assert frames.normals is not None
                nout[:] = np.concatenate(frames.normals, axis=1)
        yield frames.start, out, nout
