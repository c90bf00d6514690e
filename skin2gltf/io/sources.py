"""The files a rig is read from: the input itself and every file its reader reads or looks for.

``batch`` hashes them to tell whether an output is up to date, so the list errs on the side of
more: a file the reader only looks for (``RIG.animations``, ``RIG.png``) is listed whether or not
it exists, so that its appearing counts as a change too. Names that a reader would refuse
(absolute, ``..``, schemes) are left out: that rig fails, with the reader's message.
"""

from __future__ import annotations

import json
import re
import struct
from collections.abc import Callable, Mapping
from pathlib import Path
from urllib.parse import unquote

from .files import InputFileError, input_folder, read_confined, relative_name_problem

_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]*?)[ \t]*\r?$", re.MULTILINE)
_MAP = re.compile(rb"^[ \t]*map_(?:Kd|d)[ \t]+([^\r\n]*?)[ \t]*\r?$", re.MULTILINE)
_COURSE_TEXTURES = (".png", ".jpg", ".jpeg")


def _read(path: Path, rig: Path, limit: int | None = None) -> bytes:
    """At most ``limit`` bytes of ``path``, read as the readers read it (``rig`` the input it
    belongs to): a regular file only, opened without blocking, never more than it holds, and,
    unless it is the input itself, only inside the input's folder. Else nothing."""
    try:
        return read_confined(path, input_folder(rig), path == rig, limit)
    except InputFileError:
        return b""


def _beside(folder: Path, name: str) -> Path | None:
    if relative_name_problem(name) is not None:
        return None
    return folder / name.replace("\\", "/")


def _course(path: Path, options: Mapping[str, object]) -> list[Path]:
    """An OBJ, its ``.skeleton`` and ``.animations``, its ``mtllib`` files and their textures,
    and the texture beside it (``RIG.png``, ``.jpg``, ``.jpeg``)."""
    out = [path]
    for key in ("skeleton", "animations"):
        given = options.get(key)
        out.append(Path(given) if given is not None else path.with_suffix(f".{key}"))
    given = options.get("texture")
    out += [Path(given)] if given is not None else [path.with_suffix(s) for s in _COURSE_TEXTURES]
    folder = path.parent
    for match in _MTLLIB.finditer(_read(path, path)):
        mtl = _beside(folder, match.group(1).decode("utf-8", "replace"))
        if mtl is None:
            continue
        out.append(mtl)
        for texture in _MAP.finditer(_read(mtl, path)):
            fields = texture.group(1).decode("utf-8", "replace").split()
            image = _beside(folder, fields[-1]) if fields else None
            if image is not None:
                out.append(image)
    return out


def _gltf_json(path: Path) -> object:
    head = _read(path, path, 20)
    if head[:4] != b"glTF":
        text = _read(path, path)
    elif len(head) == 20 and head[16:20] == b"JSON":
        (size,) = struct.unpack_from("<I", head, 12)
        text = _read(path, path, 20 + size)[20:]
    else:
        return None
    try:
        return json.loads(text)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None


def _gltf(path: Path, options: Mapping[str, object]) -> list[Path]:
    """A ``.gltf`` or ``.glb`` and the files its buffers and images name (not data: URIs)."""
    out = [path]
    doc = _gltf_json(path)
    for kind in ("buffers", "images"):
        items = doc.get(kind) if isinstance(doc, dict) else None
        for item in items if isinstance(items, list) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                try:
                    name = unquote(uri, errors="strict")
                except UnicodeError:
                    continue
                found = _beside(path.parent, name)
                if found is not None:
                    out.append(found)
    return out


def _alone(path: Path, options: Mapping[str, object]) -> list[Path]:
    return [path]


#: What each kind of input reads beside itself, by lower-case suffix (the keys of
#: :data:`skin2gltf.io.formats.READERS`).
SOURCES: dict[str, Callable[[Path, Mapping[str, object]], list[Path]]] = {
    ".obj": _course,
    ".gltf": _gltf,
    ".glb": _gltf,
    ".bvh": _alone,
}

#: Reader options that name a file (``--motion``, ``--skeleton`` ...): always a source.
FILE_OPTIONS = ("skeleton", "animations", "texture", "motion", "joint_map")


def rig_sources(path: str | Path, options: Mapping[str, object] | None = None) -> list[Path]:
    """The files that reading rig ``path`` with ``options`` (those of
    :func:`skin2gltf.io.load.load_rig`) reads or looks for, the input first, without repeats.

    Files may not exist (a ``RIG.animations`` looked for and absent). Unreadable or malformed
    inputs give what can be found (at least ``path``): the conversion reports the problem.
    """
    path = Path(path)
    options = options or {}
    find = SOURCES.get(path.suffix.lower(), _alone)
    out = find(path, options)
    out += [Path(str(options[k])) for k in FILE_OPTIONS if options.get(k) is not None]
    return list(dict.fromkeys(out))
