"""Mesh helpers against plain references."""

import numpy as np
import pytest

from skin2gltf.geometry import unique_edges


def _pairs(faces) -> list[list[int]]:
    return [list(e) for e in sorted({tuple(sorted((int(a), int(b)))) for f in faces
                                      for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))
                                      if a != b})]


@pytest.mark.parametrize("offset", [0, 2**31 - 60, 2**31 - 50, 2**40])
def test_unique_edges_equals_a_set_of_sorted_pairs(offset):
    # Offsets put the largest index on both sides of the 2^31 switch to np.unique(axis=0).
    rng = np.random.default_rng(2)
    faces = rng.integers(0, 50, size=(400, 3)) + offset
    faces[:5, 1] = faces[:5, 0]  # degenerate triangles: their zero-length edge is dropped
    got = unique_edges(faces)
    assert got.dtype == np.int64 and got.tolist() == _pairs(faces)
    # A flat list of corners and float indices are triangles too.
    assert unique_edges(faces.ravel().astype(np.float64)).tolist() == _pairs(faces)
    for empty in (np.zeros((0, 3), dtype=np.int64), [[3, 3, 3]]):
        e = unique_edges(empty)
        assert e.shape == (0, 2) and e.dtype == np.int64
