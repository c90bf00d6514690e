"""Tests of the JavaScript oracles themselves (tests/helpers/oracles.py, tests/js/*.mjs).

The three.js replay is checked against a small, independent numpy evaluation of the glTF rules
(written here from the glTF 2.0 specification, not from skin2gltf), on the Khronos samples and on
tiny files built by hand with pygltflib as .glb, as .gltf with data URIs and as .gltf with an
external .bin.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib
import pytest
from helpers.oracles import ENGINES, OracleError, assert_valid, replay, replay_info, validate
from helpers.paths import SAMPLES, needs_samples
from helpers.spec_eval import (
    accessor,
    assert_matches_reference,
    load_gltf,
)

SIMPLE_SKIN = SAMPLES / "SimpleSkin.gltf"
RIGGED_SIMPLE = SAMPLES / "RiggedSimple.gltf"


# --- tiny files built by hand ---------------------------------------------------------------

# Four vertices; 0 and 1 on joint 0, 2 on joint 1, 3 half/half; one morph target lifting vertex 3.
TINY_POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float32)
TINY_MORPH = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1]], dtype=np.float32)
TINY_JOINTS = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]], dtype=np.uint8)
TINY_WEIGHTS = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0.5, 0.5, 0, 0]], np.float32)
TINY_INDICES = np.array([0, 1, 2, 1, 3, 2], dtype=np.uint16)
TINY_IBM = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
TINY_IBM[1, 3, 1] = -1.0  # column-major storage of translate(0, -1, 0)
TINY_KEYS = np.array([0.0, 1.0], dtype=np.float32)
TINY_J1_TRANSLATION = np.array([[0, 1, 0], [2, 1, 0]], dtype=np.float32)
TINY_MORPH_WEIGHTS = np.array([0.0, 1.0], dtype=np.float32)
PLAIN_OFFSET = np.array([5.0, 0.0, 0.0])


def tiny_expected(t: float, kind: str = "skinned") -> np.ndarray:
    """Closed form for the tiny file: joint 1 moves by (2s, 0, 0), morph weight s, s = clamp(t)."""
    s = min(max(t, 0.0), 1.0)
    if kind == "plain":
        return TINY_POSITIONS.astype(np.float64) + PLAIN_OFFSET
    return np.array([[0, 0, 0], [1, 0, 0], [2 * s, 1, 0], [1 + s, 1, s]], dtype=np.float64)


def build_tiny(mesh_node_translation: list[float] | None = None) -> tuple[pygltflib.GLTF2, bytes]:
    """The tiny skinned + morphed + plain-mesh asset, all data in one binary blob."""
    blob = bytearray()
    views: list[pygltflib.BufferView] = []

    def add(arr: np.ndarray, target: int | None = None) -> int:
        while len(blob) % 4:
            blob.append(0)
        views.append(
            pygltflib.BufferView(
                buffer=0, byteOffset=len(blob), byteLength=arr.nbytes, target=target
            )
        )
        blob.extend(arr.tobytes())
        return len(views) - 1

    ARRAY, ELEMENT = pygltflib.ARRAY_BUFFER, pygltflib.ELEMENT_ARRAY_BUFFER
    F, U8, U16 = pygltflib.FLOAT, pygltflib.UNSIGNED_BYTE, pygltflib.UNSIGNED_SHORT
    pmin, pmax = TINY_POSITIONS.min(0).tolist(), TINY_POSITIONS.max(0).tolist()
    accessors = [
        pygltflib.Accessor(
            bufferView=add(TINY_POSITIONS, ARRAY),
            componentType=F,
            count=4,
            type="VEC3",
            min=pmin,
            max=pmax,
        ),
        pygltflib.Accessor(
            bufferView=add(TINY_JOINTS, ARRAY), componentType=U8, count=4, type="VEC4"
        ),
        pygltflib.Accessor(
            bufferView=add(TINY_WEIGHTS, ARRAY), componentType=F, count=4, type="VEC4"
        ),
        pygltflib.Accessor(
            bufferView=add(TINY_MORPH, ARRAY),
            componentType=F,
            count=4,
            type="VEC3",
            min=TINY_MORPH.min(0).tolist(),
            max=TINY_MORPH.max(0).tolist(),
        ),
        pygltflib.Accessor(
            bufferView=add(TINY_INDICES, ELEMENT), componentType=U16, count=6, type="SCALAR"
        ),
        pygltflib.Accessor(bufferView=add(TINY_IBM), componentType=F, count=2, type="MAT4"),
        pygltflib.Accessor(
            bufferView=add(TINY_KEYS), componentType=F, count=2, type="SCALAR", min=[0.0], max=[1.0]
        ),
        pygltflib.Accessor(
            bufferView=add(TINY_J1_TRANSLATION), componentType=F, count=2, type="VEC3"
        ),
        pygltflib.Accessor(
            bufferView=add(TINY_MORPH_WEIGHTS), componentType=F, count=2, type="SCALAR"
        ),
    ]
    skinned_prim = pygltflib.Primitive(
        attributes=pygltflib.Attributes(POSITION=0, JOINTS_0=1, WEIGHTS_0=2),
        targets=[{"POSITION": 3}],
        indices=4,
    )
    plain_prim = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=0), indices=4)
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0", generator="skin2gltf tests/test_oracles.py"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0, 1, 3])],
        nodes=[
            pygltflib.Node(name="skinned", mesh=0, skin=0, translation=mesh_node_translation),
            pygltflib.Node(name="j0", children=[2]),
            pygltflib.Node(name="j1", translation=[0.0, 1.0, 0.0]),
            pygltflib.Node(name="plain", mesh=1, translation=PLAIN_OFFSET.tolist()),
        ],
        meshes=[
            pygltflib.Mesh(name="skinned_mesh", primitives=[skinned_prim], weights=[0.0]),
            pygltflib.Mesh(name="plain_mesh", primitives=[plain_prim]),
        ],
        skins=[pygltflib.Skin(joints=[1, 2], inverseBindMatrices=5, skeleton=1)],
        animations=[
            pygltflib.Animation(
                name="move",
                samplers=[
                    pygltflib.AnimationSampler(input=6, output=7, interpolation="LINEAR"),
                    pygltflib.AnimationSampler(input=6, output=8, interpolation="LINEAR"),
                ],
                channels=[
                    pygltflib.AnimationChannel(
                        sampler=0,
                        target=pygltflib.AnimationChannelTarget(node=2, path="translation"),
                    ),
                    pygltflib.AnimationChannel(
                        sampler=1, target=pygltflib.AnimationChannelTarget(node=0, path="weights")
                    ),
                ],
            )
        ],
        accessors=accessors,
        bufferViews=views,
        buffers=[pygltflib.Buffer(byteLength=len(blob))],
    )
    return gltf, bytes(blob)


def write_tiny(folder: Path, kind: str, **kw: Any) -> Path:
    """Write the tiny asset as 'glb', 'datauri' (.gltf) or 'external' (.gltf + .bin)."""
    gltf, blob = build_tiny(**kw)
    if kind == "glb":
        gltf.set_binary_blob(blob)
        out = folder / "tiny.glb"
        gltf.save_binary(str(out))
    elif kind == "datauri":
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(
            blob
        ).decode("ascii")
        out = folder / "tiny_embedded.gltf"
        gltf.save_json(str(out))
    elif kind == "external":
        # A space in the name checks that URIs are percent-decoded before the file is read.
        (folder / "tiny data.bin").write_bytes(blob)
        gltf.buffers[0].uri = "tiny%20data.bin"
        out = folder / "tiny_external.gltf"
        gltf.save_json(str(out))
    else:
        raise ValueError(kind)
    return out


# --- validator ------------------------------------------------------------------------------------


@needs_samples
def test_validator_on_khronos_samples() -> None:
    simple, rigged = validate([SIMPLE_SKIN, RIGGED_SIMPLE])
    assert simple["numErrors"] == 0 and rigged["numErrors"] == 0
    # Known, harmless findings in these third-party files (see shared/samples/gltf/SOURCES.md).
    assert {m["code"] for m in simple["messages"] if m["severity"] == 1} == {
        "ACCESSOR_JOINTS_USED_ZERO_WEIGHT"
    }
    assert {m["code"] for m in rigged["messages"] if m["severity"] == 1} == {
        "NODE_SKINNED_MESH_NON_ROOT"
    }
    assert simple["info"]["hasSkins"] and simple["info"]["animationCount"] == 1
    with pytest.raises(AssertionError, match="NODE_SKINNED_MESH_NON_ROOT"):
        assert_valid(RIGGED_SIMPLE)
    assert_valid(RIGGED_SIMPLE, ignore=["NODE_SKINNED_MESH_NON_ROOT"])


@pytest.mark.parametrize("kind", ["glb", "datauri", "external"])
def test_tiny_files_are_valid(tmp_path: Path, kind: str) -> None:
    report = assert_valid(write_tiny(tmp_path, kind))
    storage = {"glb": "glb", "datauri": "data-uri", "external": "external"}[kind]
    assert [r["storage"] for r in report["info"]["resources"]] == [storage]
    assert report["info"]["hasMorphTargets"] and report["info"]["hasSkins"]


def test_validator_reads_the_external_bin(tmp_path: Path) -> None:
    path = write_tiny(tmp_path, "external")
    blob = (tmp_path / "tiny data.bin").read_bytes()
    (tmp_path / "tiny data.bin").write_bytes(blob[:-8])  # shorter than buffer.byteLength
    report = validate(path)[0]
    assert report["numErrors"] > 0
    assert "BUFFER_BYTE_LENGTH_MISMATCH" in {m["code"] for m in report["messages"]}
    (tmp_path / "tiny data.bin").unlink()
    report = validate(path)[0]
    assert "IO_ERROR" in {m["code"] for m in report["messages"] if m["severity"] == 0}


def test_validator_reports_accessor_count_mismatch(tmp_path: Path) -> None:
    gltf, blob = build_tiny()
    # JOINTS_0 / WEIGHTS_0 now say 3 elements while POSITION has 4.
    gltf.accessors[1].count = 3
    gltf.accessors[2].count = 3
    gltf.set_binary_blob(blob)
    path = tmp_path / "broken.glb"
    gltf.save_binary(str(path))
    report = validate(path)[0]
    errors = {m["code"] for m in report["messages"] if m["severity"] == 0}
    assert "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT" in errors, report["messages"]
    with pytest.raises(AssertionError, match="MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT"):
        assert_valid(path)


# --- replay ---------------------------------------------------------------------------------------


@needs_samples
def test_simple_skin_at_t0_is_the_decoded_rest_pose() -> None:
    doc = json.loads(SIMPLE_SKIN.read_text())
    prim = doc["meshes"][0]["primitives"][0]
    acc = doc["accessors"][prim["attributes"]["POSITION"]]
    view = doc["bufferViews"][acc["bufferView"]]
    data = base64.b64decode(doc["buffers"][view["buffer"]]["uri"].split(",", 1)[1])
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    rest = np.frombuffer(data, "<f4", acc["count"] * 3, start).reshape(-1, 3).astype(np.float64)
    # The bind pose: both joints' world matrices times their inverse bind matrices are identity.
    ibm = accessor(doc, load_gltf(SIMPLE_SKIN)[1], doc["skins"][0]["inverseBindMatrices"])
    np.testing.assert_allclose(ibm.reshape(-1, 4, 4)[:, 3, :3], [[0, -1, 0], [0, -1, 0]])

    rep = replay(SIMPLE_SKIN, [0.0, 1.0, 2.0, 5.5])
    assert rep["clip"] == "animation_0" and rep["duration"] == pytest.approx(5.5)
    (mesh,) = rep["meshes"]
    assert mesh["is_skinned"] and mesh["positions"].shape == (4, 10, 3)
    np.testing.assert_allclose(mesh["positions"][0], rest, rtol=0, atol=1e-12)
    moved = np.abs(mesh["positions"][1] - rest).max(axis=1)
    assert moved[:2].max() < 1e-12  # the two bottom vertices belong to the root joint only
    assert moved[2:].max() > 0.2  # the others bend with joint 1
    np.testing.assert_allclose(mesh["positions"][3], rest, atol=1e-6)  # last key is rest again


@needs_samples
def test_simple_skin_matches_reference() -> None:
    times = [0.0, 0.25, 0.5, 1.0, 1.3, 2.75, 4.0, 5.5, 7.0]
    assert_matches_reference(SIMPLE_SKIN, times, atol=1e-9)


@needs_samples
def test_rigged_simple_matches_reference() -> None:
    # First key at 0.0417 s: t = 0 must clamp to it; t = duration gives the last key.
    info = replay_info(RIGGED_SIMPLE)
    (anim,) = info["animations"]
    times = [0.0, 0.3, 1.0, 1.51, anim["duration"], 3.0]
    rep = assert_matches_reference(RIGGED_SIMPLE, times, atol=1e-9)
    pos = rep["meshes"][0]["positions"]
    assert np.abs(pos[3] - pos[0]).max() > 0.1  # it does bend
    # The skinned mesh sits under two matrix nodes; three binds with the identity and lets its
    # matrixWorld cancel out (AttachedBindMode), so those matrices must not show up.
    (m,) = info["meshes"]
    assert m["isSkinned"] and m["bindMode"] == "attached"
    assert m["bindMatrix"] == np.eye(4).ravel().tolist()
    assert not np.allclose(np.array(m["matrixWorld"]).reshape(4, 4), np.eye(4))


@needs_samples
def test_babylon_rigged_simple_matches_reference() -> None:
    # Babylon skins on the CPU in float32: 1e-6 here is float32 rounding of ~1 m positions.
    times = [0.0, 0.3, 1.0, 1.51, replay_info(RIGGED_SIMPLE)["animations"][0]["duration"], 3.0]
    rep = assert_matches_reference(RIGGED_SIMPLE, times, atol=1e-6, engine="babylon")
    assert rep["meshes"][0]["bone_influencers"] == 4


@pytest.mark.parametrize("kind", ["glb", "datauri", "external"])
def test_tiny_replay_all_storages(tmp_path: Path, kind: str, engine: str) -> None:
    path = write_tiny(tmp_path, kind)
    times = [-1.0, 0.0, 0.25, 0.5, 1.0, 2.0]
    atol = 1e-12 if engine == "three" else 1e-6  # Babylon's CPU skinning is float32
    rep = replay(path, times, clip="move", engine=engine)
    assert rep["clip"] == "move" and rep["duration"] == 1.0
    by_node = {m["node"]: m for m in rep["meshes"]}
    assert sorted(by_node) == [0, 3]
    assert by_node[0]["is_skinned"] and not by_node[3]["is_skinned"]
    assert by_node[0]["morph_target_count"] == 1
    for ti, t in enumerate(times):
        # t == duration (1.0) and past it give the LAST key; before 0 the first.
        np.testing.assert_allclose(by_node[0]["positions"][ti], tiny_expected(t), atol=atol)
        np.testing.assert_allclose(
            by_node[3]["positions"][ti], tiny_expected(t, "plain"), atol=atol
        )
    by_index = replay(path, times, clip=0, engine=engine)
    np.testing.assert_array_equal(by_index["meshes"][0]["positions"], rep["meshes"][0]["positions"])


def test_skinned_mesh_node_transform_is_ignored(tmp_path: Path, engine: str) -> None:
    path = write_tiny(tmp_path, "glb", mesh_node_translation=[0.0, 10.0, 0.0])
    report = validate(path)[0]
    assert "NODE_SKINNED_MESH_LOCAL_TRANSFORMS" in {m["code"] for m in report["messages"]}
    rep = replay(path, [0.5, 1.0], engine=engine)
    skinned = next(m for m in rep["meshes"] if m["is_skinned"])
    for ti, t in enumerate([0.5, 1.0]):
        np.testing.assert_allclose(skinned["positions"][ti], tiny_expected(t),
                                   atol=1e-12 if engine == "three" else 1e-6)


def test_replay_nodes_and_unknown_clip(tmp_path: Path) -> None:
    path = write_tiny(tmp_path, "glb")
    rep = replay(path, [0.5], nodes=True)
    np.testing.assert_allclose(rep["nodes"][2][0][:3, 3], [1.0, 1.0, 0.0])
    np.testing.assert_allclose(rep["nodes"][3][0][:3, 3], PLAIN_OFFSET)
    for engine in ENGINES:
        with pytest.raises(OracleError, match="no clip named"):
            replay(path, [0.0], clip="nope", engine=engine)


def test_replay_without_animation_gives_rest_pose(tmp_path: Path, engine: str) -> None:
    gltf, blob = build_tiny()
    gltf.animations = []
    gltf.set_binary_blob(blob)
    path = tmp_path / "still.glb"
    gltf.save_binary(str(path))
    rep = replay(path, [0.0, 3.0], engine=engine)
    assert rep["clip"] is None and rep["duration"] == 0.0
    skinned = next(m for m in rep["meshes"] if m["is_skinned"])
    for ti in range(2):
        np.testing.assert_allclose(skinned["positions"][ti], tiny_expected(0.0),
                                   atol=1e-12 if engine == "three" else 1e-6)


@pytest.mark.parametrize("engine, message", [("three", "Failed to load buffer"),
                                             ("babylon", "no such file")])
def test_replay_missing_external_bin_fails_loudly(tmp_path: Path, engine: str,
                                                  message: str) -> None:
    path = write_tiny(tmp_path, "external")
    (tmp_path / "tiny data.bin").unlink()
    with pytest.raises(OracleError, match=message):
        replay(path, [0.0], engine=engine)
