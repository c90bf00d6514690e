"""Mesh helpers against plain references."""

import numpy as np

from skin2gltf.geometry import unique_edges


def test_unique_edges_equals_a_set_of_sorted_pairs():
    rng = np.random.default_rng(2)
    faces = rng.integers(0, 50, size=(400, 3))
    faces[:5, 1] = faces[:5, 0]  # degenerate triangles: their zero-length edge is dropped
    ref = sorted({tuple(sorted((int(a), int(b)))) for f in faces for a, b in
                  ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])) if a != b})
    got = unique_edges(faces)
    assert got.dtype == np.int64 and got.tolist() == [list(e) for e in ref]
    assert unique_edges(np.zeros((0, 3), dtype=np.int64)).shape == (0, 2)
    assert unique_edges([[3, 3, 3]]).shape == (0, 2)
