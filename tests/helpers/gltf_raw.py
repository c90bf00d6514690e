"""A minimal glTF reader for tests, independent of skin2gltf's own reader."""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class Raw:
    """JSON plus buffers of a .gltf/.glb; ``accessor(i)`` returns the raw typed array."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        data = path.read_bytes()
        self.bin = None
        if data[:4] == b"glTF":
            n = struct.unpack_from("<I", data, 12)[0]
            self.json = json.loads(data[20 : 20 + n])
            rest = data[20 + n :]
            if rest:
                m = struct.unpack_from("<I", rest, 0)[0]
                assert rest[4:8] == b"BIN\0"
                self.bin = rest[8 : 8 + m]
        else:
            self.json = json.loads(data)
        self.buffers = []
        for b in self.json.get("buffers", []):
            uri = b.get("uri")
            if uri is None:
                self.buffers.append(self.bin)
            elif uri.startswith("data:"):
                self.buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                self.buffers.append((path.parent / uri).read_bytes())

    def accessor(self, i: int) -> np.ndarray:
        a = self.json["accessors"][i]
        v = self.json["bufferViews"][a["bufferView"]]
        w = WIDTHS[a["type"]]
        dt = np.dtype(DTYPES[a["componentType"]])
        off = v.get("byteOffset", 0) + a.get("byteOffset", 0)
        assert "byteStride" not in v or v["byteStride"] == dt.itemsize * w
        arr = np.frombuffer(self.buffers[v["buffer"]], dtype=dt, count=a["count"] * w, offset=off)
        return arr.reshape(a["count"], w)
