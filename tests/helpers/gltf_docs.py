"""Embedded glTF documents edited as JSON, and measures of what a replay gives."""

import base64
import copy
import json

import numpy as np


def diag(p):
    return float(np.linalg.norm(p.max(axis=(0, 1)) - p.min(axis=(0, 1))))


def all_positions(three):
    return np.concatenate([m["positions"] for m in three["meshes"]], axis=1)


class Doc:
    """An embedded .gltf as JSON, with a way to append data to its one buffer."""

    def __init__(self, path):
        self.js = json.loads(path.read_text())
        uri = self.js["buffers"][0]["uri"]
        self.data = bytearray(base64.b64decode(uri.split(",", 1)[1]))

    def accessor(self, i):
        a = self.js["accessors"][i]
        v = self.js["bufferViews"][a["bufferView"]]
        dt = {5126: "<f4", 5121: "u1", 5123: "<u2"}[a["componentType"]]
        w = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a["type"]]
        return np.frombuffer(bytes(self.data), dtype=dt, count=a["count"] * w,
                             offset=v.get("byteOffset", 0)).reshape(a["count"], w)

    def add(self, arr, type_, ctype, normalized=False, target=None, minmax=False):
        self.data += b"\0" * ((-len(self.data)) % 4)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": arr.nbytes}
        if target:
            view["target"] = target
        self.data += arr.tobytes()
        self.js["bufferViews"].append(view)
        acc = {"bufferView": len(self.js["bufferViews"]) - 1, "componentType": ctype,
               "count": arr.shape[0], "type": type_}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = arr.min(axis=0).tolist()
            acc["max"] = arr.max(axis=0).tolist()
        self.js["accessors"].append(acc)
        return len(self.js["accessors"]) - 1

    def save(self, path):
        self.data += b"\0" * ((-len(self.data)) % 4)
        js = copy.deepcopy(self.js)
        js["buffers"][0] = {"byteLength": len(self.data), "uri": "data:application/"
                            "octet-stream;base64," + base64.b64encode(self.data).decode()}
        path.write_text(json.dumps(js))
        return path
