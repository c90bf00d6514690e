"""Baked vertex caches: ``.pc2``, ``.mdd``, ``.npz`` and vertex-animation glTF.

A bake evaluates the rig's linear blend skinning at a list of times and writes every vertex of
every mesh (``rig.meshes`` concatenated in order) at every time. Positions are in glTF world
space (Y-up, metres), so a cache lines up with what ``convert`` writes; in Blender's Mesh Cache
modifier that means setting its up axis to +Y.

Memory stays bounded: frames are skinned a chunk at a time (about :data:`CHUNK_BYTES` of output)
into one reused buffer by :mod:`skin2gltf.fastskin` and streamed to a temporary file that is
renamed when complete, so a bake larger than memory still runs and a failed bake leaves nothing.

Layouts (all values float32):

``.pc2`` (Point Cache 2, Blender's Mesh Cache modifier, 3ds Max), little-endian:
    ``char[12] "POINTCACHE2\\0"``, int32 version 1, int32 point count, float32 start frame,
    float32 sample rate (frames between samples), int32 sample count; then samples x points x 3.
    pc2 counts frames, not seconds: start frame is ``times[0] * fps`` and the sample rate
    ``(times[1] - times[0]) * fps`` (1 for a bake at the cache's own fps), so the times must be
    evenly spaced. :func:`read_cache` turns frames back into seconds with the same ``fps``.
``.mdd``, big-endian:
    int32 frame count, int32 point count, frame-count float32 times in seconds, then
    frames x points x 3.
``.npz``:
    ``positions`` (frames, points, 3) float32, ``times`` (frames,) float64 seconds and, when
    baked with normals, ``normals`` (frames, points, 3) float32. Written as an uncompressed ZIP64
    archive member by member, so ``numpy.load`` reads it as usual.
``.glb`` / ``.gltf``:
    see :mod:`skin2gltf.io.gltf_morph`.
"""

from __future__ import annotations

import struct
import zipfile
from collections.abc import Callable, Iterator, MutableMapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import Skin2GltfError
from ..rig import Animation, Rig
from .atomic import write_atomic

F64 = NDArray[np.float64]

FORMATS = (".npz", ".pc2", ".mdd", ".glb", ".gltf")
DEFAULT_FPS = 30.0
#: Target size of the output of one chunk of frames (positions plus normals).
CHUNK_BYTES = 64 << 20

PC2_MAGIC = b"POINTCACHE2\0"
PC2_HEADER = struct.Struct("<12siiffi")
MDD_HEADER = struct.Struct(">ii")

#: Baked frames chunk by chunk: (first frame, positions (n, V, 3), normals (n, V, 3) or None).
Chunks = Iterator[tuple[int, np.ndarray, np.ndarray | None]]


def _check_times(times: ArrayLike, path: Path) -> F64:
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.size == 0:
        raise Skin2GltfError(f"{path}: no times to bake")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise Skin2GltfError(f"{path}: bake times must be finite and strictly increasing")
    return t


def _rig_skin(rig: Rig, normals: bool) -> tuple[F64, np.ndarray, F64, F64 | None]:
    """All meshes concatenated: positions (V, 3), joints and weights (V, K), normals (V, 3)."""
    k = max((m.joints.shape[1] for m in rig.meshes), default=1)
    pos, joi, wei, nrm = [], [], [], []
    for m in rig.meshes:
        pad = k - m.joints.shape[1]
        pos.append(m.positions)
        joi.append(np.pad(m.joints, ((0, 0), (0, pad))))
        wei.append(np.pad(m.weights, ((0, 0), (0, pad))))
        if normals:
            assert m.normals is not None  # iter_bake gives every mesh normals
            nrm.append(m.normals)
    return (
        np.concatenate(pos),
        np.concatenate(joi),
        np.concatenate(wei),
        np.concatenate(nrm) if normals else None,
    )


def vertex_count(rig: Rig) -> int:
    """Points in a cache of ``rig``: the vertices of all its meshes."""
    return sum(int(m.positions.shape[0]) for m in rig.meshes)


