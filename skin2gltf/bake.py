"""From a rig to a vertex cache: :func:`skin2gltf.evaluate.bake_chunks` into the cache writer
that :data:`skin2gltf.io.formats.CACHE_WRITERS` has for the output's extension (the writers only
write the chunks they are given). Above the core: it joins evaluation to the formats, as
``preview`` does for pictures."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from numpy.typing import ArrayLike

from .deformers import Deformer
from .errors import Skin2GltfError
from .evaluate import Chunks, as_deformer, bake_chunks
from .io import formats
from .io.caches import DEFAULT_FPS, cache_passes, check_cache
from .rig import Animation, Rig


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
    path = Path(path)
    if frames_per_chunk is not None and frames_per_chunk < 1:
        raise Skin2GltfError(f"frames_per_chunk: {frames_per_chunk} is less than 1")
    t = check_cache(path, rig, times, fps=fps, normals=normals)
    d = as_deformer(deformer)
    total = cache_passes(path, normals=normals, embed=embed) * t.shape[0]
    done = 0

    def chunks(with_normals: bool) -> Chunks:
        nonlocal done
        for chunk in bake_chunks(rig, animation, t, d, normals=with_normals,
                                 frames_per_chunk=frames_per_chunk):
            yield chunk
            done += chunk[1].shape[0]
            if progress is not None:
                progress(done, total)

    row = formats.CACHE_WRITERS[path.suffix.lower()]  # check_cache has refused any other
    if embed and "embed" not in row.options:
        raise Skin2GltfError(f"{path}: --embed applies to .gltf output only")
    given = {"fps": fps, "normals": normals, "embed": embed}
    return row.function(rig, t, chunks, path, **{k: v for k, v in given.items()
                                                 if k in row.options})
