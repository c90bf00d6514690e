"""Every file format the tool reads or writes, one table row each, by role and extension.

Like trimesh's ``exchange/load.py`` dict of loaders: a format is a :class:`Format` row (its
name, extensions, function, the options the function takes, one line of help) in the table of
its role, and a table is a dict from lower-case extension to row (a row with several
extensions stands under each, in order):

- :data:`READERS`: rigs read (``function(path, auto_weights, limits, allow_outside,
  **options)`` → :class:`~skin2gltf.rig.Rig`), chosen by :func:`skin2gltf.io.load.load_rig`;
- :data:`RIG_WRITERS`: a rig written whole (``function(rig, path, one_file=False, **options)``
  → paths written), for ``convert`` and ``cylinder``;
- :data:`CACHE_WRITERS`: every vertex at every frame (``function(rig, times, chunks, path,
  **options)`` → paths written, the frames from :func:`skin2gltf.evaluate.bake_chunks`), for
  ``bake`` through :func:`skin2gltf.bake.bake_cache`;
- :data:`PREVIEW_WRITERS`: rendered frames (``function(path, images, fps)``), and the page
  (``function(path, page, embed)``), for ``preview``.

The command line builds its ``--format`` choices and checks output names from these tables, so
adding a format is a row here (and its module). The functions are small shims that import
their format module when called: reading this table costs the command line's ``--help``
nothing.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from ..errors import Skin2GltfError

if TYPE_CHECKING:
    import numpy as np

    from ..limits import Limits
    from ..rig import Rig


class Format(NamedTuple):
    """One format in one role (a named tuple: ``dataclasses`` would slow ``--help``).

    ``name`` is what a file of it is called in messages (``glTF``, ``BVH text``);
    ``extensions`` its lower-case suffixes, first the usual one; ``function`` reads or writes
    it (the signature is the table's, see the module); ``options`` the parameter names it
    takes beyond that signature; ``help`` one line saying what it holds.
    """

    name: str
    extensions: tuple[str, ...]
    function: Callable[..., Any]
    options: frozenset[str] = frozenset()
    help: str = ""


def table(*rows: Format) -> dict[str, Format]:
    """``rows`` by extension, in order (a row with several extensions stands under each)."""
    return {ext: row for row in rows for ext in row.extensions}


def choices(formats: dict[str, Format]) -> list[str]:
    """The table's extensions without the dot, as ``--format`` takes them (``glb``)."""
    return [ext.lstrip(".") for ext in formats]


def row_for(formats: dict[str, Format], path: str | os.PathLike) -> Format:
    """The row for ``path``'s extension (any case); raises naming the table's extensions."""
    ext = Path(path).suffix.lower()
    row = formats.get(ext)
    if row is None:
        raise Skin2GltfError(f"{path}: not one of {', '.join(formats)}")
    return row


# ---- rig readers ----------------------------------------------------------------------------

def _read_gltf(path: str | Path, auto_weights: bool, limits: Limits, allow_outside: bool,
               **_: Any) -> Rig:
    from .gltf_read import read_gltf

    return read_gltf(Path(path), limits, allow_outside)


def _read_course(path: str | Path, auto_weights: bool, limits: Limits, allow_outside: bool,
                 **given: Any) -> Rig:
    from ..limits import check_rig_limits
    from .course import read_course_rig

    for key in ("skeleton", "animations"):
        if key in given:
            given[f"{key}_path"] = given.pop(key)
    rig = read_course_rig(path, allow_outside=allow_outside, **given)
    # Text bounds each number; check the counts and what the rest pose composes to before
    # weights are computed.
    check_rig_limits(rig, limits, str(path))
    check_rest_world(rig, str(given.get("skeleton_path", Path(path).with_suffix(".skeleton"))))
    if auto_weights and any(m.weights.shape[1] == 0 for m in rig.meshes):
        from ..heat import rig_heat_weights

        rig = rig_heat_weights(rig)
    return rig


def _read_bvh(path: str | Path, auto_weights: bool, limits: Limits, allow_outside: bool,
              **given: Any) -> Rig:
    from ..limits import check_rig_limits
    from .bvh import read_bvh

    rig = read_bvh(path, **given)
    check_rig_limits(rig, limits, str(path))
    check_rest_world(rig, str(path))
    return rig


def check_rest_world(rig: Rig, where: str) -> None:
    """Refuse a course or BVH rig whose rest-pose world transforms compose beyond ±1e12 (each
    local translation is within the bound, but a long chain adds up); ``where`` names the
    input."""
    import numpy as np

    from ..limits import MAX_MAGNITUDE, first_beyond
    from ..skinning import rest_world

    if not len(rig.skeleton):
        return
    with np.errstate(all="ignore"):
        node = first_beyond(rest_world(rig.skeleton))
    if node is not None:
        named = f" ({rig.skeleton.names[node]!r})" if rig.skeleton.names[node] else ""
        raise Skin2GltfError(f"{where}: joint {node}{named}: its rest "
                             f"transform composes to a world transform beyond "
                             f"±{MAX_MAGNITUDE:g}")


_COURSE = frozenset({"skeleton", "animations", "up", "seconds_per_key", "playback",
                     "interpolation", "root_motion", "texture"})

#: Rig readers by lower-case suffix. Options a reader does not list are refused for it.
READERS: dict[str, Format] = table(
    Format("OBJ text", (".obj",), _read_course, _COURSE,
           "the course's rig: OBJ with sk lines, .skeleton and .animations beside it"),
    Format("glTF", (".gltf", ".glb"), _read_gltf, frozenset(),
           "glTF 2.0, JSON or binary: skins, clips, morph targets, materials"),
    Format("BVH text", (".bvh",), _read_bvh, frozenset({"up", "scale", "body"}),
           "motion capture: a skeleton and one clip, with capsules for a body"),
)


# ---- rig writers ----------------------------------------------------------------------------

def _write_gltf(rig: Rig, path: Path, one_file: bool = False, *, embed: bool = False,
                **options: Any) -> list[Path]:
    """A ``.gltf`` written as one file (standard output, a name without extension) embeds its
    buffer."""
    from .gltf_write import write_gltf

    return write_gltf(rig, path, embed=embed or (one_file and path.suffix == ".gltf"),
                      **options)


def _write_bvh(rig: Rig, path: Path, one_file: bool = False, **options: Any) -> list[Path]:
    from .bvh import write_bvh

    return write_bvh(rig, path, **options)


#: (``embed`` too for .glb: the writer refuses it there, saying it applies to .gltf only.)
_GLTF = frozenset({"embed", "color_weights", "max_influences"})

#: Writers of a whole rig, by lower-case suffix.
RIG_WRITERS: dict[str, Format] = table(
    Format("GLB", (".glb",), _write_gltf, _GLTF,
           "binary glTF: one file, skinned mesh and clips"),
    Format("glTF", (".gltf",), _write_gltf, _GLTF,
           "glTF JSON with its .bin beside it (or embedded)"),
    Format("BVH", (".bvh",), _write_bvh, frozenset({"clip", "fps", "rotation_order"}),
           "the skeleton and one clip as motion capture"),
)


def gltf_writers() -> dict[str, Format]:
    """The rig writers that write glTF (what ``cylinder`` offers)."""
    return {ext: row for ext, row in RIG_WRITERS.items() if row.function is _write_gltf}


# ---- cache writers --------------------------------------------------------------------------

def _write_npz(rig: Rig, times: Any, chunks: Any, path: Path, **options: Any) -> list[Path]:
    from .caches import write_npz

    return write_npz(rig, times, chunks, path, **options)


def _write_pc2(rig: Rig, times: Any, chunks: Any, path: Path, **options: Any) -> list[Path]:
    from .caches import write_pc2

    return write_pc2(rig, times, chunks, path, **options)


def _write_mdd(rig: Rig, times: Any, chunks: Any, path: Path, **options: Any) -> list[Path]:
    from .caches import write_mdd

    return write_mdd(rig, times, chunks, path, **options)


def _write_morph(rig: Rig, times: Any, chunks: Any, path: Path, **options: Any) -> list[Path]:
    from .caches import write_morph

    return write_morph(rig, times, chunks, path, **options)


#: Writers of baked vertices (every vertex at every frame), by lower-case suffix: each takes
#: ``(rig, times, chunks, path, **options)`` with the frames from
#: :func:`skin2gltf.evaluate.bake_chunks` (:func:`skin2gltf.bake.bake_cache` calls them).
CACHE_WRITERS: dict[str, Format] = table(
    Format("NPZ", (".npz",), _write_npz, frozenset({"normals"}),
           "numpy arrays: times, positions (and normals) for every frame"),
    Format("PC2", (".pc2",), _write_pc2, frozenset({"fps"}),
           "Point Cache 2 (Blender, 3ds Max): positions, little-endian"),
    Format("MDD", (".mdd",), _write_mdd, frozenset(),
           "LightWave MDD (Blender): positions, big-endian"),
    Format("GLB morph targets", (".glb",), _write_morph, frozenset({"normals", "embed"}),
           "binary glTF: one morph target a frame, played by weights"),
    Format("glTF morph targets", (".gltf",), _write_morph, frozenset({"normals", "embed"}),
           "glTF JSON: one morph target a frame, played by weights"),
)


# ---- preview writers ------------------------------------------------------------------------

def _write_png(path: Path, images: Sequence[np.ndarray], fps: float) -> None:
    from .images import write_image

    write_image(path, images[0])


def _write_movie(path: Path, images: Sequence[np.ndarray], fps: float) -> None:
    from .images import write_animation

    write_animation(path, images, fps)


def _write_page(path: Path, page: Any, embed: bool = True) -> list[Path]:
    from .html_page import write_page

    return write_page(path, page.title, page.data, page.arrays, page.glb, embed=embed)


#: Writers of previews, by lower-case suffix. The pictures take ``(path, images, fps)``; the
#: page (``.html``) is no picture: it takes ``(path, page, embed=True)``, the
#: :class:`skin2gltf.page.Page` that ``preview`` builds instead of rendering, and returns the
#: paths written (``NAME.glb`` beside it too, without ``embed``).
PREVIEW_WRITERS: dict[str, Format] = table(
    Format("PNG", (".png",), _write_png, help="a still, or a contact sheet of frames"),
    Format("GIF", (".gif",), _write_movie, help="an animation that loops forever"),
    Format("MP4", (".mp4",), _write_movie, help="an H.264 video (even width and height)"),
    Format("HTML page", (".html",), _write_page, frozenset({"embed"}),
           "a page that plays the rig in a browser, offline (three.js inlined)"),
)