def default_frames_per_chunk(vertices: int, normals: bool) -> int:
    """Frames per chunk keeping one chunk's output near :data:`CHUNK_BYTES`."""
    per_frame = max(1, vertices) * 12 * (2 if normals else 1)
    return max(1, CHUNK_BYTES // per_frame)


def iter_bake(
    rig: Rig,
    animation: Animation | None,
    times: ArrayLike,
    *,
    normals: bool = False,
    frames_per_chunk: int | None = None,
    method: str = "lbs",
    cache: MutableMapping[str, Any] | None = None,
) -> Chunks:
    """Skin the rig chunk by chunk: yields ``(first_frame, positions, normals)``.

    ``positions`` and ``normals`` are (n, V, 3) float32 views of buffers reused by the next
    chunk (copy them to keep them); ``normals`` is None unless asked for. Skinning matrices are
    computed per chunk, so memory does not grow with the number of frames. ``method`` is the
    deformer (:data:`skin2gltf.deformers.METHODS`): LBS runs on the fused kernel of
    :mod:`skin2gltf.fastskin`, DQS and CoR on :mod:`skin2gltf.deformers` (``cache`` holds
    the CoR centres).
    """
    from .. import deformers, fastskin, skinning  # numba loads only when a bake runs

    method = deformers.check_method(method)  # "LBS" is lbs, on the fused kernel too

    t = np.asarray(times, dtype=np.float64).reshape(-1)
    rig = skinning.flat_view(skinning.with_normals(rig) if normals else rig)
    morphing = any(m.targets for m in rig.meshes)
    p0, joints, weights, n0 = _rig_skin(rig, normals)
    v = p0.shape[0]
    per = frames_per_chunk or default_frames_per_chunk(v, normals)
    if per < 1:
        raise Skin2GltfError(f"frames_per_chunk: {per} is less than 1")
    per = min(per, t.shape[0])
    blender = fastskin.Blender(p0, joints, weights, n0)
    pbuf = np.empty((per, v, 3), dtype=np.float32)
    nbuf = np.empty((per, v, 3), dtype=np.float32) if normals else None
    for a, chunk_t in skinning.iter_frame_chunks(t, per):
        n = chunk_t.shape[0]
        world = skinning.world_matrices(rig.skeleton, animation, chunk_t)
        mats = skinning.skinning_matrices(rig, world)
        out = pbuf[:n]
        nout = None if nbuf is None else nbuf[:n]
        if method == "lbs" and not morphing:
            blender.into(out, mats, nout)
        else:
            morph = skinning.morph_weights(rig, animation, chunk_t) if morphing else None
            done = deformers.deform(method, rig, mats, normals=normals, cache=cache,
                                    morph=morph)
            if normals:
                out[:] = np.concatenate([d[0] for d in done], axis=1)
                nout[:] = np.concatenate([d[1] for d in done], axis=1)
            else:
                out[:] = np.concatenate(done, axis=1)
        yield a, out, nout


def bake_cache(
    rig: Rig,
    animation: Animation | None,
    times: ArrayLike,
    path: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    normals: bool = False,
    frames_per_chunk: int | None = None,
    embed: bool = False,
    method: str = "lbs",
    cache: MutableMapping[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Bake ``animation`` of ``rig`` at ``times`` into the cache file ``path``.

    Parameters
    ----------
    rig : the rig, in glTF Y-up space.
    animation : the clip to play (None: the rest pose at every time).
    times : (F,) strictly increasing seconds, e.g. from :func:`skin2gltf.skinning.clip_times`.
    path : output; its extension picks the format (.npz, .pc2, .mdd, .glb, .gltf).
    fps : frames per second, for the frame numbers of the ``.pc2`` header.
    normals : also bake normals (.npz and glTF only).
    frames_per_chunk : frames skinned and written at a time (default: ~64 MB of output).
    embed : ``.gltf`` only: put the buffer in the JSON as a data URI.
    method, cache : the deformer and CoR centre store, as for :func:`iter_bake`.
    progress : called as ``progress(frames_done, frames_total)`` after each chunk is written;
        the total counts every pass over the frames (``.glb``, an embedded ``.gltf`` and a
        ``.npz`` with normals skin every frame twice).

    Returns
    -------
    The paths written. On any error nothing is written.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise Skin2GltfError(f"{path}: a cache must end in {', '.join(FORMATS)}")
    if not np.isfinite(fps) or fps <= 0:
        raise Skin2GltfError(f"--fps: {fps} is not a positive number")
    if normals and ext in (".pc2", ".mdd"):
        raise Skin2GltfError(f"{path}: --normals: {ext} holds positions only (use .npz or .glb)")
    if frames_per_chunk is not None and frames_per_chunk < 1:
        raise Skin2GltfError(f"frames_per_chunk: {frames_per_chunk} is less than 1")
    if vertex_count(rig) == 0:
        raise Skin2GltfError(f"{path}: the rig has no mesh vertices to bake")
    t = _check_times(times, path)
    from ..deformers import check_method

    check_method(method)

    if ext in (".glb", ".gltf"):
        from .gltf_morph import morph_passes

        passes = morph_passes(ext, embed)
    else:
        passes = 2 if normals and ext == ".npz" else 1
    done = 0

    def chunks(with_normals: bool = normals) -> Chunks:
        nonlocal done
        for chunk in iter_bake(rig, animation, t, normals=with_normals,
                               frames_per_chunk=frames_per_chunk, method=method, cache=cache):
            yield chunk
            done += chunk[1].shape[0]
            if progress is not None:
                progress(done, passes * t.shape[0])

    if ext in (".glb", ".gltf"):
        from .gltf_morph import write_morph_chunks

        return write_morph_chunks(rig, t, chunks, path, with_normals=normals, embed=embed)
    if embed:
        raise Skin2GltfError(f"{path}: --embed applies to .gltf output only")
    v = vertex_count(rig)
    if ext == ".pc2":
        write_atomic(path, lambda f: _fill_pc2(f, t, v, fps, chunks()))
    elif ext == ".mdd":
        write_atomic(path, lambda f: _fill_mdd(f, t, v, chunks()))
    else:
        write_atomic(path, lambda f: _fill_npz(f, t, v, normals, chunks))
    return [path]


def _write(f: BinaryIO, arr: np.ndarray) -> None:
    f.write(memoryview(np.ascontiguousarray(arr)).cast("B"))


def pc2_header(times: F64, points: int, fps: float) -> bytes:
    """The 32-byte ``.pc2`` header for evenly spaced ``times`` at ``fps``."""
    f = times.shape[0]
    rate = 1.0
    if f > 1:
        steps = np.diff(times)
        if np.ptp(steps) > 1e-6 * max(1.0, float(np.abs(times).max())):
            raise Skin2GltfError(".pc2: times must be evenly spaced (pc2 stores one sample rate)")
        rate = float((times[-1] - times[0]) / (f - 1) * fps)
    return PC2_HEADER.pack(PC2_MAGIC, 1, points, float(times[0] * fps), rate, f)


def _fill_pc2(f: BinaryIO, t: F64, v: int, fps: float, chunks: Chunks) -> None:
    f.write(pc2_header(t, v, fps))
    for _, pos, _ in chunks:
        _write(f, pos.astype("<f4", copy=False))


def _fill_mdd(f: BinaryIO, t: F64, v: int, chunks: Chunks) -> None:
    f.write(MDD_HEADER.pack(t.shape[0], v))
    _write(f, t.astype(">f4"))
    for _, pos, _ in chunks:
        pos.byteswap(inplace=True)  # the chunk buffer is ours until the next chunk
        _write(f, pos)


def _npy_member(zf: zipfile.ZipFile, name: str, dtype: str, shape: tuple[int, ...]) -> BinaryIO:
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_STORED
    member = zf.open(info, mode="w", force_zip64=True)
    header = {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(member, header)
    return member


def _fill_npz(f: BinaryIO, t: F64, v: int, normals: bool, chunks: Callable[[bool], Chunks]) -> None:
    shape = (t.shape[0], v, 3)
    with zipfile.ZipFile(f, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        with _npy_member(zf, "times.npy", "<f8", (t.shape[0],)) as m:
            _write(m, t.astype("<f8"))
        with _npy_member(zf, "positions.npy", "<f4", shape) as m:
            for _, pos, _ in chunks(False):
                _write(m, pos)
        if normals:
            # A ZIP member is written whole before the next: skin again for the normals rather
            # than spill a second cache to disk (skinning runs at memory speed, disks do not).
            with _npy_member(zf, "normals.npy", "<f4", shape) as m:
                for _, _, nrm in chunks(True):
                    _write(m, nrm)


def read_cache(
    path: str | Path, *, fps: float = DEFAULT_FPS
) -> tuple[F64, np.ndarray, np.ndarray | None]:
    """Read a cache written by :func:`bake_cache`.

    Parameters
    ----------
    path : .npz, .pc2, .mdd, .glb or .gltf.
    fps : frames per second of a ``.pc2`` (which stores frame numbers), to give seconds.

    Returns
    -------
    times (F,) float64 seconds, positions (F, V, 3) and normals (F, V, 3) or None. ``.pc2`` and
    ``.mdd`` positions are read-only memory maps (float32, little- or big-endian), so a large
    cache is not loaded whole.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise Skin2GltfError(f"{path}: not a cache (extension is not one of {', '.join(FORMATS)})")
    try:
        size = path.stat().st_size
    except OSError as e:
        raise Skin2GltfError(f"{path}: cannot read: {e.strerror or e}") from None
    if ext == ".pc2":
        with open(path, "rb") as fh:
            head = fh.read(PC2_HEADER.size)
        if len(head) < PC2_HEADER.size or head[:12] != PC2_MAGIC:
            raise Skin2GltfError(f"{path}: not a Point Cache 2 file (no POINTCACHE2 signature)")
        _, version, points, start, rate, samples = PC2_HEADER.unpack(head)
        if version != 1 or points < 0 or samples < 0:
            raise Skin2GltfError(f"{path}: unsupported pc2 header: version {version} "
                                 f"(1 expected), {points} points and {samples} samples "
                                 f"(0 or more expected)")
        _check_size(path, size, PC2_HEADER.size + samples * points * 12)
        pos = np.memmap(path, "<f4", "r", PC2_HEADER.size, (samples, points, 3))
        times = (start + rate * np.arange(samples, dtype=np.float64)) / fps
        return times, pos, None
    if ext == ".mdd":
        with open(path, "rb") as fh:
            head = fh.read(MDD_HEADER.size)
            if len(head) < MDD_HEADER.size:
                raise Skin2GltfError(f"{path}: not an MDD file (too short)")
            frames, points = MDD_HEADER.unpack(head)
            if frames < 0 or points < 0:
                raise Skin2GltfError(f"{path}: not an MDD file (negative counts)")
            _check_size(path, size, MDD_HEADER.size + frames * 4 + frames * points * 12)
            times = np.frombuffer(fh.read(frames * 4), dtype=">f4").astype(np.float64)
        offset = MDD_HEADER.size + frames * 4
        pos = np.memmap(path, ">f4", "r", offset, (frames, points, 3))
        return times, pos, None
    if ext == ".npz":
        try:
            with np.load(path) as z:
                nrm = z["normals"] if "normals" in z.files else None
                return np.asarray(z["times"], dtype=np.float64), z["positions"], nrm
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
            raise Skin2GltfError(f"{path}: not a skin2gltf .npz cache ({e})") from None
    from .gltf_morph import read_morph_gltf

    return read_morph_gltf(path)


def _check_size(path: Path, size: int, expected: int) -> None:
    if size != expected:
        raise Skin2GltfError(f"{path}: {size} bytes where its header implies {expected}")
