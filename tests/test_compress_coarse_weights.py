"""Coarse 16-bit weights (``convert --compress``): the vertices whose joints move alike keep
weights on whole multiples of 256 (low bytes the codec stores in next to nothing), chosen by
how far that moves them, posed by independent float64 skinning (helpers/reference.py); the
rows still sum to exactly 65535 (KHR_mesh_quantization's normalized integers)."""

from __future__ import annotations

import numpy as np
from helpers.reference import lbs, skin_matrices, world_frames
from helpers.rigs import star_rig

from skin2gltf.compress import coarse_weights, dense_key_times
from skin2gltf.quantized import Geometry, dequantize_weights, quantize_weights


def test_coarse_rows_sum_to_the_largest_integer_on_whole_high_bytes():
    rng = np.random.default_rng(5)
    w = rng.random((3000, 4)) ** 2
    w /= w.sum(axis=1, keepdims=True)
    coarse = rng.random(3000) < 0.5
    q = quantize_weights(w, 16, coarse).astype(np.int64)
    assert np.all(q.sum(axis=1) == 65535)
    big = np.argmax(w, axis=1)
    others = np.ones_like(q, bool)
    others[np.arange(len(w)), big] = False
    assert np.all(q[coarse][others[coarse]] % 256 == 0)
    assert np.all(q[coarse, big[coarse]] % 256 == 255)
    fine = quantize_weights(w, 16)
    np.testing.assert_array_equal(q[~coarse], fine[~coarse])  # the others as before
    assert np.abs(q[coarse] / 65535 - w[coarse])[others[coarse]].max() <= 128 / 65535 + 1e-12


def _moved(rig, coarse: np.ndarray) -> np.ndarray:
    """Per vertex, the largest distance coarse weights move it over the clip's chosen times and
    at rest, by the reference skinning."""
    m, skin = rig.meshes[0], rig.skins[0]
    stored = dequantize_weights(quantize_weights(m.weights, 16, coarse))
    worst = np.zeros(len(m.positions))
    for clip in (rig.animations[0], None):
        times = dense_key_times(clip) if clip is not None else np.zeros(1)
        world = world_frames(rig.skeleton, clip, times)
        mats = skin_matrices(world, skin.joints, skin.inverse_binds)
        a = lbs(m.positions, m.joints, m.weights, mats)
        b = lbs(m.positions, m.joints, stored, mats)
        worst = np.maximum(worst, np.linalg.norm(a - b, axis=-1).max(axis=0))
    return worst


def test_coarse_vertices_are_those_that_move_within_the_limit():
    rig = star_rig(6, 3, vertices=400, seed=7)
    every = np.ones(400, bool)
    moved = _moved(rig, every)
    s = np.sort(moved)
    limit = float(s[199] + s[200]) / 2  # halfway between two vertices: no tie
    chosen = coarse_weights(rig, limit)[0]
    assert 0 < chosen.sum() < 400
    np.testing.assert_array_equal(chosen, moved <= limit)
    # The stored file's vertices: the chosen coarse, the others at full precision.
    stored = Geometry({}, 16, {0: chosen}).weights(rig.meshes[0].weights, 0)
    assert np.all(_moved(rig, chosen) <= limit + 1e-12)
    np.testing.assert_array_equal(stored[~chosen], quantize_weights(rig.meshes[0].weights,
                                                                    16)[~chosen])
