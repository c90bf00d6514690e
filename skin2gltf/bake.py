"""From a rig to a vertex cache: :func:`skin2gltf.evaluate.bake_chunks` into the cache writer
that :data:`skin2gltf.io.formats.CACHE_WRITERS` has for the output's extension (the writers only
write the chunks they are given). Above the core: it joins evaluation to the formats, as
``preview`` does for pictures."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .deformers import Deformer
from .errors import Skin2GltfError
from .evaluate import Chunks, as_deformer, bake_chunks, default_frames_per_chunk
from .io import formats
from .io.caches import DEFAULT_FPS, cache_bytes, cache_passes, check_cache, vertex_count
from .rig import Animation, Rig

#: A bake writing more than this many bytes says so before it starts (``bake`` prints a note).
LARGE_BAKE_BYTES = 10**9


class BakePlan(NamedTuple):
    """What :func:`bake_cache` would do for the same arguments, found without baking."""

    path: Path
    format: str       # the cache writer's name, e.g. "PC2"
    times: np.ndarray  # (F,) the checked seconds of the frames
    fps: float
    vertices: int     # of every mesh, concatenated
    meshes: int
    method: str
    normals: bool
    bytes: int        # what the writer writes (both files of a .gltf with its .bin)
    exact: bool       # False for glTF, whose JSON min/max are only known after baking
    frames_per_chunk: int
    passes: int       # how often every frame is skinned (2: .glb, embedded .gltf, .npz+normals)

    @property
    def frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def chunks(self) -> int:
        """Chunks of frames per pass."""
        return -(-self.frames // self.frames_per_chunk)

    @property
    def large(self) -> bool:
        """Over :data:`LARGE_BAKE_BYTES`."""
        return self.bytes > LARGE_BAKE_BYTES


def plan_bake(rig: Rig, times: ArrayLike, path: str | Path, *, fps: float = DEFAULT_FPS,
              normals: bool = False, frames_per_chunk: int | None = None, embed: bool = False,
              deformer: Deformer | str = "lbs") -> BakePlan:
    """The :class:`BakePlan` of :func:`bake_cache` with the same arguments; raises the same
    errors for a bake that cannot be written (a name, fps, normals or times the format cannot
    hold), so a plan that is returned is one :func:`bake_cache` runs."""
    path = Path(path)
    if frames_per_chunk is not None and frames_per_chunk < 1:
        raise Skin2GltfError(f"frames_per_chunk: {frames_per_chunk} is less than 1")
    t = check_cache(path, rig, times, fps=fps, normals=normals)
    row = formats.CACHE_WRITERS[path.suffix.lower()]  # check_cache has refused any other
    if embed and "embed" not in row.options:
        raise Skin2GltfError(f"{path}: --embed applies to .gltf output only")
    size, exact = cache_bytes(path, rig, t, normals=normals, embed=embed)
    v = vertex_count(rig)
    per = frames_per_chunk or default_frames_per_chunk(v, normals)
    return BakePlan(path, row.name, t, float(fps), v,
                    sum(1 for m in rig.meshes if m.positions.shape[0]),
                    as_deformer(deformer).method, normals, size, exact,
                    min(per, int(t.shape[0])), cache_passes(path, normals=normals, embed=embed))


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
    deformer: Deformer | str = "lbs",
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Bake ``animation`` of ``rig`` at ``times`` into the cache file ``path``.

    Parameters
    ----------
    rig : the rig, in glTF Y-up space.
    animation : the clip to play (None: the rest pose at every time).
    times : (F,) strictly increasing seconds, e.g. from :func:`skin2gltf.playback.clip_times`.
    path : output; its extension picks the format (.npz, .pc2, .mdd, .glb, .gltf).
    fps : frames per second, for the frame numbers of the ``.pc2`` header.
    normals : also bake normals (.npz and glTF only).
    frames_per_chunk : frames skinned and written at a time (default: ~64 MB of output).
    embed : ``.gltf`` only: put the buffer in the JSON as a data URI.
    deformer : a :class:`~skin2gltf.deformers.Deformer` or a method name.
    progress : called as ``progress(frames_done, frames_total)`` after each chunk is written;
        the total counts every pass over the frames (``.glb``, an embedded ``.gltf`` and a
        ``.npz`` with normals skin every frame twice: :func:`~skin2gltf.io.caches.cache_passes`).

    Returns
    -------
    The paths written. On any error nothing is written.
    """
    plan = plan_bake(rig, times, path, fps=fps, normals=normals,
                     frames_per_chunk=frames_per_chunk, embed=embed, deformer=deformer)
    t = plan.times
    d = as_deformer(deformer)
    total = plan.passes * plan.frames
    done = 0

    def chunks(with_normals: bool) -> Chunks:
        nonlocal done
        for chunk in bake_chunks(rig, animation, t, d, normals=with_normals,
                                 frames_per_chunk=frames_per_chunk):
            yield chunk
            done += chunk[1].shape[0]
            if progress is not None:
                progress(done, total)

    row = formats.CACHE_WRITERS[plan.path.suffix.lower()]
    given = {"fps": fps, "normals": normals, "embed": embed}
    return row.function(rig, t, chunks, plan.path, **{k: v for k, v in given.items()
                                                      if k in row.options})


def _size_words(n: int) -> str:
    """``n`` bytes in decimal units: ``"2.4 MB"``, ``"12.0 GB"``."""
    for unit, scale in (("TB", 10**12), ("GB", 10**9), ("MB", 10**6), ("kB", 10**3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"


def plan_lines(plan: BakePlan, name: str | None = None) -> list[str]:
    """The plan as ``bake --dry-run`` prints it, a line each; ``name`` is what the output is
    called (default: the plan's path)."""
    meshes = f"{plan.meshes} mesh" + ("" if plan.meshes == 1 else "es")
    size = f"{plan.bytes:,} bytes ({_size_words(plan.bytes)})"
    passes = {1: "once", 2: "twice"}.get(plan.passes, f"{plan.passes} times")
    chunks = f"{plan.chunks:,} chunk" + ("" if plan.chunks == 1 else "s")
    return [
        f"bake plan for {name or plan.path} ({plan.format})",
        f"  frames    {plan.frames:,}, {plan.times[0]:.3f} s to {plan.times[-1]:.3f} s "
        f"at {plan.fps:g} fps",
        f"  vertices  {plan.vertices:,} in {meshes}",
        f"  method    {plan.method}, positions" + (" and normals" if plan.normals else " only"),
        f"  writes    {size}"
        + (", exactly" if plan.exact else ", about (the JSON's min/max are known once baked)"),
        f"  work      {chunks} of up to {plan.frames_per_chunk:,} frames; every frame skinned "
        f"{passes}",
    ]


def large_bake_note(plan: BakePlan, name: str | None = None) -> str | None:
    """The line ``bake`` says before a bake over :data:`LARGE_BAKE_BYTES`, else None; ``name``
    is what the output is called (default: the plan's path)."""
    if not plan.large:
        return None
    about = "" if plan.exact else "about "
    return (f"{name or plan.path}: {plan.frames:,} frames of {plan.vertices:,} vertices: writing "
            f"{about}{plan.bytes:,} bytes ({_size_words(plan.bytes)}); --dry-run shows the plan")
