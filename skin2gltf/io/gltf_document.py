"""A glTF file opened for reading: its JSON, its buffers, checked access to its objects, and
its accessors decoded.

:class:`GltfDocument` is the one place that parses and decodes glTF; the reader of the rig
(:mod:`skin2gltf.io.gltf_read`), its primitives and Draco meshes, and the morph-target cache
reader gather from it. Everything it reads is checked before it is used: bad input raises
:class:`Skin2GltfError` ``"<file>: <JSON pointer>: <what is wrong>"``, never reads memory
outside a buffer and never allocates more than the data it points at.
"""

from __future__ import annotations

import base64
import struct
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from ..errors import Skin2GltfError
from ..limits import DEFAULT, MAX_MAGNITUDE, Budget, Limits, check_magnitude
from .files import InputFileError, input_folder, read_confined, relative_name_problem
from .gltf_json import parse_json
from .gltf_meshopt import EXT as MESHOPT
from .gltf_meshopt import compressed, decode, is_fallback, layout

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

#: Accessor formats, as sets of (componentType, normalized), allowed for each use.
FLOAT_ONLY = frozenset({(5126, False)})
_SMALL_INTS = (5120, 5121, 5122, 5123)
UNORM = frozenset({(5121, True), (5123, True)})
ANY_NORM = frozenset((c, True) for c in _SMALL_INTS)
ANY_SMALL_INT = frozenset((c, n) for c in _SMALL_INTS for n in (False, True))
INDEX = frozenset({(5121, False), (5123, False), (5125, False)})
JOINT = frozenset({(5121, False), (5123, False)})

#: Required extensions this reader handles: the look and metadata (plain JSON, passed
#: through), quantized attributes, Draco primitives and meshopt-compressed buffer views
#: (decoded). Any other required extension (instancing, animation pointers, ...) changes what
#: geometry or animation mean and is refused rather than read as garbage.
DECODED_EXTENSIONS = frozenset({"KHR_mesh_quantization", "KHR_draco_mesh_compression",
                                MESHOPT})
IGNORABLE_EXTENSIONS = frozenset({"KHR_lights_punctual", "KHR_xmp_json_ld", "KHR_xmp",
                                  "EXT_lights_image_based", "KHR_materials_variants",
                                  *DECODED_EXTENSIONS})
IGNORABLE_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_")

_TOP_ARRAYS = ("accessors", "animations", "buffers", "bufferViews", "meshes", "nodes", "skins",
               "materials", "textures", "samplers", "images", "cameras", "scenes",
               "extensionsUsed", "extensionsRequired")
_KIND_NAME = {list: "an array", dict: "an object", str: "a string", bool: "true or false"}


