"""A course rig: an OBJ with ``sk`` weights, its ``.skeleton`` and its ``.animations``.

The three files share a stem (``monster.obj``, ``monster.skeleton``, ``monster.animations``);
``sk`` joint indices are skeleton joint indices, so the skin's joints are ``0..J-1``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import transforms
from ..errors import Skin2GltfError
from ..geometry import vertex_normals
from ..playback import clip_from_keys
from ..rig import Animation, Mesh, MeshInfo, Rig, Scene, Skeleton, Skin, reoriented
from ..skinning import bind_inverses
from .animations import format_animations, parse_animations, read_animations
from .atomic import formatted, write_many_atomic
from .files import InputFileError, input_folder, read_confined
from .mtl import obj_look
from .obj_sk import ObjData, format_obj, parse_obj
from .skeleton import format_skeleton, parse_skeleton, read_skeleton
from .text import decode_text, read_text

UPS = ("y", "z")
#: Up to this many key poses are the course's key poses, one a second by default; more are
#: taken as the frames of a sampled clip, played at :data:`SAMPLED_FPS`.
KEY_POSE_LIMIT = 24
SAMPLED_FPS = 30.0


def default_seconds_per_key(keys: int) -> float:
    """The spacing of ``keys`` key poses when ``--seconds-per-key`` is not given: 1 s for up to
    :data:`KEY_POSE_LIMIT` (the course's key poses), else 1/:data:`SAMPLED_FPS` (a clip
    sampled frame by frame, such as a 101-frame walk, plays in seconds, not minutes)."""
    return 1.0 if keys <= KEY_POSE_LIMIT else 1.0 / SAMPLED_FPS


def _rate_note(where: str, keys: int, seconds_per_key: float, duration: float) -> str:
    if seconds_per_key == 1.0:
        return (f"{where}: {keys} key poses, played one a second (a {duration:.4g} s clip; "
                f"more than {KEY_POSE_LIMIT} keys would be taken as frames at "
                f"{SAMPLED_FPS:g} fps); --seconds-per-key T sets the spacing")
    return (f"{where}: {keys} keys, taken as frames sampled at {SAMPLED_FPS:g} fps (a "
            f"{duration:.4g} s clip; more than {KEY_POSE_LIMIT} keys are taken as frames); "
            "--seconds-per-key T sets the spacing (1: one key a second)")


def _beside(path: Path, folder: Path, allow_outside: bool) -> str:
    """The text of a sidecar found by name beside the OBJ: a regular file inside ``folder``
    (by real path, unless ``allow_outside``)."""
    try:
        return decode_text(read_confined(path, folder, allow_outside), path)
    except InputFileError as e:
        raise e.within(str(path)) from None


def read_course_rig(
    obj_path: str | os.PathLike,
    skeleton_path: str | os.PathLike | None = None,
    animations_path: str | os.PathLike | None = None,
    *,
    up: str = "z",
    seconds_per_key: float | None = None,
    playback: str = "loop",
    interpolation: str = "linear",
    root_motion: ArrayLike | None = None,
    name: str | None = None,
    texture: str | os.PathLike | None = None,
    allow_outside: bool = False,
) -> Rig:
    """The rig of a course OBJ, its skeleton and (optionally) its key poses.

    Parameters
    ----------
    obj_path : path of the OBJ with ``sk`` lines.
    skeleton_path : the ``.skeleton``; by default the OBJ's path with suffix ``.skeleton``,
        which must exist.
    animations_path : the ``.animations``; by default the OBJ's path with suffix
        ``.animations``. When that default file does not exist the rig has no clip (bind pose);
        a file given explicitly must exist.
    up : ``'z'`` (the default, the course's convention) stands a Z-up rig upright in Y-up
        glTF (+z becomes +y, +y becomes -z); ``'y'`` for files that are already Y-up.
    seconds_per_key : seconds between keys; None chooses by the number of keys
        (:func:`default_seconds_per_key`) and says so in ``rig.guesses``.
    playback, interpolation, root_motion : how the key poses play; see
        :func:`skin2gltf.playback.clip_from_keys`.
    name : the rig's name; the OBJ's stem by default.
    texture : a PNG or JPEG to use as the base-colour texture; by default ``RIG.png`` (or
        ``.jpg``) beside ``RIG.obj``, unless the OBJ's ``mtllib``/``usemtl`` give materials
        (see :func:`skin2gltf.io.mtl.obj_look`).
    allow_outside : read files found by name (the default sidecars and texture, ``mtllib``
        and ``map_Kd``) even when a symbolic link leads out of the OBJ's folder; they must be
        regular files either way. Paths given explicitly are read as given.

    Returns
    -------
    Rig
        One mesh named after the OBJ's stem, a skin over every joint (``joints = 0..J-1``,
        inverse binds of the rest pose) and at most one clip, named after the animations
        file's stem. The OBJ's repair notes are in ``rig.notes``.

    Over 60 lines for its eleven parameters, documented here; each step is a helper below.
    """
    _check_options(up, playback, interpolation)
    obj = Path(obj_path)
    obj_name = os.fspath(obj_path)  # messages name the path as the caller gave it
    obj_text = read_text(obj_name)  # first, so that a wrong OBJ path is reported as such
    sidecars = _sidecars(obj, obj_name, skeleton_path, animations_path, allow_outside)
    skeleton = sidecars.read_skeleton()
    n = len(skeleton)
    data = parse_obj(obj_text, obj_name, joint_count=n)
    notes = list(data.notes)
    skin = Skin(np.arange(n), bind_inverses(skeleton), name=f"{obj.stem}_skin")
    mesh = _mesh(obj, obj_name, data, notes)
    scene, meshes, warnings = _dressed(obj, name or obj.stem, mesh, data, texture,
                                       allow_outside, notes)
    animations = []
    guesses: list[str] = []
    if sidecars.animations is not None:
        key_t, key_q = sidecars.read_key_poses(n)
        animations.append(_clip(skeleton, key_t, key_q, sidecars.animations, seconds_per_key,
                                playback, interpolation, root_motion, guesses))
    rig = Rig(name or obj.stem, skeleton, skin, meshes, animations, notes=notes, scene=scene,
              guesses=guesses)
    rig.warnings.extend(warnings)
    if up == "z":
        rig = reoriented(rig, transforms.y_up_from_z_up())
    return rig


def _dressed(obj: Path, name: str, mesh: Mesh, data: ObjData, texture: str | os.PathLike | None,
             allow_outside: bool, notes: list[str]) -> tuple[Scene, list[Mesh], list[str]]:
    """The OBJ's look (:func:`~skin2gltf.io.mtl.obj_look`; its notes go to ``notes``): the
    scene ``name`` with its materials, the mesh split by material, and the look's warnings."""
    look = obj_look(obj, data.material_names, data.mtllibs, data.uvs is not None, texture,
                    allow_outside)
    notes.extend(look.notes)
    scene = Scene(name=name, materials=look.materials, textures=look.textures,
                  images=look.images, meshes=[MeshInfo(obj.stem)])
    meshes = _by_material(mesh, data.face_materials, bool(data.material_names),
                          bool(look.materials))
    return scene, meshes, look.warnings


