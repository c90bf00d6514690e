"""skin2gltf.simplify measures a clip with the skinning matrices its bound keeps for the dense
grid (no second sampling of the input clip): they must be those the frame loop's
:func:`skin2gltf.evaluate.matrices` makes at the same times, bit for bit, so that the keys
chosen and the figures reported stay what they were."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.rigs import star_rig

from skin2gltf.evaluate import matrices
from skin2gltf.keyerror import spread_times
from skin2gltf.simplify import _Bound, _Prepared, dense_times


@pytest.mark.parametrize("count", [2, 9, 40, 10_000])
def test_the_bounds_skinning_matrices_are_the_frame_loops(count):
    prep = _Prepared.of(star_rig(6, 3, vertices=50, seed=3))
    clip = prep.rig.animations[0]
    grid = dense_times(clip)
    bound = _Bound(prep.rig, clip, grid, prep.corners, prep.used)
    times = spread_times(grid, count)
    assert 2 <= times.size <= grid.size
    want = matrices(prep.rig, clip, times)[1][..., :3, :]
    assert np.array_equal(bound.skinning(times), want)
