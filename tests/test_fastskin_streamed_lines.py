"""The fast LBS kernel's streamed rows: when every frame row of a block starts at the same place
in a cache line (``3 V`` a multiple of 16 floats, the output 16-byte aligned), a whole tile's
rows go from the transposed registers to memory a cache line at a time, and the rows' ends,
which share their lines with the neighbouring tiles, take ordinary stores. The positions must
still be the float32 FMA chain (``tests/helpers/fma_chain.py``) bit for bit, at every offset of
the rows in their cache lines, for whole and short tiles and frame blocks, and nothing outside
the output may be written; normals must match the unstreamed path and a float64 reference.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.fma_chain import fma_chain

from skin2gltf import fastskin, quat, transforms

pytestmark = [
    pytest.mark.skipif(fastskin.backend() != "numba", reason="needs numba"),
    pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63,
                       reason="np.longdouble cannot hold a float32 product exactly plus its sum"),
]

GUARD = 64  # NaN floats on each side of the output


@pytest.fixture(scope="module")
def rig():
    """Three whole tiles and a short one of 32 vertices (3 V a multiple of 16), 4 influences of
    11 joints (repeats, zero weights, unweighted vertices in later tiles, whose sums must not
    keep an earlier tile's), 37 frames (whole blocks and a short last one)."""
    rng = np.random.default_rng(2028)
    v, k, nj, f = 3 * fastskin.TILE + 32, 4, 11, 37
    p = rng.normal(scale=2.0, size=(v, 3)) + [3.0, -1.0, 5.0]
    n = rng.normal(size=(v, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    joints = rng.integers(0, nj, size=(v, k))
    w = rng.random((v, k))
    w[rng.random((v, k)) < 0.2] = 0.0
    w[[fastskin.TILE + 3, 3 * fastskin.TILE + 9]] = 0.0
    t = rng.normal(size=(f, nj, 3))
    q = quat.normalize(rng.normal(size=(f, nj, 4)))
    mats = transforms.matrix_from_trs(t, q, rng.uniform(0.5, 2.0, size=(f, nj, 3)))
    return p, n, joints, w, mats


def guarded(shape, shift):
    """A NaN-filled array inside a larger NaN buffer, ``shift`` floats past a 64-byte boundary."""
    size = int(np.prod(shape))
    raw = np.full(size + 2 * GUARD + 16, np.nan, np.float32)
    o = GUARD + (-raw.ctypes.data % 64) // 4 + shift
    return raw, raw[o : o + size].reshape(shape), o


@pytest.mark.parametrize("width", fastskin.WIDTHS)
@pytest.mark.parametrize("shift", [0, 4, 8, 12])
def test_streamed_rows_are_the_fma_chain_at_every_line_offset(monkeypatch, rig, width, shift):
    monkeypatch.setattr(fastskin, "STREAM_BYTES", 0)
    p, _, joints, w, mats = rig
    want = fma_chain(p, joints, w, mats)
    raw, out, o = guarded(want.shape, shift)
    fastskin.Blender(p, joints, w).into(out, mats, width=width)
    assert np.array_equal(out, want), f"{np.count_nonzero(out != want)} coordinates differ"
    assert np.isnan(raw[:o]).all() and np.isnan(raw[o + out.size :]).all(), "wrote outside"


@pytest.mark.parametrize("width", fastskin.WIDTHS)
@pytest.mark.parametrize("shift", [4, 8])
def test_streamed_normals_match_the_unstreamed_ones(monkeypatch, rig, width, shift):
    p, n, joints, w, mats = rig
    skin = fastskin.Blender(p, joints, w, n)
    shape = (mats.shape[0], p.shape[0], 3)
    plain, plain_n = np.empty(shape, np.float32), np.empty(shape, np.float32)
    monkeypatch.setattr(fastskin, "STREAM_BYTES", 1 << 40)
    skin.into(plain, mats, plain_n, width=width)
    monkeypatch.setattr(fastskin, "STREAM_BYTES", 0)
    _, out, _ = guarded(shape, shift)
    raw, nout, o = guarded(shape, 12 - shift)
    skin.into(out, mats, nout, width=width)
    assert np.array_equal(out, plain) and np.array_equal(nout, plain_n)
    assert np.isnan(raw[:o]).all() and np.isnan(raw[o + nout.size :]).all(), "wrote outside"
    # float64: blend the linear parts by the weights, then normalise.
    blend = np.einsum("vk,fvkij->fvij", w, mats[:, joints, :3, :3])
    ref = np.einsum("fvij,vj->fvi", blend, n)
    norm = np.linalg.norm(ref, axis=-1, keepdims=True)
    ref = np.divide(ref, norm, out=np.zeros_like(ref), where=norm > 0.0)  # unweighted: zero
    assert np.abs(nout - ref).max() < 1e-4