def _clip(skeleton: Skeleton, key_t: NDArray[np.float64], key_q: NDArray[np.float64],
          animations_file: Path, seconds_per_key: float | None, playback: str,
          interpolation: str, root_motion: ArrayLike | None, guesses: list[str]) -> Animation:
    """The clip of the key poses (K, N, 3) and (K, N, 4), named after their file; a spacing
    chosen by their number (:func:`default_seconds_per_key`) is said in ``guesses``."""
    spk = seconds_per_key
    if spk is None:
        spk = default_seconds_per_key(key_t.shape[0])
    clip = clip_from_keys(skeleton, key_t, key_q, name=animations_file.stem or "animation",
                          seconds_per_key=spk, playback=playback,
                          interpolation=interpolation, root_motion=root_motion)
    if seconds_per_key is None and key_t.shape[0] > 1:
        guesses.append(_rate_note(os.fspath(animations_file), key_t.shape[0], spk,
                                  clip.duration))
    return clip


def _check_options(up: str, playback: str, interpolation: str) -> None:
    """Refuse a bad up axis, playback or interpolation before any file is read, so that a bad
    option fails the same way with or without key poses: the playback options as
    :func:`~skin2gltf.playback.clip_from_keys` checks them, on no key poses."""
    if up not in UPS:
        raise Skin2GltfError(f"{up!r} is not one of {', '.join(UPS)}", option="up")
    nothing = Skeleton([], np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 4)))
    clip_from_keys(nothing, np.zeros((0, 0, 3)), np.zeros((0, 0, 4)), playback=playback,
                   interpolation=interpolation)


