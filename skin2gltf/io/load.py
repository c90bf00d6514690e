"""Open any rig the tool accepts, chosen by extension from one table (:data:`READERS`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import Skin2GltfError
from ..limits import Limits, check_rig_limits, limits_for
from ..rig import Rig


def _read_gltf(path: str | Path, auto_weights: bool, limits: Limits, **_: Any) -> Rig:
    from .gltf_read import read_gltf

    return read_gltf(Path(path), limits)


def _read_course(path: str | Path, auto_weights: bool, limits: Limits, **given: Any) -> Rig:
    from .course import read_course_rig

    for key in ("skeleton", "animations"):
        if key in given:
            given[f"{key}_path"] = given.pop(key)
    rig = read_course_rig(path, **given)
    # Text bounds each number; check the counts and what the rest pose composes to before
    # weights are computed.
    check_rig_limits(rig, limits, str(path))
    check_rest_world(rig, str(given.get("skeleton_path", Path(path).with_suffix(".skeleton"))))
    if auto_weights and any(m.weights.shape[1] == 0 for m in rig.meshes):
        from ..heat import rig_heat_weights

        rig = rig_heat_weights(rig)
    return rig


def _read_bvh(path: str | Path, auto_weights: bool, limits: Limits, **given: Any) -> Rig:
    from .bvh import read_bvh

    rig = read_bvh(path, **given)
    check_rig_limits(rig, limits, str(path))
    check_rest_world(rig, str(path))
    return rig


@dataclass(frozen=True)
class Reader:
    """How to read one kind of input: the function, and the options it takes."""

    read: Callable[..., Rig]
    options: frozenset[str]


_COURSE = frozenset({"skeleton", "animations", "up", "seconds_per_key", "playback",
                     "interpolation", "root_motion", "texture"})

#: Input readers by lower-case suffix. Options a reader does not list are refused for it.
READERS: dict[str, Reader] = {
    ".obj": Reader(_read_course, _COURSE),
    ".gltf": Reader(_read_gltf, frozenset()),
    ".glb": Reader(_read_gltf, frozenset()),
    ".bvh": Reader(_read_bvh, frozenset({"up", "scale", "body"})),
}
RIG_SUFFIXES = tuple(READERS)

#: Options that apply to every input: a BVH clip put on the rig once it is read.
MOTION_OPTIONS = ("motion", "joint_map")


def load_rig(path: str | Path, *, auto_weights: bool = True, allow_large: bool = False,
             **options: object) -> Rig:
    """Read a rig, choosing the reader by the file's extension (:data:`READERS`).

    ``options`` are the readers' options (sidecar paths, up axis, seconds per key, playback,
    interpolation, root motion for ``.obj``; up axis, scale, body for ``.bvh``) plus ``motion``
    (a BVH file whose clip is retargeted onto the rig, :func:`skin2gltf.io.bvh.motion_onto_rig`)
    and ``joint_map``. Options left at None are not passed; one that the input's reader does not
    take is an error. An OBJ without ``sk`` lines gets bone-heat weights, unless
    ``auto_weights`` is False (then its mesh has no influences, as ``inspect`` reports).

    The input is held to the resource limits of :mod:`skin2gltf.limits` (glTF counts checked
    before they are allocated; a course or BVH rig's, which its text bounds, once read and
    before weights are computed) unless ``allow_large``.
    """
    original = path
    path = Path(path)
    ext = path.suffix.lower()
    given = {k: v for k, v in options.items() if v is not None}
    motion = {k: given.pop(k) for k in MOTION_OPTIONS if k in given}
    reader = READERS.get(ext)
    if reader is None:
        raise Skin2GltfError(f"{path}: unknown input type {ext or '(none)'}; expected "
                             f"{', '.join(RIG_SUFFIXES)}")
    refused = sorted(k for k in given if k not in reader.options)
    if refused:
        names = ", ".join("--" + k.replace("_", "-") for k in refused)
        verb = "applies" if len(refused) == 1 else "apply"
        kinds = sorted({s for s, r in READERS.items() if set(refused) <= r.options})
        where = " and ".join(kinds) if kinds else "other"
        raise Skin2GltfError(f"{path}: {names} {verb} to {where} input only")
    rig = reader.read(original, auto_weights, limits_for(allow_large), **given)
    if "joint_map" in motion and "motion" not in motion:
        raise Skin2GltfError(f"{motion['joint_map']}: --joint-map applies with --motion only")
    if "motion" in motion:
        from .bvh import motion_onto_rig

        rig = motion_onto_rig(rig, motion["motion"], motion.get("joint_map"))  # type: ignore[arg-type]
    return rig


def check_rest_world(rig: Rig, where: str) -> None:
    """Refuse a course rig whose rest-pose world transforms compose beyond ±1e12 (each local
    translation is within the bound, but a long chain adds up); ``where`` names the input."""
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
