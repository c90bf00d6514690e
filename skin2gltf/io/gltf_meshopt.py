"""meshopt-compressed glTF buffer views (``EXT_meshopt_compression``), decoded with the
``meshopt`` package (meshoptimizer's own decoder).

A compressed buffer view keeps its plain layout (``buffer``, ``byteOffset``, ``byteLength``,
``byteStride``), which may point into a *fallback* buffer that holds no data; its extension
object says where the compressed bytes are (another buffer's range), how many elements of how
many bytes they decode to, the codec (``mode``) and the filter applied after it. Decoded bytes
replace the view's: accessors read them exactly as they would read a plain view.

The extension's rules (its specification, "JSON schema updates" and "Fallback buffers") are
checked before anything is decoded: the view's ``byteLength`` is ``count * byteStride``, its
``byteStride`` (when given) is the extension's, each mode's and filter's stride, and the
compressed bytes lie within their buffer, which is no fallback buffer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import Skin2GltfError

EXT = "EXT_meshopt_compression"
MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR")
#: The strides each filter allows (EXPONENTIAL: any multiple of 4, as ATTRIBUTES).
_FILTER_STRIDES = {"OCTAHEDRAL": (4, 8), "QUATERNION": (8,), "COLOR": (4, 8)}


def is_fallback(buffer: dict) -> bool:
    """Whether the glTF ``buffer`` object is marked as a meshopt fallback buffer (one only
    compressed buffer views point at; its data, if any, is never read)."""
    ext = buffer.get("extensions")
    mine = ext.get(EXT) if isinstance(ext, dict) else None
    return isinstance(mine, dict) and mine.get("fallback") is True


def compressed(view: dict) -> dict | None:
    """The ``EXT_meshopt_compression`` object of a glTF buffer view, or None."""
    ext = view.get("extensions")
    mine = ext.get(EXT) if isinstance(ext, dict) else None
    return mine if isinstance(mine, dict) else None


def layout(fail: Callable[[str, str], Skin2GltfError], ep: str, ext: dict,
           view_length: int, view_stride: int | None) -> tuple[str, str, int, int]:
    """The (mode, filter, count, byteStride) of the extension object ``ext`` at ``ep``, checked
    against the specification's rules and the parent view's ``view_length`` and
    ``view_stride``; ``fail(pointer, what)`` makes the error."""
    mode, filt = ext.get("mode"), ext.get("filter", "NONE")
    if mode not in MODES:
        raise fail(f"{ep}/mode", f"{mode!r} is not one of {', '.join(MODES)}")
    if filt not in FILTERS:
        raise fail(f"{ep}/filter", f"{filt!r} is not one of {', '.join(FILTERS)}")
    count, stride = _positive(fail, ep, ext, "count"), _positive(fail, ep, ext, "byteStride")
    if mode == "ATTRIBUTES" and (stride % 4 or stride > 256):
        raise fail(f"{ep}/byteStride", f"{stride} is not a multiple of 4 up to 256 "
                   "(ATTRIBUTES)")
    if mode != "ATTRIBUTES":
        if stride not in (2, 4):
            raise fail(f"{ep}/byteStride", f"{stride} is not 2 or 4 ({mode})")
        if filt != "NONE":
            raise fail(f"{ep}/filter", f"{filt} is not allowed with {mode}")
    if mode == "TRIANGLES" and count % 3:
        raise fail(f"{ep}/count", f"{count} indices do not make whole triangles")
    if filt in _FILTER_STRIDES and stride not in _FILTER_STRIDES[filt]:
        raise fail(f"{ep}/byteStride", f"{stride} is not "
                   f"{' or '.join(map(str, _FILTER_STRIDES[filt]))} ({filt})")
    if view_stride is not None and view_stride != stride:
        raise fail(f"{ep}/byteStride", f"{stride} is not the buffer view's byteStride "
                   f"{view_stride}")
    if count * stride != view_length:
        raise fail(ep, f"count {count} times byteStride {stride} is not the buffer view's "
                   f"byteLength {view_length}")
    return mode, filt, count, stride


def _positive(fail: Callable[[str, str], Skin2GltfError], ep: str, ext: dict, key: str) -> int:
    value: Any = ext.get(key)
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise fail(f"{ep}/{key}" if key in ext else ep,
                   f"{value!r} is not an integer >= 1" if key in ext else f"has no {key!r}")
    return value


def decode(fail: Callable[[str, str], Skin2GltfError], ep: str, data: memoryview,
           mode: str, filt: str, count: int, stride: int) -> bytes:
    """The ``count * stride`` plain bytes the compressed ``data`` (the extension's byte range)
    decodes to with ``mode`` and ``filt``; a decoder's refusal is raised at ``ep``."""
    try:
        import meshopt
    except ImportError:  # pragma: no cover - a dependency
        raise fail(ep, "the meshopt package is not installed: pip install meshopt") from None
    try:
        out = meshopt.decode_gltf_buffer(bytes(data), count, stride, mode,
                                         None if filt == "NONE" else filt)
    except Exception as e:  # meshopt raises ValueError and its own RuntimeError
        raise fail(ep, f"cannot decode the meshopt data ({e})") from None
    plain = np.ascontiguousarray(out).tobytes()
    if len(plain) != count * stride:  # pragma: no cover - the decoder's own contract
        raise fail(ep, f"decoded {len(plain)} bytes, not {count * stride}")
    return plain
