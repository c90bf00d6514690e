"""Open any rig the tool accepts, chosen by extension."""

from __future__ import annotations

from pathlib import Path

from ..errors import Skin2GltfError
from ..rig import Rig

RIG_SUFFIXES = (".obj", ".gltf", ".glb")


def load_rig(path: str | Path, *, auto_weights: bool = True, allow_large: bool = False,
             **course_options: object) -> Rig:
    """Read a rig from ``.gltf``/``.glb`` or from the course formats (``.obj`` + sidecars).

    ``course_options`` are passed to :func:`skin2gltf.io.course.read_course_rig` (sidecar
    paths, up axis, seconds per key, playback, interpolation, root motion); options left at
    None are not passed; they do not apply to glTF input, which has its own clips. An OBJ
    without ``sk`` lines gets bone-heat weights, unless ``auto_weights`` is False (then its
    mesh has no influences, as ``inspect`` reports).

    The input is held to the resource limits of :mod:`skin2gltf.limits` (counts checked
    before they are allocated; a course rig's, which its text bounds, before weights are
    computed) unless ``allow_large``.
    """
    from ..limits import check_rig_limits, limits_for

    limits = limits_for(allow_large)
    original = path
    path = Path(path)
    ext = path.suffix.lower()
    given = {k: v for k, v in course_options.items() if v is not None}
    if ext in (".gltf", ".glb"):
        if given:
            names = ", ".join("--" + k.replace("_", "-") for k in sorted(given))
            verb = "applies" if len(given) == 1 else "apply"
            raise Skin2GltfError(f"{path}: {names} {verb} to .obj input only")
        from .gltf_read import read_gltf

        return read_gltf(path, limits)
    if ext == ".obj":
        from .course import read_course_rig

        for key in ("skeleton", "animations"):
            if key in given:
                given[f"{key}_path"] = given.pop(key)
        rig = read_course_rig(original, **given)  # type: ignore[arg-type]
        check_rig_limits(rig, limits, str(path))
        check_rest_world(rig, str(given.get("skeleton_path", path.with_suffix(".skeleton"))))
        if auto_weights and any(m.weights.shape[1] == 0 for m in rig.meshes):
            from ..heat import rig_heat_weights

            rig = rig_heat_weights(rig)
        return rig
    raise Skin2GltfError(f"{path}: unknown input type {ext or '(none)'}; expected "
                         f"{', '.join(RIG_SUFFIXES)}")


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
        raise Skin2GltfError(f"{where}: joint {node} ({rig.skeleton.names[node]!r}): its rest "
                             f"transform composes to a world transform beyond "
                             f"±{MAX_MAGNITUDE:g}")
