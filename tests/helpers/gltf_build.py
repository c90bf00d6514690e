"""glTF files built by hand from the glTF 2.0 specification (a JSON object and one base64
buffer), and the message :func:`read_gltf` refuses one with."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.gltf_read import read_gltf

FLOAT, UBYTE, SHORT, USHORT = 5126, 5121, 5122, 5123


class Gltf:
    """A glTF JSON under construction, with one buffer whose bytes are appended view by view."""

    def __init__(self) -> None:
        self.js: dict = {"asset": {"version": "2.0"}, "buffers": [], "bufferViews": [],
                         "accessors": []}
        self.data = bytearray()

    def view(self, raw: bytes, at: int | None = None, **extra) -> int:
        """A buffer view of ``raw`` appended at byte ``at`` (default: the next multiple of 4)."""
        start = len(self.data) + (-len(self.data)) % 4 if at is None else at
        assert start >= len(self.data)
        self.data += b"\0" * (start - len(self.data)) + raw
        self.js["bufferViews"].append({"buffer": 0, "byteOffset": start,
                                       "byteLength": len(raw), **extra})
        return len(self.js["bufferViews"]) - 1

    def accessor(self, values, ctype: int, kind: str, **extra) -> int:
        """An accessor over a new view of ``values`` (rows of one element each)."""
        dt = {FLOAT: "<f4", UBYTE: "u1", SHORT: "<i2", USHORT: "<u2", 5120: "i1"}[ctype]
        arr = np.asarray(values, dtype=dt)
        self.js["accessors"].append({"bufferView": self.view(arr.tobytes()),
                                     "componentType": ctype, "count": len(arr), "type": kind,
                                     **extra})
        return len(self.js["accessors"]) - 1

    def save(self, path: Path) -> Path:
        if self.data:
            self.js["buffers"] = [{"byteLength": len(self.data), "uri":
                                   "data:application/octet-stream;base64,"
                                   + base64.b64encode(bytes(self.data)).decode()}]
        path.write_text(json.dumps(self.js))
        return path


def refusal(path: Path) -> str:
    """The message read_gltf refuses ``path`` with, the file's own path left out."""
    with pytest.raises(Skin2GltfError) as info:
        read_gltf(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    return msg[len(f"{path}: "):]


TRIANGLE = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
