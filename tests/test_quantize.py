"""Rotation and morph-weight keys as glTF normalized integers (skin2gltf/quantize.py and the
writer's use of it).

Judged by the glTF 2.0 decoding rule written out here (``max(c / m, -1)``), scipy's rotations,
the Khronos validator, and three.js and Babylon.js replaying the files against the independent
spec evaluator of ``test_oracles``.
"""

import numpy as np
from helpers.gltf_raw import Raw
from helpers.oracles import assert_valid
from helpers.rigs import star_rig
from helpers.spec_eval import assert_matches_reference
from scipy.spatial.transform import Rotation

from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.quantize import normalized_ints, output_bytes, snorm16_rotations
from skin2gltf.resample import animation_bytes

LARGEST = {np.dtype("i1"): 127.0, np.dtype("u1"): 255.0, np.dtype("<i2"): 32767.0,
           np.dtype("<u2"): 65535.0}
COMPONENT = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5126: "<f4"}


def decode(c: np.ndarray) -> np.ndarray:
    """glTF 2.0, "Animations" / KHR_mesh_quantization: normalized c decodes to max(c / m, -1)."""
    return np.maximum(c.astype(np.float64) / LARGEST[c.dtype], -1.0)


def test_normalized_ints_pick_the_smallest_type_that_decodes_exactly():
    k = np.arange(-127, 128)
    ints = normalized_ints(k / 127.0)
    assert ints.dtype == np.dtype("i1") and np.array_equal(decode(ints), k / 127.0)
    ints = normalized_ints(np.arange(256) / 255.0)
    assert ints.dtype == np.dtype("u1") and np.array_equal(decode(ints), np.arange(256) / 255.0)
    lattice = np.array([-32767, -5, 0, 12345, 32767]) / 32767.0
    ints = normalized_ints(lattice)
    assert ints.dtype == np.dtype("<i2") and np.array_equal(decode(ints), lattice)
    ints = normalized_ints(np.array([0, 1, 40000]) / 65535.0)
    assert ints.dtype == np.dtype("<u2")
    # 0 and 1 (weights switched on and off, the identity rotation) fit the smallest type.
    assert normalized_ints(np.array([0.0, 0.0, 0.0, 1.0])).dtype == np.dtype("i1")
    # Anything else stays float: off every lattice, out of range, not finite, empty.
    for bad in ([0.3], [1.5], [-1.2, 0.0], [np.nan], []):
        assert normalized_ints(np.array(bad, dtype=np.float64)) is None
    assert output_bytes("rotation", lattice[:4].reshape(1, 4)) == 8
    assert output_bytes("translation", lattice[:3].reshape(1, 3)) == 12
    assert output_bytes("rotation", np.array([[0.1, 0.2, 0.3, 0.9]])) == 16


