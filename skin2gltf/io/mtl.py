"""Wavefront MTL material libraries, and the course's texture beside its OBJ, as glTF looks.

Read from an MTL: ``newmtl``, ``Kd`` (diffuse colour, the base colour), ``d`` (opacity) or
``Tr`` (1 - opacity), ``map_Kd`` (the base-colour texture, a PNG or JPEG beside the MTL;
options such as ``-s`` are skipped) and ``map_d``. Other statements (``Ka``, ``Ks``, ``Ns``,
``illum``, ``map_Bump`` ...) have no core glTF meaning here and are ignored. Images are kept
as their bytes; paths are confined to the OBJ's folder, as glTF buffers are: by name (no
absolute paths, no ``..``) and by real path (a symbolic link may not lead out of the folder,
unless ``allow_outside``), and only regular files are read (never a FIFO or a device).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import Skin2GltfError
from ..rig import Image
from .files import InputFileError, input_folder, read_confined, relative_name_problem
from .text import data_lines, decode_text, parse_floats, split_lines

MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
TEXTURE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass
class ObjMaterial:
    """One ``newmtl`` block: what becomes a glTF material."""

    name: str
    diffuse: tuple[float, float, float] = (0.8, 0.8, 0.8)
    opacity: float = 1.0
    texture: str | None = None  # file name as written in ``map_Kd``
    where: str = ""  # "<file>:<line>" of the map_Kd, for messages


@dataclass
class Look:
    """glTF materials, textures and images for an OBJ, and notes on where they came from."""

    materials: list[dict] = field(default_factory=list)
    textures: list[dict] = field(default_factory=list)
    images: list[Image] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: What is missing that the user most likely wanted (a .mtl or a texture named but not
    #: there): the rig goes on without it, as Blender, three.js and trimesh do.
    warnings: list[str] = field(default_factory=list)


def parse_mtl(text: str, source_name: str) -> list[ObjMaterial]:
    """The materials of an MTL file's text; errors name ``source_name`` and the line."""
    out: list[ObjMaterial] = []
    current: ObjMaterial | None = None
    for number, fields, _ in data_lines(split_lines(text)):
        where = f"{source_name}:{number}"
        key, args = fields[0], fields[1:]
        if key == "newmtl":
            if not args:
                raise Skin2GltfError(f"{where}: newmtl: no material name")
            current = ObjMaterial(" ".join(args))
            out.append(current)
            continue
        if key in ("Kd", "d", "Tr", "map_Kd") and current is None:
            raise Skin2GltfError(f"{where}: {key} before any newmtl")
        if current is None:
            continue
        if key == "Kd":
            if len(args) != 3:
                raise Skin2GltfError(f"{where}: Kd: expected 3 numbers 'r g b', found "
                                     f"{len(args)} fields")
            rgb = parse_floats(args, where, ("Kd: r", "Kd: g", "Kd: b"))
            current.diffuse = tuple(min(max(c, 0.0), 1.0) for c in rgb)  # type: ignore[assignment]
        elif key in ("d", "Tr"):
            if len(args) != 1:
                raise Skin2GltfError(f"{where}: {key}: expected one number")
            (value,) = parse_floats(args, where, (key,))
            value = min(max(value, 0.0), 1.0)
            current.opacity = value if key == "d" else 1.0 - value
        elif key == "map_Kd":
            names = [a for a in args if not a.startswith("-")]
            if not names:
                raise Skin2GltfError(f"{where}: map_Kd: no file name")
            current.texture = names[-1]
            current.where = where
    return out


def _confined(folder: Path, name: str, where: str) -> Path:
    problem = relative_name_problem(name)
    if problem is not None:
        if problem in ("only relative paths are read", "leaves the file's folder"):
            problem = "only files in the OBJ's folder are read"
        raise Skin2GltfError(f"{where}: {ascii(name[:80])}: {problem}")
    return folder / Path(name.replace("\\", "/"))


def _read(path: Path, where: str | None, folder: Path | None, allow_outside: bool,
          option: str | None = None) -> bytes:
    """The bytes of ``path``: confined to ``folder`` (see :func:`read_confined`), or read as
    given when ``folder`` is None (a path the user gave, by the ``option`` named)."""
    try:
        if folder is None:
            return path.read_bytes()
        return read_confined(path, folder, allow_outside)
    except OSError as e:
        raise Skin2GltfError(f"cannot read {path}: {e.strerror or e}", option=option,
                             where=where) from None
    except InputFileError as e:
        if e.strerror is not None:
            raise Skin2GltfError(f"{where}: cannot read {path}: {e.strerror}") from None
        shown = f"{where}: {path}" if where != str(path) else where
        raise e.within(shown) from None


def _image(path: Path, where: str | None, folder: Path | None = None,
           allow_outside: bool = False, option: str | None = None) -> Image:
    mime = MIME.get(path.suffix.lower())
    if mime is None:
        raise Skin2GltfError(f"{path.name}: a texture must be .png or .jpg", option=option,
                             where=where)
    return Image(_read(path, where, folder, allow_outside, option), mime, path.stem)


