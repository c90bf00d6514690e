"""glTF JSON read safely: parsed with every number, string and nesting depth checked, and
walked outside ``extras``.

:func:`parse_json` is how the glTF reader reads the JSON of a ``.gltf`` or a GLB's JSON chunk:
numbers beyond float64 or of more than :data:`MAX_INT_DIGITS` digits, lone surrogates and arrays
or objects nested deeper than :data:`MAX_JSON_DEPTH` are refused at their JSON pointer, and deep
nesting is refused before anything is built. :func:`json_entries` walks a glTF JSON value, as
the writer and the validator's rules both look through it.
"""

from __future__ import annotations

import gc
import json
import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Skin2GltfError

#: The deepest nesting of arrays and objects read: glTF itself needs about 8 levels; passed-
#: through ``extras`` nested hundreds deep would exhaust Python's recursion when copied.
MAX_JSON_DEPTH = 64
#: The longest integer literal read as a number (2**64 has 20 digits); a longer one is
#: refused at its JSON pointer instead of reaching Python's int-string limit.
MAX_INT_DIGITS = 20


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


def parse_json(path: Path, text: bytes) -> Any:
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


def json_entries(value: Any) -> Iterator[tuple[str, Any]]:
    """Every (key, value) entry of every object in a glTF JSON ``value``, outside ``extras``
    (which is application data, not glTF): depth first, the last child of a container first.
    """
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            for key, item in v.items():
                if key == "extras":
                    continue
                yield key, item
                stack.append(item)
        elif isinstance(v, list):
            stack.extend(v)
