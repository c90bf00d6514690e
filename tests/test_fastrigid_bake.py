"""A DQS or CoR bake through the fused kernel (evaluate.bake_chunks) gives what the numpy
deformers give, to float32 rounding: on the cylinder and the sample characters, positions and
normals, in chunks that split the kernel's frame blocks; the CoR centres come from the
deformer's store, as for the numpy path."""

import dataclasses

import numpy as np
import pytest
from helpers.paths import SAMPLES, needs_samples

from skin2gltf import deformers, evaluate, fastskin, playback
from skin2gltf.deformers import Deformer
from skin2gltf.generate import cylinder
from skin2gltf.io.load import load_rig

numba_only = pytest.mark.skipif(fastskin.backend() != "numba", reason="needs numba")
EPS32 = 2.0**-24
FRAMES = 23  # with chunks of 7 frames: chunks of 7, 7, 7, 2, each a short block at every width


def rig_named(name):
    return cylinder() if name == "cylinder" else load_rig(SAMPLES / name)


def bake(rig, deformer, fused=True, frames_per_chunk=7, monkeypatch=None):
    anim = rig.animation(None)
    times = playback.clip_times(anim, 30.0)[:FRAMES]
    d = evaluate.as_deformer(deformer)
    if not fused:
        row = deformers.DEFORMERS[d.method]
        monkeypatch.setitem(deformers.DEFORMERS, d.method, dataclasses.replace(row, fused=False))
    got = [(p.copy(), n.copy()) for _, p, n in evaluate.bake_chunks(
        rig, anim, times, d, normals=True, frames_per_chunk=frames_per_chunk)]
    if not fused:
        monkeypatch.undo()
    return np.concatenate([p for p, _ in got]), np.concatenate([n for _, n in got])


CASES = ["cylinder", pytest.param("CesiumMan.glb", marks=needs_samples),
         pytest.param("Fox.glb", marks=needs_samples)]


@numba_only
@pytest.mark.parametrize("method", ["dqs", "cor"])
@pytest.mark.parametrize("name", CASES)
def test_fused_bake_is_the_numpy_bake_to_float32_rounding(name, method, monkeypatch):
    rig = rig_named(name)
    pos, nrm = bake(rig, method)
    ref, nref = bake(rig, method, fused=False, monkeypatch=monkeypatch)
    assert pos.shape == (min(FRAMES, pos.shape[0]), ref.shape[1], 3)
    # Measured: at most 3 ulps of the largest coordinate, normals 3e-7.
    assert np.abs(pos - ref).max() <= 8 * EPS32 * np.abs(ref).max()
    assert np.abs(nrm - nref).max() <= 8 * EPS32
    # Chunks of 7 frames against one chunk: each frame is computed from its own matrices.
    whole = bake(rig, method, frames_per_chunk=None)
    assert np.array_equal(whole[0], pos) and np.array_equal(whole[1], nrm)


@numba_only
def test_cor_centres_come_from_the_deformers_store(monkeypatch):
    rig = rig_named("cylinder")
    store: dict = {}
    first = bake(rig, Deformer("cor", cache=store))
    keys = {deformers.cor_cache_key(m) for m in rig.meshes}
    assert keys <= set(store)

    def refuse(*args, **kwargs):
        raise AssertionError("the centres were computed again")

    monkeypatch.setattr(deformers, "cor_centers", refuse)
    again = bake(rig, Deformer("cor", cache=store))
    assert np.array_equal(first[0], again[0])