@dataclass
class _Sidecars:
    """An OBJ's ``.skeleton`` and ``.animations`` (None: no key poses) and how to read them:
    a file found by name beside the OBJ is confined to its folder (:func:`_beside`), a file
    given is read as given."""

    skeleton: Path
    animations: Path | None
    skeleton_given: bool
    animations_given: bool
    folder: Path
    allow_outside: bool

    def read_skeleton(self) -> Skeleton:
        if self.skeleton_given:
            return read_skeleton(self.skeleton)
        return parse_skeleton(_beside(self.skeleton, self.folder, self.allow_outside),
                              str(self.skeleton))

    def read_key_poses(self, joint_count: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        assert self.animations is not None
        if self.animations_given:
            return read_animations(self.animations, joint_count)
        return parse_animations(_beside(self.animations, self.folder, self.allow_outside),
                                str(self.animations), joint_count)


def _sidecars(obj: Path, obj_name: str, skeleton_path: str | os.PathLike | None,
              animations_path: str | os.PathLike | None, allow_outside: bool) -> _Sidecars:
    """The OBJ's sidecars: those given, else the OBJ's path with suffixes ``.skeleton`` (which
    must then exist) and ``.animations`` (None when absent)."""
    if skeleton_path is None:
        skeleton_file = obj.with_suffix(".skeleton")
        if not skeleton_file.exists():
            raise Skin2GltfError(
                f"{skeleton_file}: cannot read: no such file (the skeleton of {obj_name} is "
                "expected there; give its path)"
            )
    else:
        skeleton_file = Path(skeleton_path)
    if animations_path is None:
        animations_file: Path | None = obj.with_suffix(".animations")
        if not animations_file.exists():
            animations_file = None
    else:
        animations_file = Path(animations_path)
    return _Sidecars(skeleton_file, animations_file, skeleton_path is not None,
                     animations_path is not None, input_folder(obj), allow_outside)


def _mesh(obj: Path, obj_name: str, data: ObjData, notes: list[str]) -> Mesh:
    """The OBJ's one mesh, named after its stem: with computed normals where it has none,
    and no influence columns (noted in ``notes``) where it has no ``sk`` lines."""
    if data.weights is None or data.joints is None:
        # No weights: the mesh comes back with zero influence columns, for the caller to
        # compute (the course reader's row in io.formats applies bone-heat weights).
        data.joints = np.zeros((data.positions.shape[0], 0), dtype=np.int64)
        data.weights = np.zeros((data.positions.shape[0], 0))
        notes.append(f"{obj_name}: no sk lines: the mesh has no skinning weights")
    if data.normals is None:
        data.normals = vertex_normals(data.positions, data.faces)
    return Mesh(obj.stem, data.positions, data.faces, data.joints, data.weights,
                normals=data.normals, uvs=data.uvs, group=0)


def _by_material(mesh: Mesh, face_materials: np.ndarray | None, uses_mtl: bool,
                 has_look: bool) -> list[Mesh]:
    """The mesh split into one primitive per ``usemtl`` material (in order of first use),
    each with the vertices its faces use; one primitive with material 0 for a texture."""
    if not has_look:
        return [mesh]
    if not uses_mtl or face_materials is None:
        return [replace(mesh, material=0)]
    out = []
    ids = np.unique(face_materials)
    for k in ids:
        faces = mesh.faces[face_materials == k]
        used, local = np.unique(faces, return_inverse=True)
        suffix = f"_{int(k)}" if ids.size > 1 else ""
        out.append(replace(mesh, name=f"{mesh.name}{suffix}", positions=mesh.positions[used],
                           faces=local.reshape(-1, 3), joints=mesh.joints[used],
                           weights=mesh.weights[used],
                           normals=None if mesh.normals is None else mesh.normals[used],
                           uvs=None if mesh.uvs is None else mesh.uvs[used],
                           material=None if k < 0 else int(k)))
    return out


def write_course_rig(
    directory: str | os.PathLike,
    name: str,
    skeleton: Skeleton,
    mesh: Mesh,
    key_t: ArrayLike | None = None,
    key_q: ArrayLike | None = None,
) -> list[Path]:
    """Write ``<name>.obj``, ``<name>.skeleton`` and, with key poses, ``<name>.animations``.

    Parameters
    ----------
    directory : an existing folder.
    name : the files' stem.
    skeleton : N joints, unit scales.
    mesh : its ``joints`` are skeleton joint indices (the course files' convention).
    key_t, key_q : optional key poses (K, N, 3) and (K, N, 4) xyzw, given together.

    Returns
    -------
    list of Path
        The files written, in the order above. Either all of them are written or none.
    """
    if (key_t is None) != (key_q is None):
        raise Skin2GltfError("give both key translations and key rotations, or neither")
    folder = Path(directory)
    obj_file = folder / f"{name}.obj"
    if mesh.joints.size and int(mesh.joints[mesh.weights > 0.0].max(initial=0)) >= len(skeleton):
        raise Skin2GltfError(
            f"{obj_file}: cannot write: mesh {mesh.name!r} uses a joint beyond the "
            f"{len(skeleton)} of the skeleton"
        )
    skeleton_file = folder / f"{name}.skeleton"
    texts = [
        (obj_file, formatted(obj_file, lambda: format_obj(mesh))),
        (skeleton_file, formatted(skeleton_file, lambda: format_skeleton(skeleton))),
    ]
    if key_t is not None:
        animations_file = folder / f"{name}.animations"
        kt = np.asarray(key_t, dtype=np.float64)
        if kt.ndim != 3 or kt.shape[1] != len(skeleton):
            raise Skin2GltfError(
                f"{animations_file}: cannot write: key poses of shape {kt.shape} "
                f"are not (K, {len(skeleton)}, 3)"
            )
        text = formatted(animations_file, lambda: format_animations(kt, key_q))
        texts.append((animations_file, text))
    write_many_atomic([(p, lambda f, data=data: f.write(data)) for p, data in texts])
    return [p for p, _ in texts]