def is_int(value: Any) -> bool:
    """Whether a JSON ``value`` is an integer (``true`` and ``false`` are not)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _format_name(ctype: int, normalized: bool) -> str:
    return COMPONENT_NAME[ctype] + (" normalized" if normalized else "")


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
        self.js = parse_json(path, text)
        if not isinstance(self.js, dict):
            raise Skin2GltfError(f"{path}: not a glTF file: the JSON is not an object")
        version = str(self.get("", "asset", dict).get("version", ""))
        if not version.startswith("2."):
            raise Skin2GltfError(f"{path}: /asset/version: {version!r} is not glTF 2.x")
        for key in _TOP_ARRAYS:
            self.array(key)
        self.glb_bin = glb_bin
        self._buffers: dict[int, memoryview] = {}
        self._decoded_views: dict[int, memoryview] = {}
        self.extensions = self._check_extensions()

    def place(self, pointer: str) -> str:
        """Where ``pointer`` is, as errors name it: ``"<file>: <pointer>"``."""
        return f"{self.path}: {pointer}"

    def fail(self, pointer: str, what: str) -> Skin2GltfError:
        """The error to raise for ``pointer``: ``"<file>: <pointer>: <what>"``."""
        return Skin2GltfError(what, where=self.place(pointer))

    def charge(self, kind: str, amount: int, pointer: str) -> None:
        """Count ``amount`` of ``kind`` against the limits (see :class:`~skin2gltf.limits.Budget`)
        before allocating it; the error names ``pointer``."""
        self.budget.charge(kind, amount, self.place(pointer))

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
            check_magnitude(flat[start:start + _PIECE], self.place(pointer), what)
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
        if not is_int(value) or value < minimum:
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
        if not is_int(value) or not 0 <= value < n:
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
        if is_fallback(b):
            # Only meshopt-compressed views may point here; its bytes (if any) are never read.
            raise self.fail(f"{pointer}/extensions", f"is an {MESHOPT} fallback buffer: only "
                            "compressed buffer views may point at it")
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
        ext = compressed(view)
        given = view.get("extensions")
        if isinstance(given, dict) and MESHOPT in given:
            ep = f"{vp}/extensions/{MESHOPT}"
            if ext is None:
                raise self.fail(ep, "is not an object")
            if MESHOPT not in self.extensions:
                raise self.fail(ep, f"{MESHOPT} is used but not declared in extensionsUsed")
        if ext is not None:
            return self._meshopt_view(v, b, offset, length, stride, ext), 0, length, stride
        buf = self.buffer(b)
        if offset + length > len(buf):
            raise self.fail(vp, f"bytes {offset} to {offset + length} reach past the end of "
                            f"buffer {b} ({len(buf)} bytes)")
        return buf, offset, length, stride

    def _meshopt_view(self, v: int, b: int, offset: int, length: int, stride: int | None,
                      ext: dict) -> memoryview:
        """The plain bytes of the meshopt-compressed buffer view ``v`` (of ``length`` bytes at
        ``offset`` of buffer ``b``, which need hold no data), decoded once from the range its
        extension object ``ext`` names; charged to the limits before they are allocated."""
        if v in self._decoded_views:
            return self._decoded_views[v]
        vp = f"/bufferViews/{v}"
        ep = f"{vp}/extensions/{MESHOPT}"
        declared = self.integer(f"/buffers/{b}", "byteLength", minimum=1)
        if offset + length > declared:
            raise self.fail(vp, f"bytes {offset} to {offset + length} reach past the end of "
                            f"buffer {b} ({declared} bytes)")
        mode, filt, count, stride = layout(self.fail, ep, ext, length, stride)
        src = self.index(ep, "buffer", "buffers")
        if is_fallback(self.at(f"/buffers/{src}")):
            raise self.fail(f"{ep}/buffer", f"buffer {src} is a fallback buffer, which holds "
                            "no compressed data")
        s_off = self.integer(ep, "byteOffset", default=0)
        s_len = self.integer(ep, "byteLength", minimum=1)
        data = self.buffer(src)
        if s_off + s_len > len(data):
            raise self.fail(ep, f"bytes {s_off} to {s_off + s_len} reach past the end of "
                            f"buffer {src} ({len(data)} bytes)")
        self.charge("decoded_bytes", length, f"{ep}/count")
        plain = memoryview(decode(self.fail, ep, data[s_off:s_off + s_len], mode, filt, count,
                                  stride))
        self._decoded_views[v] = plain
        return plain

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
        ctype, kind, normalized = self._format(i, where, types, formats)
        count = self.integer(pointer, "count", minimum=1)
        dt, width = COMPONENT[ctype], WIDTH[kind]
        if kind in ("MAT2", "MAT3") and dt.itemsize < 4:
            raise self.fail(pointer, "padded small-component matrices are not supported")
        rows = self._stored(i, dt, width, count) if "bufferView" in a else None
        # Decoded to float64 or int64: charged before anything is allocated, so that a
        # buffer-less accessor (all zeros) cannot ask for gigabytes from a few bytes of JSON.
        # The decoded array is all the memory decoding takes (no copy in the component type
        # first, no temporaries of its size in the checks), so the charge is what is used.
        self.charge("decoded_bytes", count * width * 8, f"{pointer}/count")
        sparse = self._sparse(f"{pointer}/sparse", count, width, dt) if "sparse" in a else None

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

    def _format(self, i: int, where: str, types: tuple[str, ...],
                formats: frozenset[tuple[int, bool]]) -> tuple[int, str, bool]:
        """Accessor ``i``'s (componentType, type, normalized), checked to be valid and to be
        one of the ``types`` and ``formats`` its use at ``where`` allows."""
        pointer = f"/accessors/{i}"
        a = self.at(pointer)
        ctype = a.get("componentType")
        if not is_int(ctype) or ctype not in COMPONENT:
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
        return ctype, kind, normalized

    def _stored(self, i: int, dt: np.dtype, width: int, count: int) -> np.ndarray:
        """The ``count`` elements of accessor ``i`` in its buffer view, in place (no copy):
        (count * width,) of ``dt`` when tightly packed, else (count, element bytes) uint8 rows
        strided over the view. Offsets, alignment and stride are checked against the view."""
        pointer = f"/accessors/{i}"
        elem = dt.itemsize * width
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
            return np.frombuffer(buf, dtype=dt, count=count * width, offset=v_off + off)
        return np.ndarray((count, elem), dtype=np.uint8, buffer=buf, offset=v_off + off,
                          strides=(stride, 1))

    def _sparse(self, sp: str, count: int, width: int,
                dt: np.dtype) -> tuple[np.ndarray, np.ndarray]:
        """The sparse substitution at ``sp`` of an accessor of ``count`` elements: its
        (n,) int64 indices, strictly increasing and below ``count``, and (n, width) values of
        ``dt`` as stored."""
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
        return idx, self._sparse_part(f"{sp}/values", n, width, dt)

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
            if not is_int(ctype) or ctype not in (5121, 5123, 5125):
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
