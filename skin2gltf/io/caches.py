"""Baked vertex caches: ``.pc2``, ``.mdd``, ``.npz`` and vertex-animation glTF.

A cache holds every vertex of every mesh (``rig.meshes`` concatenated in order) at every baked
time. Positions are in glTF world space (Y-up, metres), so a cache lines up with what
``convert`` writes; in Blender's Mesh Cache modifier that means setting its up axis to +Y.

This module only writes frames it is given and reads caches back; the frames come from
:func:`skin2gltf.evaluate.bake_chunks` (:func:`skin2gltf.bake.bake_cache` joins the two through
the table :data:`skin2gltf.io.formats.CACHE_WRITERS`).
Memory stays bounded: the frames arrive a chunk at a time and are streamed to a temporary file
that is renamed when complete, so a bake larger than memory still runs and a failed bake leaves
nothing.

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

import io
import struct
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from ..dtypes import F64
from ..errors import Skin2GltfError
from ..playback import check_bake_times
from ..rig import Rig
from .atomic import write_atomic
from .gltf_morph import Chunk, morph_bytes, morph_passes, read_morph_gltf, write_morph_chunks

FORMATS = (".npz", ".pc2", ".mdd", ".glb", ".gltf")
DEFAULT_FPS = 30.0

PC2_MAGIC = b"POINTCACHE2\0"
PC2_HEADER = struct.Struct("<12siiffi")
MDD_HEADER = struct.Struct(">ii")

#: Baked frames chunk by chunk (see :data:`skin2gltf.io.gltf_morph.Chunk`).
Chunks = Iterator[Chunk]


def vertex_count(rig: Rig) -> int:
    """Points in a cache of ``rig``: the vertices of all its meshes."""
    return sum(int(m.positions.shape[0]) for m in rig.meshes)


def check_cache(path: Path, rig: Rig, times: ArrayLike, *, fps: float = DEFAULT_FPS,
                normals: bool = False) -> F64:
    """The times (F,) of a cache of ``rig`` at ``path`` when it can be written; raises a
    ``Skin2GltfError`` for a name, an fps, normals or times the format cannot hold."""
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise Skin2GltfError(f"{path}: a cache must end in {', '.join(FORMATS)}")
    if not np.isfinite(fps) or fps <= 0:
        raise Skin2GltfError(f"{fps} is not a positive number", option="fps")
    if normals and ext in (".pc2", ".mdd"):
        raise Skin2GltfError(f"{ext} holds positions only (use .npz or .glb)", option="normals",
                             where=str(path))
    if vertex_count(rig) == 0:
        raise Skin2GltfError(f"{path}: the rig has no mesh vertices to bake")
    return check_bake_times(times, path)


def cache_passes(path: Path, *, normals: bool = False, embed: bool = False) -> int:
    """How often a cache writer reads the chunks for ``path``: twice for a ``.glb``, an
    embedded ``.gltf`` and a ``.npz`` with normals, else once."""
    ext = path.suffix.lower()
    if ext in (".glb", ".gltf"):
        return morph_passes(ext, embed)
    return 2 if normals and ext == ".npz" else 1


def write_pc2(rig: Rig, times: F64, chunks: Callable[[bool], Chunks], path: Path, *,
              fps: float = DEFAULT_FPS) -> list[Path]:
    """Write baked frames as ``.pc2`` (layout above).

    ``times`` are the checked times of :func:`check_cache`; ``chunks(with_normals)`` returns a
    fresh iterator of ``(first_frame, positions, normals)`` (float32 (n, V, 3), normals None
    unless asked for) covering every frame once, e.g. from
    :func:`skin2gltf.evaluate.bake_chunks`; it is called :func:`cache_passes` times. Nothing is
    written on an error. The cache writers (``write_*``) are the rows of
    :data:`skin2gltf.io.formats.CACHE_WRITERS`.
    """
    v = vertex_count(rig)
    write_atomic(path, lambda f: _fill_pc2(f, times, v, fps, chunks(False)))
    return [path]


def write_mdd(rig: Rig, times: F64, chunks: Callable[[bool], Chunks], path: Path) -> list[Path]:
    """Write baked frames as ``.mdd`` (layout above; arguments as for :func:`write_pc2`)."""
    v = vertex_count(rig)
    write_atomic(path, lambda f: _fill_mdd(f, times, v, chunks(False)))
    return [path]


def write_npz(rig: Rig, times: F64, chunks: Callable[[bool], Chunks], path: Path, *,
              normals: bool = False) -> list[Path]:
    """Write baked frames (and normals) as ``.npz`` (layout above; as for :func:`write_pc2`)."""
    v = vertex_count(rig)
    write_atomic(path, lambda f: _fill_npz(f, times, v, normals, chunks))
    return [path]


def write_morph(rig: Rig, times: F64, chunks: Callable[[bool], Chunks], path: Path, *,
                normals: bool = False, embed: bool = False) -> list[Path]:
    """Write baked frames as vertex-animation glTF (:mod:`skin2gltf.io.gltf_morph`)."""
    return write_morph_chunks(rig, times, lambda: chunks(normals), path, with_normals=normals,
                              embed=embed)


def cache_bytes(path: Path, rig: Rig, times: F64, *, normals: bool = False,
                embed: bool = False) -> tuple[int, bool]:
    """How many bytes the cache writer for ``path`` will write for ``rig`` at ``times`` (the
    checked times of :func:`check_cache`), and whether that count is exact: it is for
    ``.pc2``, ``.mdd`` and ``.npz``; for a glTF the JSON's min/max values are only known once
    the frames are baked, so its count is within a few bytes a frame."""
    ext = path.suffix.lower()
    f, v = int(times.shape[0]), vertex_count(rig)
    if ext == ".pc2":
        return PC2_HEADER.size + 12 * f * v, True
    if ext == ".mdd":
        return MDD_HEADER.size + 4 * f + 12 * f * v, True
    if ext == ".npz":
        return _stored_zip_bytes(_npz_members(f, v, normals)), True
    return morph_bytes(rig, times, path, with_normals=normals, embed=embed), False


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


def _npy_header(dtype: str, shape: tuple[int, ...]) -> bytes:
    """The ``.npy`` header (format 1.0) of an array of ``dtype`` and ``shape``."""
    buf = io.BytesIO()
    header = {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue()


def _npy_member(zf: zipfile.ZipFile, name: str, dtype: str, shape: tuple[int, ...]) -> BinaryIO:
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_STORED
    member = zf.open(info, mode="w", force_zip64=True)
    member.write(_npy_header(dtype, shape))
    return member


def _npz_members(frames: int, points: int, normals: bool) -> list[tuple[str, int]]:
    """The members of a baked ``.npz`` (name, bytes), in the order :func:`_fill_npz` writes."""
    shape = (frames, points, 3)
    members = [("times.npy", len(_npy_header("<f8", (frames,))) + 8 * frames),
               ("positions.npy", len(_npy_header("<f4", shape)) + 12 * frames * points)]
    if normals:
        members.append(("normals.npy", len(_npy_header("<f4", shape)) + 12 * frames * points))
    return members


def _stored_zip_bytes(members: list[tuple[str, int]]) -> int:
    """Bytes of a ZIP archive that :mod:`zipfile` writes, to a seekable file, holding
    ``members`` (name, bytes) uncompressed, each opened with ``force_zip64`` as
    :func:`_npy_member` does. It follows zipfile's own rules (and limits, read from the module):
    a local header with a ZIP64 extra field of 20 bytes; in the central directory, a ZIP64
    field of 8 bytes a value (sizes, offset) past ``ZIP64_LIMIT``; ZIP64 end records when the
    directory's offset or size is past it."""
    limit = zipfile.ZIP64_LIMIT
    offset = central = 0
    for name, size in members:
        big = (2 if size > limit else 0) + (1 if offset > limit else 0)
        central += 46 + len(name) + (4 + 8 * big if big else 0)
        offset += 30 + len(name) + 20 + size
    zip64 = (len(members) > zipfile.ZIP_FILECOUNT_LIMIT or offset > limit or central > limit)
    return offset + central + (56 + 20 if zip64 else 0) + 22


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
    """Read a cache written by a cache writer of this module (:func:`skin2gltf.bake.bake_cache`).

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
    return read_morph_gltf(path)


def _check_size(path: Path, size: int, expected: int) -> None:
    if size != expected:
        raise Skin2GltfError(f"{path}: {size} bytes where its header implies {expected}")
