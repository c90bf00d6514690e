"""The fused DQS and CoR kernels: one kernel per influence count up to fastrigid.UNROLLED, its
influence loops unrolled, and one that loops over any count beyond. An influence of weight 0
changes no bit of a bake (its signed weight is +-0: a sum plus +-0 is the sum), so a rig padded
with such influences bakes the same bits through every kernel as the rig itself, whose bake
test_fastrigid_reference pins against the papers' formulas. The padding goes between a vertex's
second and third influences, so that a kernel that dropped an influence at either end would
drop a real one, and its random joints add (pivot, joint) pairs to the hemisphere signs'
table."""

import numpy as np
import pytest
from helpers.rigs import hard_rig

from skin2gltf import fastrigid, fastskin

numba_only = pytest.mark.skipif(fastskin.backend() != "numba", reason="needs numba")
V, F = fastskin.TILE + 3, 11  # a short last tile; 11 frames: a short last block at each width


def bake(method, rig, joints, weights):
    p, n, _, _, mats, centres, valid = rig
    cen = (centres, valid) if method == "cor" else None
    out = np.full((F, V, 3), np.nan, np.float32)
    nout = np.full_like(out, np.nan)
    fastrigid.RigidBlender(method, p, joints, weights, n, cen).into(out, mats, nout)
    return out, nout


@numba_only
@pytest.mark.parametrize("scaled", [False, True], ids=["rigid", "scaled"])
@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_zero_weight_influences_change_no_bit(method, scaled):
    rig = hard_rig(31, V, F, scaled=scaled)
    j, w, joint_count = rig[2], rig[3], rig[4].shape[1]
    assert j.shape[1] == 4
    want = bake(method, rig, j, w)
    rng = np.random.default_rng(5)
    for count in (5, fastrigid.UNROLLED + 1):  # unrolled, then the loop
        pad = count - j.shape[1]
        pj = np.hstack([j[:, :2], rng.integers(0, joint_count, size=(V, pad)), j[:, 2:]])
        pw = np.hstack([w[:, :2], np.zeros((V, pad)), w[:, 2:]])
        got = bake(method, rig, pj, pw)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]), count
    counts = {key[3] for key in fastrigid._kernels}
    assert {4, 5, 0} <= counts  # the unrolled kernels and the loop ran
