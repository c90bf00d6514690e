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


def test_unique_edges_past_the_int64_pair_code():
    # Indices near 4e9: lo * n + hi would pass 2^63, so the pair code must not be used.
    faces = np.array([[0, 1, 2], [2, 1, 3]]) + 4_000_000_000
    assert unique_edges(faces).tolist() == _pairs(faces)


# ---------------------------------------------------------------- closedness and volume
# References: trimesh's watertight and winding tests, and volumes in closed form.

TETRA = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TETRA_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward


def _trimesh_closed(positions, faces) -> bool:
    import trimesh

    m = trimesh.Trimesh(positions, faces, process=True)
    return bool(m.is_watertight and m.is_winding_consistent)


def test_is_closed_agrees_with_trimesh_on_a_tetrahedron_and_its_defects():
    from skin2gltf.geometry import is_closed

    cases = {
        "closed": (TETRA, TETRA_FACES),
        "one face off": (TETRA, TETRA_FACES[:3]),
        "one face flipped": (TETRA, np.vstack([TETRA_FACES[:3], TETRA_FACES[3, ::-1]])),
    }
    for name, (p, f) in cases.items():
        assert is_closed(p, f) == _trimesh_closed(p, f), name
    assert is_closed(TETRA, TETRA_FACES) and not is_closed(TETRA, TETRA_FACES[:3])
    # Indices as floats (as JSON gives them) and as uint16 (as glTF stores them) are triangles.
    assert is_closed(TETRA, TETRA_FACES.astype(np.float64))
    assert is_closed(TETRA, TETRA_FACES.astype(np.uint16))
    assert not is_closed(TETRA, np.zeros((0, 3), dtype=np.int64))


def test_is_closed_refuses_degenerate_triangles_whatever_corner_repeats():
    from skin2gltf.geometry import is_closed

    # Alone, each degenerate triangle uses its edges once each way: only the degenerate
    # test can call it open.
    for tri in ([0, 0, 1], [0, 1, 0], [1, 0, 0]):
        assert not is_closed(TETRA, [tri]), tri


def test_is_closed_refuses_an_edge_shared_by_four_triangles():
    from skin2gltf.geometry import is_closed

    # Two tetrahedra sharing their edge 2-3 (highest indices, so the repeated directed
    # edges are not the smallest): every edge has a way back, but 2-3 is used twice each way.
    p = np.vstack([TETRA, [[0.0, 0, -1], [-1, 0, 0]]])  # 4, 5 the second tetrahedron
    f2 = np.array([[4, 2, 5], [4, 5, 3], [4, 3, 2], [5, 2, 3]])
    # Orient the second outward: its volume must be positive.
    from skin2gltf.geometry import signed_volume
    if signed_volume(p, f2) < 0:
        f2 = f2[:, ::-1]
    faces = np.vstack([TETRA_FACES, f2])
    assert is_closed(p, TETRA_FACES) and is_closed(p[[0, 1, 2, 3, 4, 5]], f2)
    assert not is_closed(p, faces)


def test_is_closed_welds_within_the_tolerance_given():
    from skin2gltf.geometry import is_closed

    # The tetrahedron with each face's corners stored apart, 1e-3 from where they belong.
    rng = np.random.default_rng(3)
    corners = TETRA[TETRA_FACES.ravel()] + rng.uniform(-1e-3, 1e-3, size=(12, 3))
    faces = np.arange(12).reshape(4, 3)
    assert not is_closed(corners, faces)  # default tolerance, 1e-6 of the diagonal
    assert is_closed(corners, faces, tolerance=1e-2)


def test_signed_volume_closed_forms_in_float64_whatever_the_input_type():
    from skin2gltf.geometry import signed_volume

    assert signed_volume(TETRA, TETRA_FACES) == pytest.approx(1 / 6, abs=1e-15)
    assert signed_volume(TETRA, TETRA_FACES[:, ::-1]) == pytest.approx(-1 / 6, abs=1e-15)
    # Float indices, and frames on a leading axis: a tetrahedron scaled by s has s^3 / 6.
    s = np.array([1.0, 2.0, 0.5])
    got = signed_volume(s[:, None, None] * TETRA, TETRA_FACES.astype(np.float64))
    assert got.shape == (3,) and np.allclose(got, s**3 / 6, rtol=1e-15)
    # float32 positions are computed in float64: a tetrahedron far from the origin, whose
    # float32 products would cancel, keeps the exact volume of its float32 corners.
    far = (TETRA * np.float32(1e-3) + np.float32(1000.0)).astype(np.float32)
    exact = np.linalg.det((far[1:] - far[0]).astype(np.float64)) / 6.0  # right-handed order
    assert signed_volume(far, TETRA_FACES) == pytest.approx(exact, rel=1e-9)
