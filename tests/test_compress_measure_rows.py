"""skin2gltf.compress measures by products on the rows of a mesh's skinning (no numba): the
check of the delivered file (``delivery_errors``) and the geometry's trials (``MeshErrors``, one
product on the difference of the rows) against every vertex posed by the frame loop
(:func:`skin2gltf.evaluate.evaluate`), on a rig of two meshes, one with morph targets, in many
small blocks of rows and vertices, each candidate moving one vertex most."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers.rigs import star_rig

from skin2gltf import compress
from skin2gltf.evaluate import evaluate
from skin2gltf.keyerror import Poser
from skin2gltf.rig import Animation, Channel
from skin2gltf.skinning import flat_view


def _rig():
    """A star rig's blob as two meshes: the first with two morph targets driven by a clip."""
    rig = star_rig(7, 3, vertices=240, seed=11)
    m = rig.meshes[0]
    rng = np.random.default_rng(4)
    targets = [{"POSITION": rng.normal(size=m.positions.shape) * 0.2} for _ in range(2)]
    morphed = replace(m, name="morphed", targets=targets, morph_weights=np.array([0.3, 0.0]),
                      node=0)
    plain = replace(m, name="plain", positions=m.positions + 1.5)
    clip = rig.animations[0]
    end = float(max(c.times[-1] for c in clip.channels))
    weights = Channel(0, "weights", np.array([0.0, end / 2, end]),
                      np.array([[0.0, 1.0], [1.0, -0.5], [0.2, 0.7]]))
    clip = replace(clip, channels=[*clip.channels, weights])
    return replace(rig, meshes=[morphed, plain], animations=[clip])


def _posed(rig, clip, times):
    frames = list(evaluate(rig, clip, times))
    return [np.concatenate([f.positions[k] for f in frames]) for k in range(len(rig.meshes))]


@pytest.fixture
def small_blocks(monkeypatch):
    """Rows in blocks of a few vertices and posed a few vertices at a time: a block or a
    step left out would miss the vertex each candidate moves most."""
    monkeypatch.setattr(Poser, "_ROWS_BYTES", 32 * 7 * 3 * 9)
    monkeypatch.setattr(compress, "_POSED_BYTES", 100)  # a vertex or two a step


def _moved(rig, mesh, vertex, by, target=None):
    """``rig`` with one vertex of one mesh moved by ``by`` (its rest position, or a morph
    target's delta)."""
    meshes = list(rig.meshes)
    m = meshes[mesh]
    if target is None:
        p = m.positions.copy()
        p[vertex] += by
        meshes[mesh] = replace(m, positions=p)
    else:
        d = m.targets[target]["POSITION"].copy()
        d[vertex] += by
        meshes[mesh] = replace(m, targets=[{"POSITION": d} if i == target else t
                                           for i, t in enumerate(m.targets)])
    return replace(rig, meshes=meshes)


def _with_keys_changed(rig):
    clip = rig.animations[0]
    channels = [replace(c, values=c.values * 1.01) if c.path == "translation" else c
                for c in clip.channels]
    return replace(rig, animations=[replace(clip, channels=channels)])


@pytest.mark.parametrize("mesh, vertex, target", [(0, 0, None), (0, 239, 1), (1, 123, None),
                                                  (1, 239, None)])
def test_the_check_is_the_largest_distance_over_every_vertex_and_time(small_blocks, mesh,
                                                                      vertex, target):
    rig = _rig()
    delivered = _with_keys_changed(_moved(rig, mesh, vertex, [0.0, 0.4, 0.0], target))
    (e,) = compress.delivery_errors(rig, delivered)
    clip = rig.animations[0]
    times = compress.measure_times(clip, delivered.animations[0], rig)
    a, b = _posed(rig, clip, times), _posed(delivered, delivered.animations[0], times)
    want = max(float(np.linalg.norm(x - y, axis=2).max()) for x, y in zip(a, b, strict=True))
    flat = np.concatenate([x.reshape(-1, 3) for x in a])
    assert e.times == times.size
    assert e.worst == pytest.approx(want, rel=1e-10)
    assert e.diagonal == pytest.approx(np.linalg.norm(flat.max(axis=0) - flat.min(axis=0)),
                                       rel=1e-12)


@pytest.mark.parametrize("mesh, vertex, target", [(0, 5, None), (0, 239, 0), (1, 239, None)])
def test_mesh_errors_are_each_meshs_largest_distance_at_the_choosing_times(small_blocks, mesh,
                                                                           vertex, target):
    rig = _rig()
    candidate = _moved(rig, mesh, vertex, [0.01, 0.0, -0.02], target)
    got = compress.MeshErrors(rig)(candidate)
    want = np.zeros(len(rig.meshes))
    for clip in [*rig.animations, Animation(None)]:
        times = compress.dense_key_times(clip)
        for k, (x, y) in enumerate(zip(_posed(rig, clip, times), _posed(candidate, clip, times),
                                       strict=True)):
            want[k] = max(want[k], float(np.linalg.norm(x - y, axis=2).max()))
    assert want[mesh] > 0 and want[1 - mesh] == 0.0
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=0.0)


def test_mesh_errors_of_rounded_weights_match_the_frame_loop(small_blocks):
    rig = _rig()
    candidate = compress._with_weights(rig, 8)
    got = compress.MeshErrors(rig)(candidate)
    clip = rig.animations[0]
    times = compress.dense_key_times(clip)
    want = [float(np.linalg.norm(x - y, axis=2).max())
            for x, y in zip(_posed(rig, clip, times), _posed(candidate, clip, times),
                            strict=True)]
    rest = [float(np.linalg.norm(x - y, axis=2).max())
            for x, y in zip(_posed(rig, None, [0.0]), _posed(candidate, None, [0.0]),
                            strict=True)]
    np.testing.assert_allclose(got, np.maximum(want, rest), rtol=1e-10)
    assert np.all(got > 0)


def test_the_rest_diagonal_is_the_frame_loops(small_blocks):
    rig = _rig()
    pts = np.concatenate([x.reshape(-1, 3) for x in _posed(rig, None, [0.0])])
    want = np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))
    assert compress._rest_diagonal(flat_view(rig)) == pytest.approx(want, rel=1e-12)
