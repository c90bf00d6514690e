"""glTF 2.0 / GLB reader into the rig model: the whole scene, not only what skins.

Reads what Blender, FBX2glTF, three.js, Sketchfab, glTF-Transform and the Khronos samples
write: every node (TRS or matrix, names, cameras, extras), every skin (with or without
inverse bind matrices), every mesh with all its primitives, skinned or rigid (a mesh on a
node under a joint moves with it), morph targets and their ``weights`` channels,
JOINTS_n/WEIGHTS_n (float or normalised integers), quantized attributes
(``KHR_mesh_quantization``), Draco-compressed primitives (``KHR_draco_mesh_compression``,
decoded with DracoPy), STEP/LINEAR/CUBICSPLINE samplers, and the look: materials, textures,
samplers and images (bytes untouched), with the material and texture extensions that are
plain JSON. Skinned mesh nodes may be anywhere in the hierarchy (their own transforms are
ignored, as the glTF specification says).

:class:`GltfDocument` is the one place that parses and decodes glTF (the morph-target cache
reader uses it too). Everything it reads is checked before it is used: bad input raises
:class:`Skin2GltfError` ``"<file>: <JSON pointer>: <what is wrong>"``, never reads memory
outside a buffer and never allocates more than the data it points at.
"""

from __future__ import annotations

import base64
import gc
import json
import math
import re
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from .. import transforms
from ..errors import Skin2GltfError
from ..limits import DEFAULT, MAX_MAGNITUDE, Budget, Limits, check_magnitude, first_beyond
from ..rig import (
    INTERPOLATIONS,
    NEAR_AFFINE,
    PATH_WIDTH,
    Animation,
    Channel,
    Image,
    Mesh,
    MeshInfo,
    Rig,
    Scene,
    Skeleton,
    Skin,
    near_affine,
    with_exact_last_rows,
)
from ..skinning import rest_world
from .files import InputFileError, input_folder, read_confined, relative_name_problem
from .gltf_rules import KNOWN_PLACES