def shown(out: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Per key, the worse of how far a viewer that normalises keys (Babylon.js, Blender) and one
    that builds the matrix from the key as it is (three.js's compose) turn a unit vector away
    from the rotation ``q``."""
    unit = out / np.linalg.norm(out, axis=1, keepdims=True)
    angle = (Rotation.from_quat(unit) * Rotation.from_quat(q).inv()).magnitude()
    x, y, z, w = out.T
    stored = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                       2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                       2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                      axis=1).reshape(-1, 3, 3)
    as_stored = np.linalg.norm(stored - Rotation.from_quat(q).as_matrix(), ord=2, axis=(1, 2))
    return np.maximum(2 * np.sin(angle / 2), as_stored)


def test_snorm16_rotations_are_close_as_stored_and_as_normalised():
    q = Rotation.random(5000, random_state=7).as_quat()
    out = snorm16_rotations(q)
    c = out * 32767.0
    assert np.array_equal(c, np.round(c)) and np.abs(c).max() <= 32767
    ints = normalized_ints(out)
    assert ints.dtype == np.dtype("<i2") and np.array_equal(decode(ints), out)
    ours = shown(out, q)
    assert ours.max() < 8e-5 and ours.mean() < 4.5e-5
    # Rounding each component alone is worse as stored (its length is further from 1).
    naive = shown(np.round(q * 32767.0) / 32767.0, q)
    assert ours.max() < 0.9 * naive.max() and ours.mean() < naive.mean()
    # q and -q are the same rotation and stay opposite.
    np.testing.assert_array_equal(snorm16_rotations(-q[:10]), -out[:10])


def lattice_rig():
    """star_rig with every rotation key on the int16 lattice, two joints keyed alike and one
    joint's keys off the lattice."""
    rig = star_rig(5, 2, vertices=60, seed=4)
    (clip,) = rig.animations
    chans = list(clip.channels)
    rot = [i for i, c in enumerate(chans) if c.path == "rotation"]
    for i in rot[:-1]:
        chans[i].values = snorm16_rotations(chans[i].values)
    chans[rot[2]].values = chans[rot[1]].values.copy()
    chans[rot[2]].times = chans[rot[1]].times.copy()
    return rig, chans, rot


def test_lattice_rotations_are_written_as_shorts_twins_once(tmp_path, engine):
    rig, chans, rot = lattice_rig()
    out = tmp_path / "lattice.glb"
    write_gltf(rig, out)
    assert_valid(out)
    raw = Raw(out)
    (anim,) = raw.json["animations"]
    outputs = {}
    for ch in anim["channels"]:
        if ch["target"]["path"] == "rotation":
            outputs[ch["target"]["node"]] = anim["samplers"][ch["sampler"]]["output"]
    nodes = [chans[i].node for i in rot]
    for i, node in zip(rot, nodes, strict=True):
        acc = raw.json["accessors"][outputs[node]]
        if i == rot[-1]:
            assert acc["componentType"] == 5126 and "normalized" not in acc
            continue
        assert acc["componentType"] == 5122 and acc["normalized"] is True
        stored = decode(raw.accessor(outputs[node]))
        v = chans[i].values
        sign = np.where(np.sum(stored * v, axis=1) < 0, -1.0, 1.0)[:, None]
        np.testing.assert_array_equal(stored * sign, v)  # bit for bit, not float32-rounded
    # The two joints keyed alike read one accessor; bytes are counted as written.
    assert outputs[nodes[1]] == outputs[nodes[2]]
    assert len(set(outputs.values())) == len(nodes) - 1
    used = {s["output"] for s in anim["samplers"]} | {s["input"] for s in anim["samplers"]}
    written = sum(raw.accessor(i).nbytes for i in used)
    assert animation_bytes(rig.animations) == written
    times = np.linspace(0.0, float(max(c.times[-1] for c in chans)), 9).tolist()
    assert_matches_reference(out, times, atol=1e-6, engine=engine)


def test_weights_of_zero_and_one_are_written_as_bytes(tmp_path, engine):
    from helpers.gltf_files import feature_doc

    src = feature_doc(tmp_path).save(tmp_path / "features.gltf")
    from skin2gltf.io.gltf_read import read_gltf

    out = tmp_path / "out.glb"
    write_gltf(read_gltf(src), out)
    assert_valid(out)
    raw = Raw(out)
    (anim,) = raw.json["animations"]
    kinds = set()
    for ch in anim["channels"]:
        if ch["target"]["path"] == "weights":
            acc = raw.json["accessors"][anim["samplers"][ch["sampler"]]["output"]]
            kinds.add((acc["componentType"], acc.get("normalized", False)))
    # The STEP channel switches between 0 and 1: one byte a weight; the other ramps: float.
    assert kinds == {(5120, True), (5126, False)}
    times = [0.0, 0.4, 1.0, 1.7, 2.5]
    assert_matches_reference(out, times, atol=1e-6, engine=engine)


def test_normalized_ints_round_trip_through_our_reader(tmp_path):
    from skin2gltf.io.gltf_read import read_gltf

    rig, chans, rot = lattice_rig()
    out = tmp_path / "lattice.gltf"
    write_gltf(rig, out)
    back = read_gltf(out).animations[0]
    for i in rot[:-1]:
        got = next(c for c in back.channels if c.node == chans[i].node and c.path == "rotation")
        sign = np.where(np.sum(got.values * chans[i].values, axis=1) < 0, -1.0, 1.0)[:, None]
        np.testing.assert_array_equal(got.values * sign, chans[i].values)