def _material(name: str, rgba: tuple[float, ...], texture: int | None) -> dict:
    pbr: dict = {"metallicFactor": 0.0, "roughnessFactor": 1.0}
    if any(c != 1.0 for c in rgba):
        pbr["baseColorFactor"] = [float(c) for c in rgba]
    if texture is not None:
        pbr["baseColorTexture"] = {"index": texture}
    mat: dict = {"name": name, "pbrMetallicRoughness": pbr}
    if rgba[3] < 1.0:
        mat["alphaMode"] = "BLEND"
    return mat


class _Textures:
    """The look's images and glTF textures, each image file read once."""

    def __init__(self, look: Look, has_uvs: bool, folder: Path, allow_outside: bool) -> None:
        self.look, self.has_uvs = look, has_uvs
        self.folder, self.allow_outside = folder, allow_outside
        self.by_path: dict[Path, int] = {}

    def index(self, path: Path, where: str, confine: bool = True,
              option: str | None = None) -> int | None:
        """The texture of the image file ``path`` (named at ``where``), None when it is absent
        (a warning) or the OBJ has no ``vt`` (a note). ``confine``: read it only inside the
        OBJ's folder; ``option``: the option that named it (errors carry it, not ``where``)."""
        look = self.look
        if not os.path.lexists(path):  # named but absent: untextured, as three.js and Blender
            look.warnings.append(f"{where}: map_Kd: {path} not found; drawn untextured")
            return None
        if not self.has_uvs:
            look.notes.append(f"{where}: texture {path.name} not used: the OBJ has no vt "
                              "coordinates")
            return None
        if path not in self.by_path:
            look.images.append(_image(path, None if option else where,
                                      self.folder if confine else None, self.allow_outside,
                                      option))
            look.textures.append({"source": len(look.images) - 1})
            self.by_path[path] = len(look.textures) - 1
        return self.by_path[path]


def obj_look(obj: str | os.PathLike, material_names: list[str],
             mtllibs: list[tuple[int, str]], has_uvs: bool,
             texture: str | os.PathLike | None = None, allow_outside: bool = False) -> Look:
    """The look of an OBJ: its ``mtllib`` materials (one per name its ``usemtl`` lines use,
    in that order), or else a texture beside it.

    Without ``usemtl``, the base-colour texture is ``texture`` if given, else ``RIG.png``
    (then ``RIG.jpg``, ``RIG.jpeg``) beside ``RIG.obj``, the course's convention; the notes
    say which was used. Returns an empty :class:`Look` when there is nothing to show. Files
    found through the OBJ (``mtllib``, ``map_Kd``, ``RIG.png``) are read only if they are
    regular files inside the OBJ's folder by real path (``allow_outside``: links may lead
    out); ``texture``, given by the user, is read as given.
    """
    obj = Path(obj)
    look = Look()
    textures = _Textures(look, has_uvs, input_folder(obj), allow_outside)
    if material_names and texture is None:
        _mtl_materials(obj, material_names, mtllibs, look, textures)
        return look
    if texture is not None:
        path = Path(texture)
        where = "--texture"
        if not path.is_file():
            raise Skin2GltfError(f"{path}: no such file", option="texture")
    else:
        # Anything by that name counts (a link, a FIFO): what cannot be read is refused.
        found = [p for p in (obj.with_suffix(s) for s in TEXTURE_SUFFIXES)
                 if p.exists() or p.is_symlink()]
        if not found:
            return look
        path, where = found[0], str(found[0])
    tex = textures.index(path, where, confine=texture is None,
                         option=None if texture is None else "texture")
    if tex is not None:
        look.materials.append(_material(obj.stem, (1.0, 1.0, 1.0, 1.0), tex))
        look.notes.append(f"{obj}: base-colour texture {path}")
    return look


def _mtl_materials(obj: Path, material_names: list[str], mtllibs: list[tuple[int, str]],
                   look: Look, textures: _Textures) -> None:
    """Add to ``look`` the material of each name ``usemtl`` uses, from the OBJ's ``mtllib``
    files (the first definition of a name wins); an absent file or name gets the default
    material (a warning, a note)."""
    folder = obj.parent
    defined: dict[str, ObjMaterial] = {}
    for number, name in mtllibs:
        where = f"{obj}:{number}"
        path = _confined(folder, name, where)
        if not os.path.lexists(path):  # absent: default materials, as Blender and three.js
            look.warnings.append(f"{where}: mtllib: {path} not found; its materials are "
                                 "drawn with the default material")
            continue
        text = decode_text(_read(path, f"{where}: mtllib", textures.folder,
                                 textures.allow_outside), path)
        for m in parse_mtl(text, str(path)):
            defined.setdefault(m.name, m)
    for name in material_names:
        m = defined.get(name)
        if m is None:
            look.notes.append(f"{obj}: usemtl {name!r} is defined in no mtllib; drawn with "
                              "the default material")
            look.materials.append({"name": name})
            continue
        tex = None
        if m.texture is not None:
            tex = textures.index(_confined(folder, m.texture, m.where), m.where)
        look.materials.append(_material(name, (*m.diffuse, m.opacity), tex))