COMPONENT = {
    5120: np.dtype("i1"),
    5121: np.dtype("u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
COMPONENT_NAME = {5120: "BYTE", 5121: "UNSIGNED_BYTE", 5122: "SHORT", 5123: "UNSIGNED_SHORT",
                  5125: "UNSIGNED_INT", 5126: "FLOAT"}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 4, 5, 6

#: Accessor formats, as sets of (componentType, normalized), allowed for each use.
FLOAT_ONLY = frozenset({(5126, False)})
_SMALL_INTS = (5120, 5121, 5122, 5123)
_UNORM = frozenset({(5121, True), (5123, True)})
_ANY_NORM = frozenset((c, True) for c in _SMALL_INTS)
_ANY_SMALL_INT = frozenset((c, n) for c in _SMALL_INTS for n in (False, True))
_INDEX = frozenset({(5121, False), (5123, False), (5125, False)})
_JOINT = frozenset({(5121, False), (5123, False)})

#: The deepest nesting of arrays and objects read: glTF itself needs about 8 levels; passed-
#: through ``extras`` nested hundreds deep would exhaust Python's recursion when copied.
MAX_JSON_DEPTH = 64
#: The longest integer literal read as a number (2**64 has 20 digits); a longer one is
#: refused at its JSON pointer instead of reaching Python's int-string limit.
MAX_INT_DIGITS = 20

#: Required extensions this reader handles: the look and metadata (plain JSON, passed
#: through), quantized attributes and Draco primitives (decoded). Any other required extension
#: (meshopt, instancing, animation pointers, ...) changes what geometry or animation mean and
#: is refused rather than read as garbage.
DECODED_EXTENSIONS = frozenset({"KHR_mesh_quantization", "KHR_draco_mesh_compression"})
IGNORABLE_EXTENSIONS = frozenset({"KHR_lights_punctual", "KHR_xmp_json_ld", "KHR_xmp",
                                  "EXT_lights_image_based", "KHR_materials_variants",
                                  *DECODED_EXTENSIONS})
IGNORABLE_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_")
#: Extensions of the look that the output keeps (the decoded ones are written decoded).
KEPT_PREFIXES = IGNORABLE_PREFIXES
KEPT_EXTENSIONS = frozenset({"KHR_lights_punctual", "KHR_xmp_json_ld", "KHR_xmp",
                             "EXT_lights_image_based", "KHR_materials_variants"})

_TOP_ARRAYS = ("accessors", "animations", "buffers", "bufferViews", "meshes", "nodes", "skins",
               "materials", "textures", "samplers", "images", "cameras", "scenes",
               "extensionsUsed", "extensionsRequired")
_KIND_NAME = {list: "an array", dict: "an object", str: "a string", bool: "true or false"}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _format_name(ctype: int, normalized: bool) -> str:
    return COMPONENT_NAME[ctype] + (" normalized" if normalized else "")


class _Unreadable:
    """A JSON number this reader does not hold as a number: an integer literal of more than
    :data:`MAX_INT_DIGITS` digits, a float literal beyond float64 (``1e999``), or one of the
    non-standard ``NaN``/``Infinity`` constants. It is no ``int`` or ``float``, so no typed
    access accepts it; :func:`_check_json` refuses it at its JSON pointer."""

    __slots__ = ("text",)
    made = 0  # how many were ever made: a parse that made none holds none

    def __init__(self, text: str) -> None:
        self.text = text
        _Unreadable.made += 1


def _json_int(text: str) -> int | _Unreadable:
    return _Unreadable(text) if len(text.lstrip("-")) > MAX_INT_DIGITS else int(text)


def _json_float(text: str) -> float | _Unreadable:
    value = float(text)
    return value if math.isfinite(value) else _Unreadable(text)


#: A JSON escape of a UTF-16 surrogate (``\ud800`` to ``\udfff``): the only way a string
#: can hold a lone one (UTF-8 text cannot).
_SURROGATE_ESCAPE = re.compile(rb"\\u[dD][89a-fA-F]")


def _parse_json(path: Path, text: bytes) -> Any:
    """The JSON in ``text``, with every number and string checked (see :func:`_check_json`).

    Nesting is counted before parsing (:func:`_first_too_deep`); the tree is walked for bad
    numbers and strings only when parsing made an :class:`_Unreadable` or the text escapes a
    surrogate, so that a large valid file is not walked value by value (a second for 14 MB).
    The cyclic garbage collector is paused meanwhile: parsing allocates one container per
    JSON array and object, none of them garbage, and the collections those allocations set
    off traverse everything built so far, which made parsing (and so refusing) a JSON of a
    million small objects five times slower than the parse itself.
    """
    deep = _first_too_deep(text)
    if deep is not None:
        where = _path_to(text, *deep)
        if where is not None:
            raise Skin2GltfError(f"{path}: {_pointer(where[:MAX_JSON_DEPTH])}: nested deeper "
                                 f"than {MAX_JSON_DEPTH} levels")
    made = _Unreadable.made
    with _collector_paused():
        try:
            js = json.loads(text.decode("utf-8"), parse_int=_json_int,
                            parse_float=_json_float, parse_constant=_Unreadable)
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
            raise Skin2GltfError(f"{path}: not a glTF file: invalid JSON ({e})") from None
        if deep is not None or _Unreadable.made != made or _SURROGATE_ESCAPE.search(text):
            _check_json(path, js)
    return js


#: The bytes that matter to nesting: brackets and quotes (and backslashes, which may escape
#: a quote).
_MARKS = np.zeros(256, dtype=bool)
_MARKS[list(b'[]{}"')] = True
_ESCAPING = _MARKS.copy()
_ESCAPING[ord("\\")] = True
_NOT_ESCAPING = bytes(c for c in range(256) if not _ESCAPING[c])


def _first_too_deep(text: bytes) -> tuple[int, bytes] | None:
    """Where the first array or object of ``text`` nested deeper than
    :data:`MAX_JSON_DEPTH` opens, found without parsing: its byte offset, and the closing
    brackets of the arrays and objects open there (innermost first). None when there is none.

    Brackets are counted outside strings, whose quotes are those not escaped by an odd run of
    backslashes. Refusing deep nesting before :func:`json.loads` keeps the refusal linear and
    small: a 10 MB JSON of a few thousand objects each nested hundreds deep would otherwise be
    built whole (hundreds of megabytes of Python objects, seconds of work) only to be refused.
    The text is reduced to its brackets, quotes and backslashes by :meth:`bytes.translate`,
    one fast pass; when no quote follows a backslash there (so none does in the text: no quote
    is escaped), that is all it takes, else the text is read byte by byte with numpy. For text
    that is not valid JSON the answer may be wrong; :func:`_path_to` then finds no path, and
    parsing says what is wrong.
    """
    kind = np.frombuffer(text.translate(None, _NOT_ESCAPING), dtype=np.uint8)
    slash = kind == ord("\\")
    if not np.any(slash[:-1] & (kind[1:] == ord('"'))):
        found = _deep_mark(kind[~slash])
        if found is None:
            return None
        marks = np.flatnonzero(_MARKS[np.frombuffer(text, dtype=np.uint8)])
        return int(marks[found[0]]), found[1]
    data = np.frombuffer(text, dtype=np.uint8)
    at = np.flatnonzero(_ESCAPING[data])
    kind = data[at]
    slash = kind == ord("\\")
    slashes = at[slash]
    at, kind = at[~slash], kind[~slash]
    # Runs of backslashes: where each ends and how long it is; a quote right after an odd
    # run is escaped.
    if slashes.size:
        last = np.flatnonzero(np.diff(slashes) != 1)
        ends = slashes[np.r_[last, slashes.size - 1]]
        lengths = np.diff(np.r_[-1, last, slashes.size - 1])
        k = np.minimum(np.searchsorted(ends, at - 1), ends.size - 1)
        real = ~((kind == ord('"')) & (ends[k] == at - 1) & (lengths[k] % 2 == 1))
        at, kind = at[real], kind[real]
    found = _deep_mark(kind)
    return None if found is None else (int(at[found[0]]), found[1])


def _deep_mark(kind: np.ndarray) -> tuple[int, bytes] | None:
    """For the brackets and (unescaped) quotes of a text in order, ``kind`` (uint8): the index
    of the first bracket opened beyond :data:`MAX_JSON_DEPTH` outside strings and the closing
    brackets of those open there, innermost first; None when there is none."""
    quote = kind == ord('"')
    outside = np.flatnonzero(~quote & (np.cumsum(quote) % 2 == 0))
    if outside.size <= MAX_JSON_DEPTH + 1:
        return None
    opens = (kind[outside] == ord("[")) | (kind[outside] == ord("{"))
    depth = np.cumsum(np.where(opens, 1, -1))
    # The root opens at depth 1 with an empty path: a container whose path is longer than
    # MAX_JSON_DEPTH opens at depth MAX_JSON_DEPTH + 2.
    over = np.flatnonzero(depth > MAX_JSON_DEPTH + 1)
    if not over.size:
        return None
    k = int(over[0])
    # The containers open there: for each depth, the last opening bracket that reached it.
    openers = np.flatnonzero(opens[:k] & (depth[:k] >= 1))
    last = np.full(MAX_JSON_DEPTH + 2, -1)
    np.maximum.at(last, depth[openers], openers)
    if np.any(last[1:] < 0):
        return None
    closers = [b"]" if kind[outside[last[d]]] == ord("[") else b"}"
               for d in range(MAX_JSON_DEPTH + 1, 0, -1)]
    return int(outside[k]), b"".join(closers)


class _Pairs(list):
    """A JSON object as its (key, value) pairs in file order (duplicate keys kept)."""


def _path_to(text: bytes, offset: int, closers: bytes) -> tuple | None:
    """The JSON path of the value at byte ``offset`` of ``text``, found by parsing only the
    text before it, with a placeholder for that value and the open containers closed by
    ``closers``; None when that is not valid JSON."""
    try:
        with _collector_paused():
            tree = json.loads((text[:offset] + b"0" + closers).decode("utf-8"),
                              object_pairs_hook=_Pairs, parse_int=_json_int,
                              parse_float=_json_float, parse_constant=_Unreadable)
    except (ValueError, RecursionError):  # JSONDecodeError and UnicodeDecodeError among them
        return None
    where: list = []
    node: Any = tree
    while isinstance(node, list) and node:
        if isinstance(node, _Pairs):
            key, node = node[-1]
            where.append(key)
        else:
            where.append(len(node) - 1)
            node = node[-1]
    return tuple(where)


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause :mod:`gc`'s automatic collections (reference counting still frees memory)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _pointer(parts: tuple) -> str:
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def _check_json(path: Path, js: Any) -> None:
    """Refuse, at its JSON pointer, any number that is not a finite float64 or an integer of
    at most :data:`MAX_INT_DIGITS` digits, and any string or key that is not valid Unicode
    (a ``\\ud800`` escape makes a lone surrogate, which cannot be written back as UTF-8), and
    arrays and objects nested deeper than :data:`MAX_JSON_DEPTH`."""
    stack: list[tuple[Any, tuple]] = [(js, ())]
    while stack:
        obj, where = stack.pop()
        if len(where) > MAX_JSON_DEPTH and isinstance(obj, (dict, list)):
            raise Skin2GltfError(f"{path}: {_pointer(where[:MAX_JSON_DEPTH])}: nested deeper "
                                 f"than {MAX_JSON_DEPTH} levels")
        if isinstance(obj, dict):
            for key, value in obj.items():
                if not _is_unicode(key):
                    raise Skin2GltfError(f"{path}: {_pointer(where)}: a key is not valid "
                                         "Unicode (it holds a lone surrogate)")
                if isinstance(value, (dict, list, str, _Unreadable)):
                    stack.append((value, (*where, key)))
        elif isinstance(obj, list):
            stack.extend((v, (*where, k)) for k, v in enumerate(obj)
                         if isinstance(v, (dict, list, str, _Unreadable)))
        elif isinstance(obj, str):
            if not _is_unicode(obj):
                raise Skin2GltfError(f"{path}: {_pointer(where)}: is not valid Unicode (it "
                                     "holds a lone surrogate)")
        else:
            shown = obj.text if len(obj.text) <= 24 else f"{obj.text[:12]}...({len(obj.text)} " \
                "characters)"
            raise Skin2GltfError(f"{path}: {_pointer(where)}: the number {shown} is out of "
                                 "range")


def _is_unicode(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


#: Elements checked at a time when a refused array is searched for its first bad value.
_PIECE = 1 << 16


class GltfDocument:
    """A parsed glTF JSON with its buffers; checked access to its objects and accessors.

    Every method that finds something wrong raises :class:`Skin2GltfError` naming the file
    and the JSON pointer at fault.
    """

    def __init__(self, path: str | Path, limits: Limits = DEFAULT,
                 allow_outside: bool = False) -> None:
        self.path = path = Path(path)
        # External buffers and images are read only from here (by real path) unless
        # ``allow_outside``, and only if they are regular files.
        self.folder = input_folder(path)
        self.allow_outside = allow_outside
        try:
            raw = path.read_bytes()
        except OSError as e:
            raise Skin2GltfError(f"{path}: cannot read: {e.strerror or e}") from None
        self.budget = Budget(limits, len(raw))
        glb_bin = None
        if raw[:4] == b"glTF":
            text, glb_bin = self._split_glb(raw)
        else:
            text = raw
        self.js = _parse_json(path, text)
        if not isinstance(self.js, dict):
            raise Skin2GltfError(f"{path}: not a glTF file: the JSON is not an object")
        version = str(self.get("", "asset", dict).get("version", ""))
        if not version.startswith("2."):
            raise Skin2GltfError(f"{path}: /asset/version: {version!r} is not glTF 2.x")
        for key in _TOP_ARRAYS:
            self.array(key)
        self.glb_bin = glb_bin
        self._buffers: dict[int, memoryview] = {}
        self.extensions = self._check_extensions()

    def fail(self, pointer: str, what: str) -> Skin2GltfError:
        """The error to raise for ``pointer``: ``"<file>: <pointer>: <what>"``."""
        return Skin2GltfError(f"{self.path}: {pointer}: {what}")

    def charge(self, kind: str, amount: int, pointer: str) -> None:
        """Count ``amount`` of ``kind`` against the limits (see :class:`~skin2gltf.limits.Budget`)
        before allocating it; the error names ``pointer``."""
        self.budget.charge(kind, amount, f"{self.path}: {pointer}")

    def bounded(self, values: np.ndarray, pointer: str, what: str = "a value") -> np.ndarray:
        """``values``, checked to be finite and within ±:data:`MAX_MAGNITUDE`.

        The check allocates nothing of the size of ``values`` (their least and greatest,
        which are NaN when any is), so that checking an array does not take more memory than
        the array; only a refused one is searched, a piece at a time, for the message.
        """
        lo, hi = values.min(), values.max()
        if -MAX_MAGNITUDE <= lo and hi <= MAX_MAGNITUDE:
            return values
        flat = values.reshape(-1)
        for start in range(0, flat.size, _PIECE):
            if not np.all(np.isfinite(flat[start:start + _PIECE])):
                raise self.fail(pointer, "holds NaN or infinity")
        for start in range(0, flat.size, _PIECE):
            check_magnitude(flat[start:start + _PIECE], f"{self.path}: {pointer}", what)
        return values

    def _split_glb(self, raw: bytes) -> tuple[bytes, bytes | None]:
        if len(raw) < 20:
            raise Skin2GltfError(f"{self.path}: truncated GLB header")
        _, version, length = struct.unpack_from("<4sII", raw, 0)
        if version != 2:
            raise Skin2GltfError(f"{self.path}: GLB version {version} is not 2")
        if length > len(raw):
            raise Skin2GltfError(f"{self.path}: GLB length {length} is past the end of the file")
        pos, text, binary = 12, None, None
        while pos + 8 <= length:
            size, kind = struct.unpack_from("<I4s", raw, pos)
            pos += 8
            if pos + size > length:
                raise Skin2GltfError(f"{self.path}: GLB chunk {kind!r} runs past the file end")
            chunk = raw[pos : pos + size]
            if kind == b"JSON" and text is None:
                text = chunk
            elif kind == b"BIN\0" and binary is None:
                binary = chunk
            pos += size
        if text is None:
            raise Skin2GltfError(f"{self.path}: GLB has no JSON chunk")
        return text, binary

    def _check_extensions(self) -> set[str]:
        required = self.array("extensionsRequired")
        for k, name in enumerate(required):
            if not isinstance(name, str):
                raise self.fail(f"/extensionsRequired/{k}", "expected a string")
            if name not in IGNORABLE_EXTENSIONS and not name.startswith(IGNORABLE_PREFIXES):
                raise self.fail(f"/extensionsRequired/{k}", f"extension {name!r} is not supported")
        return {n for n in self.array("extensionsUsed") + required if isinstance(n, str)}

    # ---- JSON access ---------------------------------------------------------------------

    def array(self, key: str) -> list:
        """The top-level array ``key`` (empty when absent)."""
        value = self.js.get(key, [])
        if not isinstance(value, list):
            raise self.fail(f"/{key}", "expected an array")
        return value

    def get(self, pointer: str, key: str, kind: type, default: Any = None) -> Any:
        """``key`` of the object at ``pointer`` ("" for the root), checked to be a ``kind``."""
        obj = self.js if not pointer else self.at(pointer)
        value = obj.get(key, default if default is not None else kind())
        if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
            raise self.fail(f"{pointer}/{key}", f"expected {_KIND_NAME.get(kind, kind.__name__)}")
        return value

    def at(self, pointer: str) -> dict:
        """The object at ``pointer``."""
        obj: Any = self.js
        for p in pointer.strip("/").split("/"):
            if isinstance(obj, list):
                if not p.isdigit() or int(p) >= len(obj):
                    raise self.fail(pointer, "does not exist")
                obj = obj[int(p)]
            elif isinstance(obj, dict) and p in obj:
                obj = obj[p]
            else:
                raise self.fail(pointer, "does not exist")
        if not isinstance(obj, dict):
            raise self.fail(pointer, "is not an object")
        return obj

    def integer(self, pointer: str, key: str, default: int | None = None, minimum: int = 0) -> int:
        """``key`` of the object at ``pointer``: an integer (not a boolean) >= ``minimum``."""
        obj = self.at(pointer)
        if key not in obj:
            if default is None:
                raise self.fail(pointer, f"has no {key!r}")
            return default
        value = obj[key]
        if not _is_int(value) or value < minimum:
            raise self.fail(f"{pointer}/{key}", f"{value!r} is not an integer >= {minimum}")
        return value

    def index(self, pointer: str, key: str, collection: str, required: bool = True) -> int | None:
        """``key`` of the object at ``pointer``: a valid index into the top-level ``collection``."""
        obj = self.at(pointer)
        if key not in obj:
            if required:
                raise self.fail(pointer, f"has no {key!r}")
            return None
        return self.check_index(f"{pointer}/{key}", obj[key], len(self.array(collection)),
                                collection)

    def check_index(self, pointer: str, value: Any, n: int, what: str) -> int:
        """``value`` (found at ``pointer``) as an index below ``n`` into ``what``."""
        if not _is_int(value) or not 0 <= value < n:
            raise self.fail(pointer, f"{value!r} is not a valid {what} index")
        return value

    # ---- binary data -----------------------------------------------------------------------

    def buffer(self, i: int) -> memoryview:
        """Buffer ``i``'s bytes, exactly its ``byteLength`` long."""
        if i in self._buffers:
            return self._buffers[i]
        pointer = f"/buffers/{i}"
        b = self.at(pointer)
        length = self.integer(pointer, "byteLength", minimum=1)
        ext = b.get("extensions")
        if isinstance(ext, dict) and any(isinstance(e, dict) and e.get("fallback")
                                         for k, e in ext.items() if "meshopt" in k):
            # Only meshopt-compressed views point here: there is no data to read.
            raise self.fail(f"{pointer}/extensions", "is a meshopt fallback buffer without "
                            "data; meshopt compression is not supported")
        uri = b.get("uri")
        if uri is None:
            if self.glb_bin is None or i != 0:
                raise self.fail(pointer, "has no uri and there is no GLB binary chunk")
            data = self.glb_bin
        elif not isinstance(uri, str):
            raise self.fail(f"{pointer}/uri", "expected a string")
        else:
            data, _ = self.uri_data(pointer, uri, length)
        if len(data) < length:
            raise self.fail(pointer, f"holds {len(data)} bytes, fewer than byteLength {length}")
        self._buffers[i] = memoryview(data)[:length]
        return self._buffers[i]

    def uri_data(self, pointer: str, uri: str, length: int | None = None
                 ) -> tuple[bytes, str | None]:
        """The bytes a buffer's or image's ``uri`` (at ``pointer``) holds: a base64 data URI,
        or a file beside this one (at most ``length`` bytes); and a data URI's MIME type."""
        if not uri.startswith("data:"):
            return self._external(pointer, uri, length), None
        head, _, payload = uri.partition(",")
        if not head.endswith(";base64"):
            raise self.fail(f"{pointer}/uri", "only base64 data URIs are supported")
        try:
            data = base64.b64decode(payload, validate=True)
        except ValueError:
            raise self.fail(f"{pointer}/uri", "invalid base64 data") from None
        return data, head[5:].split(";")[0] or None

    def _external(self, pointer: str, uri: str, length: int | None = None) -> bytes:
        """The bytes of the file ``uri`` names beside this one (at most ``length``)."""
        target = self.path.parent / self._relative_path(f"{pointer}/uri", uri)
        try:
            # Never more than the file holds (read(n) allocates n bytes up front, and n is the
            # byteLength, which may be anything up to 20 digits); never a FIFO or a device.
            data = read_confined(target, self.folder, self.allow_outside, length)
        except InputFileError as e:
            if e.strerror is not None:
                raise self.fail(f"{pointer}/uri", f"cannot read {ascii(str(target))[1:-1]}: "
                                f"{e.strerror}") from None
            raise self.fail(f"{pointer}/uri", f"{ascii(uri[:80])} {e}") from None
        self.budget.read(len(data))
        return data

    def _relative_path(self, pointer: str, uri: str) -> str:
        """``uri`` percent-decoded, checked to name a file in this file's folder or below.

        Refused before the file system sees it: invalid percent-encoded UTF-8, NUL and other
        control characters, lone surrogates, over-long names, schemes (``http:``, ``C:``),
        absolute paths and ``..``.
        """
        shown = ascii(uri[:80])
        try:
            name = unquote(uri, errors="strict")
        except UnicodeError:
            raise self.fail(pointer, f"{shown} is not UTF-8 once percent-decoded") from None
        problem = relative_name_problem(name)
        if problem == "only relative paths are read":
            problem = "only relative paths and data: URIs are read"
        if problem is not None:
            raise self.fail(pointer, f"{shown}{':' if problem.startswith('only') else ''} "
                            f"{problem}")
        return name

    def view(self, v: int) -> tuple[memoryview, int, int, int | None]:
        """Buffer view ``v``: (its buffer, byteOffset, byteLength, byteStride or None)."""
        vp = f"/bufferViews/{v}"
        view = self.at(vp)
        b = self.index(vp, "buffer", "buffers")
        offset = self.integer(vp, "byteOffset", default=0)
        length = self.integer(vp, "byteLength", minimum=1)
        stride = None
        if "byteStride" in view:
            stride = self.integer(vp, "byteStride", minimum=4)
            if stride > 252 or stride % 4:
                raise self.fail(f"{vp}/byteStride", f"{stride} is not a multiple of 4 from 4 "
                                "to 252")
        buf = self.buffer(b)
        if offset + length > len(buf):
            raise self.fail(vp, f"bytes {offset} to {offset + length} reach past the end of "
                            f"buffer {b} ({len(buf)} bytes)")
        return buf, offset, length, stride

    def accessor(self, i: int, where: str, types: tuple[str, ...],
                 formats: frozenset[tuple[int, bool]]) -> np.ndarray:
        """Decode accessor ``i``, referenced at ``where``, to a (count, width) array.

        ``types`` and ``formats`` ((componentType, normalized) pairs) are what that use allows.
        Floats and normalised integers give float64 (normalised as glTF says), other integers
        int64 (raw values, as quantized positions are). Everything is bounds-checked before
        anything is allocated.
        """
        pointer = f"/accessors/{i}"
        a = self.at(pointer)
        ctype = a.get("componentType")
        if not _is_int(ctype) or ctype not in COMPONENT:
            raise self.fail(f"{pointer}/componentType", f"{ctype!r} is not a component type")
        kind = a.get("type")
        if not isinstance(kind, str) or kind not in WIDTH:
            raise self.fail(f"{pointer}/type", f"{kind!r} is not an accessor type")
        normalized = a.get("normalized", False)
        if not isinstance(normalized, bool):
            raise self.fail(f"{pointer}/normalized", "expected true or false")
        if normalized and ctype in (5125, 5126):
            raise self.fail(f"{pointer}/normalized", f"{COMPONENT_NAME[ctype]} cannot be "
                            "normalized")
        if kind not in types or (ctype, normalized) not in formats:
            allowed = ", ".join(_format_name(c, n) for c, n in sorted(formats))
            raise self.fail(where, f"accessor {i} is {_format_name(ctype, normalized)} {kind}; "
                            f"expected {' or '.join(types)} of {allowed}")
        count = self.integer(pointer, "count", minimum=1)
        dt, width = COMPONENT[ctype], WIDTH[kind]
        if kind in ("MAT2", "MAT3") and dt.itemsize < 4:
            raise self.fail(pointer, "padded small-component matrices are not supported")
        elem = dt.itemsize * width

        rows = None
        if "bufferView" in a:
            v = self.index(pointer, "bufferView", "bufferViews")
            buf, v_off, v_len, stride = self.view(v)
            if stride is not None and stride < elem:
                raise self.fail(f"/bufferViews/{v}/byteStride", f"{stride} is less than the "
                                f"{elem} bytes of an element of accessor {i}")
            stride = stride or elem
            off = self.integer(pointer, "byteOffset", default=0)
            if off % dt.itemsize or (v_off + off) % dt.itemsize:
                raise self.fail(f"{pointer}/byteOffset", f"{off} (at byte {v_off + off} of the "
                                f"buffer) is not a multiple of the {dt.itemsize}-byte component")
            end = off + stride * (count - 1) + elem
            if end > v_len:
                raise self.fail(pointer, f"reaches past the end of buffer view {v} ({end} > "
                                f"{v_len} bytes)")
            if stride == elem:  # tightly packed: read in place
                rows = np.frombuffer(buf, dtype=dt, count=count * width, offset=v_off + off)
            else:
                rows = np.ndarray((count, elem), dtype=np.uint8, buffer=buf,
                                  offset=v_off + off, strides=(stride, 1))
        # Decoded to float64 or int64: charged before anything is allocated, so that a
        # buffer-less accessor (all zeros) cannot ask for gigabytes from a few bytes of JSON.
        # The decoded array is all the memory decoding takes (no copy in the component type
        # first, no temporaries of its size in the checks), so the charge is what is used.
        self.charge("decoded_bytes", count * width * 8, f"{pointer}/count")

        sparse = None
        if "sparse" in a:
            sp = f"{pointer}/sparse"
            self.at(sp)
            n = self.integer(sp, "count", minimum=1)
            if n > count:
                raise self.fail(f"{sp}/count", f"{n} is more than the accessor's count {count}")
            idx = self._sparse_part(f"{sp}/indices", n, 1, None).reshape(-1).astype(np.int64)
            if np.any(np.diff(idx) <= 0):
                raise self.fail(f"{sp}/indices", "are not strictly increasing")
            if idx[-1] >= count:
                raise self.fail(f"{sp}/indices", f"index {int(idx[-1])} is not below the "
                                f"accessor's count {count}")
            sparse = idx, self._sparse_part(f"{sp}/values", n, width, dt)

        if rows is None:  # all zeros, made in the decoded type directly
            out = np.zeros((count, width), dtype=np.float64 if dt.kind == "f" or normalized
                           else np.int64)
            if sparse is not None:
                out[sparse[0]] = self._decoded(sparse[1], dt, normalized, pointer)
            return out
        if rows.dtype == np.uint8:  # strided: gathered into place
            rows = np.ascontiguousarray(rows).view(dt)
        out = rows.reshape(count, width)
        if sparse is not None:
            out = out.copy()
            out[sparse[0]] = sparse[1]
        return self._decoded(out, dt, normalized, pointer)

    def _decoded(self, out: np.ndarray, dt: np.dtype, normalized: bool,
                 pointer: str) -> np.ndarray:
        """Values of component type ``dt`` as float64 (floats, checked; normalised integers,
        as glTF says) or int64 (other integers, raw), in one new array."""
        if dt.kind == "f":
            with np.errstate(invalid="ignore"):  # a signalling NaN's payload
                result = out.astype(np.float64)
            return self.bounded(result, pointer)
        if normalized:
            result = out.astype(np.float64)
            result /= float(np.iinfo(dt).max)
            return np.maximum(result, -1.0, out=result)
        return out.astype(np.int64)

    def _sparse_part(self, pointer: str, n: int, width: int, dt: np.dtype | None) -> np.ndarray:
        spec = self.at(pointer)
        if dt is None:
            ctype = spec.get("componentType")
            if not _is_int(ctype) or ctype not in (5121, 5123, 5125):
                raise self.fail(f"{pointer}/componentType", f"{ctype!r} is not UNSIGNED_BYTE, "
                                "UNSIGNED_SHORT or UNSIGNED_INT")
            dt = COMPONENT[ctype]
        v = self.index(pointer, "bufferView", "bufferViews")
        buf, v_off, v_len, stride = self.view(v)
        if stride is not None:
            raise self.fail(f"/bufferViews/{v}/byteStride", "a sparse accessor's buffer view "
                            "must not have byteStride")
        off = self.integer(pointer, "byteOffset", default=0)
        if off % dt.itemsize or (v_off + off) % dt.itemsize:
            raise self.fail(f"{pointer}/byteOffset", f"{off} is not a multiple of the "
                            f"{dt.itemsize}-byte component")
        if off + n * width * dt.itemsize > v_len:
            raise self.fail(pointer, f"reaches past the end of buffer view {v}")
        return np.frombuffer(buf, dtype=dt, count=n * width, offset=v_off + off).reshape(n, width)


def _numbers(doc: GltfDocument, pointer: str, value: Any, n: int) -> np.ndarray:
    # A node's few numbers are checked in Python first: numpy's per-call cost, paid for each
    # of a million nodes, is what made large hierarchies slow. Anything doubtful takes the
    # checked road below, which names what is wrong.
    try:
        if (isinstance(value, list) and len(value) == n
                and all(type(x) is float or type(x) is int for x in value)
                and all(-MAX_MAGNITUDE <= x <= MAX_MAGNITUDE for x in value)):
            return np.array(value, dtype=np.float64)
    except OverflowError:
        pass
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
        raise doc.fail(pointer, f"expected {n} numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except OverflowError:
        arr = np.full(n, np.inf)
    if not np.all(np.isfinite(arr)):
        raise doc.fail(pointer, f"expected {n} finite numbers")
    return doc.bounded(arr, pointer)


def _local_trs(doc: GltfDocument, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pointer = f"/nodes/{i}"
    node = doc.at(pointer)
    if "matrix" in node:
        m = _numbers(doc, f"{pointer}/matrix", node["matrix"], 16).reshape(4, 4).T
        t, r, s = transforms.trs_from_matrix(m)
        size = max(1.0, float(np.abs(m[:3, :3]).max()))
        projects = np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-6
        # With a zero scale the rotation is not recoverable, and not needed either.
        if projects or np.abs(s).min() > 1e-9 * size and np.abs(
            transforms.matrix_from_trs(t, r, s)[:3, :3] - m[:3, :3]
        ).max() > 1e-3 * size:
            raise doc.fail(f"{pointer}/matrix", "is not a translation, rotation and scale (it "
                           "shears or projects)")
        return t, r, s
    out = []
    for key, default in (("translation", [0, 0, 0]), ("rotation", [0, 0, 0, 1]),
                         ("scale", [1, 1, 1])):
        out.append(_numbers(doc, f"{pointer}/{key}", node.get(key, default), len(default)))
    return out[0], out[1], out[2]


def _triangles(doc: GltfDocument, pointer: str, prim: dict, mode: int,
               vertex_count: int) -> np.ndarray:
    if "indices" in prim:
        i = doc.index(pointer, "indices", "accessors")
        idx = doc.accessor(i, f"{pointer}/indices", ("SCALAR",), _INDEX).reshape(-1)
    else:
        idx = np.arange(vertex_count, dtype=np.int64)
    if idx.size and idx.max() >= vertex_count:
        raise doc.fail(f"{pointer}/indices", f"an index is not below the vertex count "
                       f"{vertex_count}")
    if mode == TRIANGLES:
        if idx.size % 3:
            where = f"{pointer}/indices" if "indices" in prim else f"{pointer}/attributes"
            raise doc.fail(where, f"{idx.size} {'indices' if 'indices' in prim else 'vertices'}"
                           " do not make whole triangles")
        return idx.reshape(-1, 3)
    if mode == TRIANGLE_STRIP:
        k = np.arange(max(idx.size - 2, 0))
        odd = k % 2 == 1
        a, b = idx[k], idx[k + 1]
        return np.column_stack([np.where(odd, b, a), np.where(odd, a, b), idx[k + 2]])
    return np.column_stack([np.full(max(idx.size - 2, 0), idx[0] if idx.size else 0),
                            idx[1:-1], idx[2:]]).astype(np.int64)


def _check_acyclic(doc: GltfDocument, parent: list[int]) -> None:
    state = [0] * len(parent)  # 0 unseen, 1 on the current path up, 2 reaches a root
    for i in range(len(parent)):
        path = []
        j = i
        while j >= 0 and state[j] == 0:
            state[j] = 1
            path.append(j)
            j = parent[j]
        if j >= 0 and state[j] == 1:
            raise doc.fail(f"/nodes/{j}/children", f"child {path[-1]} is also an ancestor of "
                           f"node {j}: the node hierarchy has a cycle")
        for p in path:
            state[p] = 2


def _skin_joints(doc: GltfDocument, s: int, node_count: int) -> list[int]:
    sp = f"/skins/{s}"
    joints = doc.get(sp, "joints", list)
    if not joints:
        raise doc.fail(f"{sp}/joints", "is empty")
    doc.charge("joints", len(joints), f"{sp}/joints")
    seen: dict[int, int] = {}
    for k, j in enumerate(joints):
        doc.check_index(f"{sp}/joints/{k}", j, node_count, "nodes")
        if j in seen:
            raise doc.fail(f"{sp}/joints/{k}", f"node {j} is already joint {seen[j]}")
        seen[j] = k
    return joints


def _inverse_binds(doc: GltfDocument, s: int, n: int) -> np.ndarray | None:
    """(n, 4, 4) inverse bind matrices of skin ``s``, None when it has none."""
    sp = f"/skins/{s}"
    i = doc.index(sp, "inverseBindMatrices", "accessors", required=False)
    if i is None:
        return None
    where = f"{sp}/inverseBindMatrices"
    m = doc.accessor(i, where, ("MAT4",), FLOAT_ONLY)
    if m.shape[0] < n:
        raise doc.fail(where, f"accessor {i} holds {m.shape[0]} MAT4 for {n} joints")
    return np.swapaxes(m[:n].reshape(-1, 4, 4), 1, 2)  # glTF is column-major


def _invalid_binds(ibm: np.ndarray) -> np.ndarray:
    """(J,) True where an inverse bind matrix breaks glTF's rule: its last row is not
    0 0 0 1 (the validator's ACCESSOR_INVALID_IBM), or it cannot be inverted."""
    size = np.maximum(1.0, np.abs(ibm[:, :3, :3]).max(axis=(1, 2)))
    last = np.abs(ibm[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > 1e-5 * size
    det = np.abs(np.linalg.det(ibm[:, :3, :3]))
    return last | (det <= 1e-12 * size**3)


def _node_order(doc: GltfDocument, parent: list[int]) -> list[int]:
    """Every node, parents before children: roots in file order, each tree depth first."""
    order: list[int] = []
    stack = [n for n in range(len(parent)) if parent[n] < 0][::-1]
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(reversed(doc.get(f"/nodes/{n}", "children", list)))
    return order


_NODE_PASS = ("camera", "extras", "extensions", "weights")


def read_gltf(path: str | Path, limits: Limits = DEFAULT, allow_outside: bool = False) -> Rig:
    """Read a ``.gltf`` or ``.glb`` into a :class:`Rig` (already Y-up, as glTF is).

    Everything a viewer shows is kept: every node (parents before children; names, cameras
    and extras carried in :attr:`Rig.scene`), every skin, every primitive of every mesh
    (skinned by its node's skin, or rigid on its node), morph targets and ``weights``
    channels, materials, textures, samplers and images. What cannot be kept (animation
    pointers, points and lines) is said in ``rig.notes``; what breaks a glTF rule and is
    repaired (inverse bind matrices, unnormalised weights) in ``rig.repairs``.

    What the file asks for is counted against ``limits`` (:mod:`skin2gltf.limits`) before it
    is allocated, and every number is checked to be finite and within ±1e12. External buffers
    and images are read only if they are regular files whose real path (symbolic links
    resolved) is inside the file's folder; ``allow_outside`` lets links lead elsewhere.
    """
    path = Path(path)
    doc = GltfDocument(path, limits, allow_outside)
    nodes = doc.array("nodes")
    n_nodes = len(nodes)
    doc.charge("nodes", n_nodes, "/nodes")
    parent = [-1] * n_nodes
    for i in range(n_nodes):
        doc.at(f"/nodes/{i}")
        for k, c in enumerate(doc.get(f"/nodes/{i}", "children", list)):
            doc.check_index(f"/nodes/{i}/children/{k}", c, n_nodes, "nodes")
            if parent[c] >= 0:
                raise doc.fail(f"/nodes/{c}", "has more than one parent")
            parent[c] = i
    _check_acyclic(doc, parent)
    notes: list[str] = []
    repairs: list[str] = []

    order = _node_order(doc, parent)
    ours = {g_i: k for k, g_i in enumerate(order)}
    trs = [_local_trs(doc, n) for n in order]
    names = [str(nodes[n]["name"]) if isinstance(nodes[n].get("name"), str) else ""
             for n in order]
    skeleton = Skeleton(
        names=names,
        parents=[ours[parent[n]] if parent[n] >= 0 else -1 for n in order],
        translations=[t for t, _, _ in trs],
        rotations=[r for _, r, _ in trs],
        scales=[s for _, _, s in trs],
    )
    _check_rest_world(doc, skeleton, order)
    skins = _skins(doc, skeleton, ours, repairs)
    scene = _look(doc)
    scene.nodes = {ours[n]: {k: nodes[n][k] for k in _NODE_PASS if k in nodes[n]}
                   for n in range(n_nodes) if any(k in nodes[n] for k in _NODE_PASS)}
    for n, props in scene.nodes.items():
        if "camera" in props:
            doc.check_index(f"/nodes/{order[n]}/camera", props["camera"], len(scene.cameras),
                            "cameras")

    meshes: list[Mesh] = []
    morph_counts: dict[int, int] = {}
    decoded = _PrimitiveCache(doc, notes, repairs)
    for i in range(n_nodes):
        node = nodes[i]
        if "mesh" not in node:
            if "skin" in node:
                doc.index(f"/nodes/{i}", "skin", "skins")
                notes.append(f"/nodes/{i}: has a skin but no mesh; the skin is kept")
            continue
        mi = doc.index(f"/nodes/{i}", "mesh", "meshes")
        si = doc.index(f"/nodes/{i}", "skin", "skins", required=False)
        mp = f"/meshes/{mi}"
        prims = doc.get(mp, "primitives", list)
        if not prims:
            raise doc.fail(f"{mp}/primitives", "is empty")
        weights = _default_weights(doc, i, mi)
        base = str(doc.at(mp).get("name") or node.get("name") or f"mesh_{mi}")
        joint_count = None if si is None else skins[si].joints.shape[0]
        for pi in range(len(prims)):
            pp = f"{mp}/primitives/{pi}"
            m = decoded(pp, base if len(prims) == 1 else f"{base}_{pi}", joint_count)
            if m is None:
                continue
            m.skin, m.node, m.group = si, ours[i], mi
            if m.material is not None:
                doc.check_index(f"{pp}/material", m.material, len(scene.materials),
                                "materials")
            if m.targets:
                m.morph_weights = _fit_weights(weights, len(m.targets))
                morph_counts[ours[i]] = max(morph_counts.get(ours[i], 0), len(m.targets))
            meshes.append(m)
    if not meshes and not skins:
        notes.append("no meshes and no skins: a skeleton or a scene of empty nodes")
    _renormalise_weights(meshes, repairs)

    animations = [_animation(doc, ai, ours, morph_counts, notes)
                  for ai in range(len(doc.array("animations")))]
    rig = Rig(path.stem, skeleton, skins, meshes, animations, notes, scene=scene,
              repairs=repairs)
    _keep_extensions(rig)
    return rig


def extension_kept(name: str, kind: str) -> bool:
    """Whether an extension object ``name`` on an object of ``kind`` (``root``, ``scene``,
    ``node``, ``material``, ``textureInfo``, ``texture``, ``primitive``, ...) is carried over:
    an extension of the look or metadata this tool keeps, at a place glTF allows it."""
    if name not in KEPT_EXTENSIONS and not name.startswith(KEPT_PREFIXES):
        return False
    places = KNOWN_PLACES.get(name)
    if places is None and name.startswith("KHR_materials_"):
        places = {"material"}
    return places is None or kind in places


def _kept_json(value: Any, kind: str, dropped: dict[str, set[str]]) -> Any:
    """``value`` (a glTF object of ``kind``) with only the extension objects that
    :func:`extension_kept` keeps, at every depth (``extras`` untouched); what is left out is
    added to ``dropped`` (extension name -> kinds of object it stood on)."""
    if isinstance(value, list):
        return [_kept_json(v, "other", dropped) for v in value]
    if not isinstance(value, dict):
        return value
    out = {}
    for key, v in value.items():
        if key == "extras":
            out[key] = v
        elif key == "extensions" and isinstance(v, dict):
            ext = {}
            for name, obj in v.items():
                if extension_kept(name, kind):
                    ext[name] = _kept_json(obj, "other", dropped)
                else:
                    dropped.setdefault(name, set()).add(kind)
            if ext:
                out[key] = ext
        else:
            inner = "textureInfo" if key.endswith("Texture") and isinstance(v, dict) else "other"
            out[key] = _kept_json(v, inner, dropped)
    return out


def _keep_extensions(rig: Rig) -> None:
    """Leave out of ``rig`` the extension objects the output would not declare (an extension
    it does not carry over, such as the draft ``KHR_lights`` of 3ds Max exports, or one at a
    place glTF does not allow): written undeclared, each is a validator error
    (UNDECLARED_EXTENSION). One note per extension says what was dropped and where."""
    sc = rig.scene
    dropped: dict[str, set[str]] = {}
    root = sc.extras.get("root_extensions")
    scene_extras = {k: v for k, v in sc.extras.items() if k != "root_extensions"}
    sc.extras = _kept_json(scene_extras, "scene", dropped)
    if root:
        kept_root = _kept_json({"extensions": root}, "root", dropped).get("extensions")
        if kept_root:
            sc.extras["root_extensions"] = kept_root
    sc.nodes = {j: _kept_json(props, "node", dropped) for j, props in sc.nodes.items()}
    for key, kind in (("materials", "material"), ("textures", "texture"),
                      ("samplers", "sampler"), ("cameras", "camera")):
        setattr(sc, key, [_kept_json(o, kind, dropped) for o in getattr(sc, key)])
    for items, kind in ((sc.images, "image"), (sc.meshes, "mesh"), (rig.meshes, "primitive"),
                        (rig.skins, "skin"), (rig.animations, "animation")):
        for item in items:
            item.extras = _kept_json(item.extras, kind, dropped)
    for name in sorted(dropped):
        where = ", ".join(sorted(k if k != "other" else "nested objects" for k in dropped[name]))
        rig.notes.append(f"extension {name} is not carried over: its objects on the {where} "
                         "are left out")


class _PrimitiveCache:
    """Decodes each primitive once, however many nodes place its mesh (or however often a
    mesh lists it, under whatever name): every further instance is a shallow copy sharing the
    arrays, renamed, charged to the limits again (it is written again) and given the notes and
    repairs again."""

    def __init__(self, doc: GltfDocument, notes: list[str], repairs: list[str]) -> None:
        self.doc, self.notes, self.repairs = doc, notes, repairs
        self.seen: dict[tuple, tuple[str, Mesh | None, dict[str, int], list[str], list[str]]] = {}

    def __call__(self, pp: str, name: str, joint_count: int | None) -> Mesh | None:
        import copy

        doc = self.doc
        prim = doc.at(pp)
        # The material is the instance's own; everything else makes the arrays.
        key = (json.dumps({k: v for k, v in prim.items() if k != "material"}, sort_keys=True,
                          default=str), joint_count)
        if key in self.seen:
            first, mesh, cost, notes, repairs = self.seen[key]
            for kind, amount in cost.items():
                doc.charge(kind, amount, pp)
            self.notes.extend(n.replace(first, pp) for n in notes)
            self.repairs.extend(n.replace(first, pp) for n in repairs)
            if mesh is None:
                return None
            again = copy.copy(mesh)
            again.name, again.material = name, _material(doc, pp, prim)
            return again
        before = dict(doc.budget.used)
        n_notes, n_repairs = len(self.notes), len(self.repairs)
        mesh = _primitive(doc, pp, name, joint_count, self.notes, self.repairs)
        cost = {k: v - before[k] for k, v in doc.budget.used.items() if v != before[k]}
        self.seen[key] = (pp, mesh, cost, self.notes[n_notes:], self.repairs[n_repairs:])
        return copy.copy(mesh)


def _check_rest_world(doc: GltfDocument, skeleton: Skeleton, order: list[int]) -> None:
    """Refuse a hierarchy whose rest-pose world transforms compose beyond ±1e12 (each local
    transform is within it, but a chain of large scales multiplies)."""
    from ..skinning import rest_world

    if not order:
        return
    with np.errstate(all="ignore"):
        k = first_beyond(rest_world(skeleton))
    if k is not None:
        raise doc.fail(f"/nodes/{order[k]}", "its transform and its ancestors' compose to a "
                       f"world transform beyond ±{MAX_MAGNITUDE:g}")


def _repaired_binds(doc: GltfDocument, world: np.ndarray, where: str) -> np.ndarray:
    """Inverse bind matrices recomputed from rest world transforms (J, 4, 4), refused when a
    world transform is singular (a zero scale) or its inverse goes beyond ±1e12."""
    size = np.maximum(1.0, np.abs(world[:, :3, :3]).max(axis=(1, 2)))
    with np.errstate(all="ignore"):
        singular = np.abs(np.linalg.det(world[:, :3, :3])) <= 1e-12 * size**3
        if not np.any(singular):
            ibm = transforms.invert(world)
            if np.all(np.abs(ibm) <= MAX_MAGNITUDE):
                return ibm
    raise doc.fail(where, "broke glTF's rule and cannot be recomputed from the rest pose: a "
                   f"joint's rest transform is singular or its inverse is beyond "
                   f"±{MAX_MAGNITUDE:g}")


def _default_weights(doc: GltfDocument, node: int, mesh: int) -> list[float] | None:
    for pointer, obj in ((f"/nodes/{node}", doc.at(f"/nodes/{node}")),
                         (f"/meshes/{mesh}", doc.at(f"/meshes/{mesh}"))):
        if "weights" in obj:
            w = obj["weights"]
            if not isinstance(w, list):
                raise doc.fail(f"{pointer}/weights", "expected an array of numbers")
            if not w:  # glTF asks for at least one (and the bound check needs one)
                raise doc.fail(f"{pointer}/weights", "is empty")
            return _numbers(doc, f"{pointer}/weights", w, len(w)).tolist()
    return None


def _fit_weights(weights: list[float] | None, n: int) -> np.ndarray:
    out = np.zeros(n)
    if weights:
        k = min(n, len(weights))
        out[:k] = weights[:k]
    return out


def _skins(doc: GltfDocument, skeleton: Skeleton, ours: dict[int, int],
           repairs: list[str]) -> list[Skin]:

    world = None
    out = []
    bad_total = near_total = 0
    for s in range(len(doc.array("skins"))):
        sp = f"/skins/{s}"
        obj = doc.at(sp)
        joints = _skin_joints(doc, s, len(ours))
        ibm = _inverse_binds(doc, s, len(joints))
        if ibm is None:
            ibm = np.tile(np.eye(4), (len(joints), 1, 1))
        near = near_affine(ibm)
        if np.any(near):
            ibm = with_exact_last_rows(ibm)
            near_total += int(near.sum())
        bad = _invalid_binds(ibm)
        if np.any(bad):
            if world is None:
                world = rest_world(skeleton)
            ibm = ibm.copy()
            ibm[bad] = _repaired_binds(doc, world[[ours[j] for j in np.asarray(joints)[bad]]],
                                       f"{sp}/inverseBindMatrices")
            bad_total += int(bad.sum())
        root = doc.index(sp, "skeleton", "nodes", required=False)
        extras = {k: obj[k] for k in ("extras", "extensions") if k in obj}
        name = obj.get("name") if isinstance(obj.get("name"), str) else None
        out.append(Skin([ours[j] for j in joints], ibm, name=name,
                        root=None if root is None else ours[root], extras=extras))
    if near_total:
        repairs.append(f"{near_total} inverse bind matri{'x' if near_total == 1 else 'ces'} "
                       f"ended in a last row within {NEAR_AFFINE:g} of 0 0 0 1 but not exactly "
                       "it (float rounding, such as 0.99999994 for 1) and now end in exactly "
                       "0 0 0 1")
    if bad_total:
        repairs.append(f"{bad_total} inverse bind matri{'x' if bad_total == 1 else 'ces'} "
                       "broke glTF's rule (last row not 0 0 0 1, or singular) and "
                       f"{'was' if bad_total == 1 else 'were'} recomputed from the rest pose")
    return out


def _renormalise_weights(meshes: list[Mesh], repairs: list[str]) -> None:
    """Scale every skinned vertex's weights to sum 1, as viewers do on loading (three.js's
    ``normalizeSkinWeights``), so that bake, preview and quality show what a viewer shows; one
    repair line counts the vertices that were off by more than the validator allows."""
    off = 0
    parts = 0
    for m in meshes:
        if m.skin is None or m.weights.shape[1] == 0:
            continue
        s = m.weights.sum(axis=1)
        k = int(np.count_nonzero((np.abs(s - 1.0) > 2e-3) & (s > 0.0)))
        if k:
            off += k
            parts += 1
        if np.any(np.abs(s - 1.0) > 1e-7):
            m.weights = m.weights / np.where(s > 0.0, s, 1.0)[:, None]
    if off:
        repairs.append(f"weights of {off:,} vertices in {parts} primitive"
                       f"{'' if parts == 1 else 's'} did not sum to 1 and are renormalised")


_MIME = {b"\x89PNG": "image/png", b"\xff\xd8\xff": "image/jpeg", b"RIFF": "image/webp",
         b"\xabKTX": "image/ktx2"}


def _sniff_mime(data: bytes) -> str | None:
    for magic, mime in _MIME.items():
        if data.startswith(magic):
            return mime
    return None


def _look(doc: GltfDocument) -> Scene:
    """Materials, textures, samplers, images and cameras, checked where they point."""
    import copy

    scene = Scene()
    materials = doc.array("materials")
    textures = doc.array("textures")
    samplers = doc.array("samplers")
    images = doc.array("images")
    for key, items in (("materials", materials), ("textures", textures),
                       ("samplers", samplers), ("cameras", doc.array("cameras"))):
        for k in range(len(items)):
            doc.at(f"/{key}/{k}")
        setattr(scene, key, copy.deepcopy(items))
    for k, t in enumerate(textures):
        for key, n, what in (("source", len(images), "images"),
                             ("sampler", len(samplers), "samplers")):
            if key in t:
                doc.check_index(f"/textures/{k}/{key}", t[key], n, what)
        for name, ext in doc.get(f"/textures/{k}", "extensions", dict).items():
            if isinstance(ext, dict) and "source" in ext:
                doc.check_index(f"/textures/{k}/extensions/{name}/source", ext["source"],
                                len(images), "images")
    for k, m in enumerate(materials):
        _check_texture_refs(doc, f"/materials/{k}", m, len(textures))
    scene.images = [_image(doc, k) for k in range(len(images))]
    scene.meshes = []
    for mi, mesh in enumerate(doc.array("meshes")):
        doc.at(f"/meshes/{mi}")
        extras = {k: copy.deepcopy(mesh[k]) for k in ("extras", "extensions") if k in mesh}
        w = mesh.get("weights")
        scene.meshes.append(MeshInfo(mesh.get("name") if isinstance(mesh.get("name"), str)
                                     else None,
                                     list(w) if isinstance(w, list) else None, extras))
    scenes = doc.array("scenes")
    si = doc.js.get("scene", 0 if scenes else None)
    if si is not None:
        si = doc.check_index("/scene", si, len(scenes), "scenes")
        sc = doc.at(f"/scenes/{si}")
        scene.name = sc.get("name") if isinstance(sc.get("name"), str) else None
        scene.extras = {k: copy.deepcopy(sc[k]) for k in ("extras", "extensions") if k in sc}
    root_ext = doc.js.get("extensions")
    if isinstance(root_ext, dict):
        # Filtered with every other extension object (_keep_extensions).
        scene.extras["root_extensions"] = copy.deepcopy(root_ext)
    for key in ("extensionsUsed", "extensionsRequired"):
        kept = [n for n in doc.array(key) if isinstance(n, str)
                and (n in KEPT_EXTENSIONS or n.startswith(KEPT_PREFIXES))]
        setattr(scene, "extensions_used" if key == "extensionsUsed" else
                "extensions_required", kept)
    return scene


def _check_texture_refs(doc: GltfDocument, pointer: str, obj: Any, n: int) -> None:
    """Every ``{"index": i, ...}`` texture reference below ``obj`` names a texture."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            where = f"{pointer}/{key}"
            if key.endswith("Texture") and isinstance(value, dict):
                doc.check_index(f"{where}/index", value.get("index"), n, "textures")
            _check_texture_refs(doc, where, value, n)
    elif isinstance(obj, list):
        for k, value in enumerate(obj):
            _check_texture_refs(doc, f"{pointer}/{k}", value, n)


def _image(doc: GltfDocument, k: int) -> Image:
    ip = f"/images/{k}"
    img = doc.at(ip)
    mime = img.get("mimeType")
    if mime is not None and not isinstance(mime, str):
        raise doc.fail(f"{ip}/mimeType", "expected a string")
    if "bufferView" in img:
        buf, off, length, _ = doc.view(doc.index(ip, "bufferView", "bufferViews"))
        data = bytes(buf[off: off + length])
    elif isinstance(img.get("uri"), str):
        data, uri_mime = doc.uri_data(ip, img["uri"])
        mime = mime or uri_mime
    else:
        raise doc.fail(ip, "has neither a bufferView nor a uri")
    mime = mime or _sniff_mime(data)
    if not mime:
        raise doc.fail(ip, "has no mimeType and is not a PNG, JPEG, WebP or KTX2 image")
    extras = {key: img[key] for key in ("extras", "extensions") if key in img}
    name = img.get("name") if isinstance(img.get("name"), str) else None
    return Image(data, mime, name, extras)


def _wrong_weights(doc: GltfDocument, spp: str, n: int, keys: int,
                   targets: int) -> Skin2GltfError:
    return doc.fail(f"{spp}/output", f"expected {n} weights for {keys} key times and "
                    f"{targets} morph targets")


def _animation(doc: GltfDocument, ai: int, ours: dict[int, int], morph_counts: dict[int, int],
               notes: list[str]) -> Animation:
    ap = f"/animations/{ai}"
    anim = doc.at(ap)
    samplers = doc.get(ap, "samplers", list)
    for s_i in range(len(samplers)):
        doc.at(f"{ap}/samplers/{s_i}")
    channels = []
    animated: dict[tuple[int, str], int] = {}
    for ci in range(len(doc.get(ap, "channels", list))):
        cp = f"{ap}/channels/{ci}"
        ch = doc.at(cp)
        tp = f"{cp}/target"
        target = doc.get(cp, "target", dict)
        tpath = target.get("path")
        if not isinstance(tpath, str) or tpath not in (*PATH_WIDTH, "weights", "pointer"):
            raise doc.fail(f"{tp}/path", f"{tpath!r} is not an animation path")
        # Without a node the target is an extension's (KHR_animation_pointer).
        node = doc.index(tp, "node", "nodes", required=False)
        s_i = doc.check_index(f"{cp}/sampler", ch.get("sampler"), len(samplers), "sampler")
        if node is None or tpath == "pointer":
            notes.append(f"{cp}: targets {tpath} through an extension; skipped")
            continue
        if (node, tpath) in animated:
            raise doc.fail(tp, f"{tpath} of node {node} is already animated by channel "
                           f"{animated[node, tpath]}")
        animated[node, tpath] = ci
        if tpath == "weights" and ours[node] not in morph_counts:
            notes.append(f"{cp}: animates the morph weights of node {node}, whose mesh has "
                         "no morph targets; skipped")
            continue
        spp = f"{ap}/samplers/{s_i}"
        interp = doc.get(spp, "interpolation", str, "LINEAR")
        if interp not in INTERPOLATIONS:
            raise doc.fail(f"{spp}/interpolation", f"{interp!r} is not one of "
                           f"{', '.join(INTERPOLATIONS)}")
        in_i = doc.index(spp, "input", "accessors")
        n_keys = doc.at(f"/accessors/{in_i}").get("count")
        if _is_int(n_keys):
            doc.charge("keys", n_keys, f"{spp}/input")
        times = doc.accessor(in_i, f"{spp}/input", ("SCALAR",), FLOAT_ONLY).reshape(-1)
        per_key = 3 if interp == "CUBICSPLINE" else 1
        out_i = doc.index(spp, "output", "accessors")
        # The output's count is checked before it is decoded: it is known from the key times,
        # and a wrong one (a buffer-less accessor of millions of values) is not allocated.
        n_out = doc.at(f"/accessors/{out_i}").get("count")
        if tpath == "weights":
            n_t = morph_counts[ours[node]]
            if _is_int(n_out) and n_out != per_key * times.size * n_t:
                raise _wrong_weights(doc, spp, per_key * times.size * n_t, times.size, n_t)
            values = doc.accessor(out_i, f"{spp}/output", ("SCALAR",),
                                  FLOAT_ONLY | _ANY_NORM).reshape(-1)
            if values.size != per_key * times.size * n_t:
                raise _wrong_weights(doc, spp, per_key * times.size * n_t, times.size, n_t)
            values = values.reshape((times.size, 3, n_t) if per_key == 3 else (times.size, n_t))
        else:
            width = PATH_WIDTH[tpath]
            vec = "VEC4" if width == 4 else "VEC3"
            formats = FLOAT_ONLY | _ANY_NORM if tpath == "rotation" else FLOAT_ONLY
            wrong = doc.fail(f"{spp}/output", f"expected {per_key * times.size} {vec} values "
                             f"for {times.size} key times")
            if _is_int(n_out) and n_out != per_key * times.size:
                raise wrong
            values = doc.accessor(out_i, f"{spp}/output", (vec,), formats)
            if values.shape[0] != per_key * times.size:
                raise wrong
        try:
            channels.append(Channel(ours[node], tpath, times, values, interp))
        except Skin2GltfError as e:
            raise doc.fail(spp, str(e)) from None
    extras = {k: anim[k] for k in ("extras", "extensions") if k in anim}
    name = anim.get("name") if isinstance(anim.get("name"), str) else None
    return Animation(name, channels, extras)


_SET = re.compile(r"(?:JOINTS|WEIGHTS)_(\d+)")
_MAIN = ("POSITION", "NORMAL", "TEXCOORD_0")
_WIDTHS = {"VEC2": 2, "VEC3": 3, "VEC4": 4, "SCALAR": 1}


def _charge_draco(doc: GltfDocument, pp: str, prim: dict, attrs: dict, mode: int) -> None:
    """Count the vertices and triangles a Draco primitive's accessors declare against the
    limits and the decoded bytes, before DracoPy decodes (and allocates) anything."""
    count = doc.at(f"/accessors/{attrs['POSITION']}").get("count")
    if _is_int(count):
        doc.charge("vertices", count, f"{pp}/attributes/POSITION")
        doc.charge("decoded_bytes", count * 8 * 4 * len(attrs), f"{pp}/attributes/POSITION")
    if "indices" in prim:
        n = doc.at(f"/accessors/{doc.index(pp, 'indices', 'accessors')}").get("count")
        if _is_int(n):
            doc.charge("triangles", n // 3, f"{pp}/indices")
            doc.charge("decoded_bytes", n * 8, f"{pp}/indices")


def _material(doc: GltfDocument, pp: str, prim: dict) -> int | None:
    material = prim.get("material")
    if material is not None and not _is_int(material):
        raise doc.fail(f"{pp}/material", f"{material!r} is not a valid materials index")
    return material


def _primitive(doc: GltfDocument, pp: str, name: str, joint_count: int | None,
               notes: list[str], repairs: list[str]) -> Mesh | None:
    """One primitive as a :class:`Mesh` (placement set by the caller); None when it is not
    made of triangles (points, lines), which is noted."""
    prim = doc.at(pp)
    attrs = doc.get(pp, "attributes", dict)
    ap = f"{pp}/attributes"
    mode = prim.get("mode", TRIANGLES)
    if not _is_int(mode) or not 0 <= mode <= 6:
        raise doc.fail(f"{pp}/mode", f"{mode!r} is not a primitive mode (0 to 6)")
    if mode not in (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN):
        notes.append(f"{pp}: points or lines (mode {mode}) are not carried over; skipped")
        return None
    if "POSITION" not in attrs:
        raise doc.fail(ap, "has no POSITION")
    for key in attrs:
        doc.index(ap, key, "accessors")
    ext = doc.get(pp, "extensions", dict)
    draco = None
    targets_list = prim.get("targets")
    if isinstance(targets_list, list):
        doc.charge("morph_targets", len(targets_list), f"{pp}/targets")
    if isinstance(ext, dict) and "KHR_draco_mesh_compression" in ext:
        from .gltf_draco import decode_draco

        _charge_draco(doc, pp, prim, attrs, mode)
        draco = decode_draco(doc, pp, attrs)
    count = doc.at(f"/accessors/{attrs['POSITION']}").get("count")
    if draco is None and _is_int(count) and count == 0:
        raise doc.fail(pp, f"has no vertices (POSITION accessor {attrs['POSITION']} is empty)")

    quantized = "KHR_mesh_quantization" in doc.extensions
    q_any = _ANY_SMALL_INT if quantized else frozenset()
    formats = {
        "POSITION": FLOAT_ONLY | q_any,
        "NORMAL": FLOAT_ONLY | (frozenset({(5120, True), (5122, True)}) if quantized
                                else frozenset()),
        "TANGENT": FLOAT_ONLY | (frozenset({(5120, True), (5122, True)}) if quantized
                                 else frozenset()),
        "TEXCOORD": FLOAT_ONLY | _UNORM | q_any,
        "COLOR": FLOAT_ONLY | _UNORM,
        "JOINTS": _JOINT,
        "WEIGHTS": FLOAT_ONLY | _UNORM,
    }
    v = -1

    def attr(key: str, widths: tuple[int, ...], where: str = ap, acc: dict = attrs
             ) -> np.ndarray | None:
        if key not in acc:
            return None
        if draco is not None and where == ap and key in draco:
            a = draco[key]
            if a.ndim != 2 or a.shape[1] not in widths:
                raise doc.fail(f"{pp}/extensions/KHR_draco_mesh_compression/attributes/{key}",
                               f"the Draco attribute has {a.shape[-1]} components; {key} "
                               f"takes {' or '.join(map(str, widths))}")
        else:
            kind = key.split("_")[0]
            allowed = formats.get(kind, FLOAT_ONLY | _ANY_NORM | q_any)
            if where != ap:  # morph target deltas
                allowed = FLOAT_ONLY | (_ANY_NORM if quantized else frozenset())
            types = tuple("SCALAR" if w == 1 else f"VEC{w}" for w in widths)
            a = doc.accessor(acc[key], f"{where}/{key}", types, allowed)
        if v >= 0 and a.shape[0] != v:
            raise doc.fail(f"{where}/{key}", f"accessor {acc[key]} holds {a.shape[0]} values "
                           f"for {v} vertices")
        return a if key.startswith("JOINTS_") else a.astype(np.float64, copy=False)

    pos = attr("POSITION", (3,))
    assert pos is not None
    v = pos.shape[0]
    if draco is None:
        doc.charge("vertices", v, f"{ap}/POSITION")
    if v == 0:
        raise doc.fail(pp, "has no vertices")
    normals = attr("NORMAL", (3,))
    uvs = attr("TEXCOORD_0", (2,))
    extra: dict[str, np.ndarray] = {}
    for key in attrs:
        if key in _MAIN or _SET.fullmatch(key):
            continue
        widths = {"TANGENT": (4,), "COLOR": (3, 4), "TEXCOORD": (2,)}.get(
            key.split("_")[0], (1, 2, 3, 4))
        a = attr(key, widths)
        assert a is not None
        extra[key] = a

    numbers = [int(m.group(1)) for m in map(_SET.fullmatch, attrs) if m]
    joints = np.zeros((v, 0), dtype=np.int64)
    weights = np.zeros((v, 0))
    if joint_count is not None:
        sets = []
        padded = 0
        for k in range(max(numbers) + 1 if numbers else 0):
            for key in (f"JOINTS_{k}", f"WEIGHTS_{k}"):
                if key not in attrs:
                    raise doc.fail(ap, f"has no {key} (JOINTS_n and WEIGHTS_n come in pairs "
                                   "numbered from 0)")
            j, w = attr(f"JOINTS_{k}", (4,)), attr(f"WEIGHTS_{k}", (4,))
            assert j is not None and w is not None
            j = j.astype(np.int64, copy=False)  # decoded for this use only: zeroed in place
            bad = (j >= joint_count) & (w != 0.0)
            if np.any(bad):
                vi = int(np.argwhere(bad)[0][0])
                raise doc.fail(f"{ap}/JOINTS_{k}", f"vertex {vi} uses joint {int(j[bad][0])}, "
                               f"but the skin has {joint_count} joints")
            padded += int(np.count_nonzero((j >= joint_count) & (w == 0.0)))
            j[w == 0.0] = 0
            sets.append((j, w))
        if not sets:
            raise doc.fail(ap, "has no JOINTS_0/WEIGHTS_0")
        if padded:
            repairs.append(f"{pp}: {padded} unused joint slots named joints beyond the skin's "
                           f"{joint_count}; set to joint 0")
        joints = sets[0][0] if len(sets) == 1 else np.concatenate([s[0] for s in sets], axis=1)
        weights = sets[0][1] if len(sets) == 1 else np.concatenate([s[1] for s in sets], axis=1)
    elif numbers:
        notes.append(f"{pp}: has JOINTS/WEIGHTS but its node has no skin; drawn rigid")

    targets = []
    for t_i, tg in enumerate(doc.get(pp, "targets", list)):
        tpp = f"{pp}/targets/{t_i}"
        if not isinstance(tg, dict):
            raise doc.fail(tpp, "expected an object")
        delta = {}
        for key in tg:
            doc.index(tpp, key, "accessors")
            if key not in ("POSITION", "NORMAL", "TANGENT"):
                notes.append(f"{tpp}: morph target attribute {key} is not carried over")
                continue
            if draco is not None and ("target", t_i, key) in draco:
                delta[key] = draco["target", t_i, key]
            else:
                a = attr(key, (3,), where=tpp, acc=tg)
                assert a is not None
                delta[key] = a
        targets.append(delta)
    if draco is not None:
        faces = draco["faces"]
    else:
        faces = _triangles(doc, pp, prim, mode, v)
        doc.charge("triangles", faces.shape[0], f"{pp}/indices" if "indices" in prim
                   else f"{ap}/POSITION")
    material = _material(doc, pp, prim)
    extras = {k: prim[k] for k in ("extras",) if k in prim}
    other_ext = {k: e for k, e in (ext or {}).items() if k != "KHR_draco_mesh_compression"}
    if other_ext:
        extras["extensions"] = other_ext
    try:
        return Mesh(name, pos, faces, joints, weights, normals=normals, uvs=uvs,
                    skin=0 if joint_count is not None else None, node=0, material=material,
                    attributes=extra, targets=targets, extras=extras)
    except Skin2GltfError as e:
        raise doc.fail(pp, str(e)) from None
