"""The fast LBS kernel's positions, bit for bit, at every vector width: each coordinate is the
chain of float32 fused multiply-adds ``acc = fma(S_(c, r), a_r, acc)``, ``r = 0..3``, over the
vertex's non-zero influences in ascending joint order (ties in influence order), from
``acc = 0``, with ``a = (w p, w)`` and the matrices rounded to float32 once.

The reference (``tests/helpers/fma_chain.py``) is written with numpy: a float32 FMA is the
product of two float32 values (exact in a 64-bit mantissa) plus the float32 addend in
``np.longdouble`` (x87's 80 bits), rounded to float32; it skips where ``longdouble`` has fewer
bits. That pins what the kernel's docstring promises (the same bits whatever the width, tile or
register layout: the order of the FMAs is the result) and what the golden bakes rely on.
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


@pytest.fixture(scope="module")
def rig():
    """Two tiles and a bit, 6 influences of 11 joints (repeats within a vertex), zero weights,
    an unweighted vertex, 21 frames (a short last block at every width)."""
    rng = np.random.default_rng(28)
    v, k, nj, f = 2 * fastskin.TILE + 7, 6, 11, 21
    p = rng.normal(scale=3.0, size=(v, 3)) + [10.0, -4.0, 2.0]
    joints = rng.integers(0, nj, size=(v, k))
    w = rng.random((v, k))
    w[rng.random((v, k)) < 0.2] = 0.0
    w[5] = 0.0
    t = rng.normal(size=(f, nj, 3))
    q = quat.normalize(rng.normal(size=(f, nj, 4)))
    mats = transforms.matrix_from_trs(t, q, rng.uniform(0.5, 2.0, size=(f, nj, 3)))
    return p, joints, w, mats


@pytest.mark.parametrize("width", fastskin.WIDTHS)
def test_positions_are_the_fma_chain_in_joint_order(rig, width):
    p, joints, w, mats = rig
    want = fma_chain(p, joints, w, mats)
    out = np.full(want.shape, np.nan, np.float32)
    fastskin.Blender(p, joints, w).into(out, mats, width=width)
    assert np.array_equal(out, want), f"{np.count_nonzero(out != want)} coordinates differ"
