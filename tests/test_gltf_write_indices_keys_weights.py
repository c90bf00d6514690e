"""What the glTF writer puts in the file: an index type that holds every index (never the
primitive-restart value), rotation keys that take the short way whatever the signs given, and
float32 weights that sum to 1 within half an ulp of the largest.

Each section names the bug (a hand-planted mutant) its test catches; every expected value comes
from an independent formulation (scipy, the glTF specification written out here, the file's
bytes decoded with ``struct``/``json``), never from the code under test.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf.io.gltf_write import _weights32, build_document, write_gltf
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin
from skin2gltf.skinning import bind_inverses


def _glb_json(path):
    raw = path.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    return json.loads(raw[20:20 + n]), raw[20 + n + 8:]


# -- mutant: 16-bit indices kept for meshes of 65,536 vertices or more ----------------------


def _strip_rig(vertices: int) -> Rig:
    sk = Skeleton(["root"], [-1], [[0, 0, 0]], [[0, 0, 0, 1]])
    x = np.arange(vertices, dtype=np.float64)
    pos = np.column_stack([x % 256, x // 256, (x % 2) * 0.5])
    k = np.arange(vertices - 2)
    faces = np.column_stack([k, k + 1, k + 2])
    mesh = Mesh("strip", pos, faces, np.zeros((vertices, 1), int), np.ones((vertices, 1)),
                normals=np.tile([0.0, 0.0, 1.0], (vertices, 1)))
    return Rig("strip", sk, Skin([0], bind_inverses(sk)), [mesh])


@pytest.mark.parametrize("vertices, ctype", [(65535, 5123), (65536, 5125), (70000, 5125)])
def test_index_type_holds_every_index_and_never_the_restart_value(vertices, ctype):
    doc, data = build_document(_strip_rig(vertices))
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]
    assert acc["componentType"] == ctype
    view = doc["bufferViews"][acc["bufferView"]]
    dt = {5123: "<u2", 5125: "<u4"}[ctype]
    idx = np.frombuffer(data, dt, acc["count"], view["byteOffset"])
    assert idx.max() == vertices - 1  # read back exactly: nothing wrapped
    if ctype == 5123:
        assert idx.max() < 65535  # the primitive-restart value is not an index in glTF


# -- mutant: the writer's quaternion continuity removed -------------------------------------


def test_written_rotation_keys_take_the_short_way_whatever_the_signs_given(tmp_path):
    sk = Skeleton(["a"], [-1], [[0, 0, 0]], [[0, 0, 0, 1]])
    angles = np.radians([0, 50, 100, 150, 200])
    keys = Rotation.from_euler("z", angles[:, None]).as_quat()
    keys[1::2] *= -1.0  # the same rotations, every other key in the far hemisphere
    clip = Animation("turn", [Channel(0, "rotation", np.arange(5.0), keys)])
    mesh = Mesh("m", np.eye(3), [[0, 1, 2]], np.zeros((3, 1), int), np.ones((3, 1)),
                normals=np.tile([0.0, 0.0, 1.0], (3, 1)))
    rig = Rig("r", sk, Skin([0], bind_inverses(sk)), [mesh], [clip])
    out = tmp_path / "r.glb"
    write_gltf(rig, out)
    js, data = _glb_json(out)
    acc = js["accessors"][js["animations"][0]["samplers"][0]["output"]]
    view = js["bufferViews"][acc["bufferView"]]
    q = np.frombuffer(data, "<f4", 4 * acc["count"], view["byteOffset"]).reshape(-1, 4)
    assert np.all(np.einsum("ij,ij->i", q[:-1], q[1:]) > 0)  # viewers slerp the short way
    # ... and each key is still the rotation it was given.
    assert np.allclose(np.abs(np.einsum("ij,ij->i", q, keys)), 1.0, atol=1e-6)


# -- mutant: the float32 weight residual dropped --------------------------------------------


def test_float32_weights_sum_to_one_within_half_an_ulp_of_the_largest():
    rng = np.random.default_rng(0)
    w = rng.random((20000, 4))
    w /= w.sum(axis=1, keepdims=True)
    w32 = _weights32(w)
    assert w32.dtype == np.dtype("<f4")
    # Rounding each weight separately misses 1 by up to about 5e-8; putting the float64
    # residual on the largest weight leaves at most half an ulp of a number below 1 (2^-25).
    assert np.abs(w32.astype(np.float64).sum(axis=1) - 1.0).max() <= 2.0**-25
    assert np.abs(w32.astype(np.float64) - w).max() < 1e-7
