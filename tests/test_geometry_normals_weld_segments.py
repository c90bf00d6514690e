"""geometry's normals, welding and segment distances against closed forms and hand values."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from skin2gltf.geometry import closest_on_segments, segment_distances, vertex_normals, weld

# ---------------------------------------------------------------- vertex normals


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v]


# Vertex 0 is shared by a triangle in the xy plane (twice its area 1, normal +z) and one in
# the xz plane (twice its area 4, normal +y); vertex 5 is used by no face, 6 and 7 only by a
# degenerate triangle (6, 7, 7), and the last, 8, by none.
POINTS = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 2], [2, 0, 0],
                   [5, 5, 5], [1, 2, 3], [4, 5, 6], [7, 7, 7]])
FACES = np.array([[0, 1, 2], [0, 3, 4], [6, 7, 7]])
EXPECTED = np.array([_unit((0, 4, 1)), [0, 0, 1], [0, 0, 1], [0, 1, 0], [0, 1, 0],
                     [0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0]])


def test_vertex_normals_are_area_weighted_and_plus_y_where_no_triangle_counts():
    got = vertex_normals(POINTS, FACES)
    assert got.shape == (9, 3) and got.dtype == np.float64
    assert np.allclose(got, EXPECTED, rtol=0, atol=1e-15)


def test_vertex_normals_take_float_and_flat_faces_and_integer_positions():
    for faces in (FACES.astype(np.float64), FACES.ravel().tolist(), FACES.astype(np.uint16)):
        assert np.allclose(vertex_normals(POINTS, faces), EXPECTED, rtol=0, atol=1e-15)
    assert np.allclose(vertex_normals(POINTS.astype(np.int32), FACES), EXPECTED, atol=1e-15)


def test_vertex_normals_of_float32_positions_are_computed_in_float64():
    # A triangle whose float32 cross product rounds: the float64 one of its float32 corners,
    # worked out in Python floats, is what comes out.
    p = np.array([[0, 0, 0], [1 / 3, 0.1, 0.7], [0.7, 1 / 7, 0.2]], dtype=np.float32)
    q = p.astype(np.float64).tolist()
    e1 = [q[1][k] - q[0][k] for k in range(3)]
    e2 = [q[2][k] - q[0][k] for k in range(3)]
    want = _unit(_cross(e1, e2))
    got = vertex_normals(p, [[0, 1, 2]])
    assert got.dtype == np.float64
    assert np.allclose(got, [want] * 3, rtol=0, atol=1e-15)


def test_vertex_normals_of_a_long_thin_triangle_are_exact():
    # Edge 0-1 is 1e8 long, 0-2 about 1: the normal is that of the exact cross product of
    # the edges from corner 0 (worked out in fractions), to about 1e-15.
    p = [[0.0, 0.0, 0.0], [58473700.375598006, -95709133.01568979, -92206303.61118245],
         [0.02531699618170924, 0.14652825122977586, 0.21269280773768062]]
    f = [[Fraction(x) for x in row] for row in p]
    c = _cross([f[1][k] - f[0][k] for k in range(3)], [f[2][k] - f[0][k] for k in range(3)])
    want = _unit([float(x) for x in c])
    got = vertex_normals(np.array(p), [[0, 1, 2]])
    assert np.allclose(got, [want] * 3, rtol=0, atol=1e-14)


def test_vertex_normals_below_the_degenerate_bound_give_plus_y():
    # twice the area exactly 1e-30 counts as degenerate, 2e-30 does not
    for area2, want in ((1e-30, [0.0, 1.0, 0.0]), (2e-30, [0.0, 0.0, 1.0])):
        p = np.array([[0.0, 0, 0], [area2, 0, 0], [0, 1.0, 0]])
        assert vertex_normals(p, [[0, 1, 2]]).tolist() == [want] * 3
    # a small triangle, well above the bound, is normalised
    p = np.array([[0.0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]])
    assert np.allclose(vertex_normals(p, [[0, 1, 2]]), [[0, 0, 1]] * 3, atol=1e-15)


def test_vertex_normals_on_leading_frame_axes():
    # Frame k is the rest mesh turned by k quarter turns about x: y -> z -> -y ...
    def turn(k):
        c, s = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)

    frames = np.stack([POINTS @ turn(k).T for k in range(4)])  # (4, 9, 3)
    got = vertex_normals(frames, FACES)
    assert got.shape == (4, 9, 3)
    for k in range(4):
        want = EXPECTED @ turn(k).T
        want[5:] = (0, 1, 0)  # +y is not turned
        assert np.allclose(got[k], want, atol=1e-15), k
    deep = vertex_normals(frames.reshape(2, 2, 9, 3), FACES)
    assert deep.shape == (2, 2, 9, 3) and np.allclose(deep.reshape(4, 9, 3), got, atol=0)


# ---------------------------------------------------------------- welding


def test_weld_merges_transitively_numbering_by_first_appearance():
    tol = 0.1
    p = np.array([[5.0, 0, 0],     # 0: group A
                  [0, 0, 0],       # 1: group B
                  [0.08, 0, 0],    # 2: B (0.08 from 1)
                  [5.05, 0, 0],    # 3: A
                  [0.16, 0, 0],    # 4: B through 2 (0.16 from 1: transitive)
                  [9, 9, 9],       # 5: C alone
                  [5.12, 0, 0]])   # 6: A through 3
    index, welded = weld(p, tol)
    assert index.dtype == np.int64 and index.tolist() == [0, 1, 1, 0, 1, 2, 0]
    assert welded.dtype == np.float64 and welded.tolist() == [[5, 0, 0], [0, 0, 0], [9, 9, 9]]


def test_weld_of_integer_and_flat_positions_gives_float64():
    index, welded = weld([0, 0, 0, 1, 1, 1, 0, 0, 0, 2, 2, 2], 0.5)
    assert index.tolist() == [0, 1, 0, 2] and welded.dtype == np.float64
    assert welded.tolist() == [[0, 0, 0], [1, 1, 1], [2, 2, 2]]


def test_weld_default_tolerance_is_a_millionth_of_the_diagonal():
    # Box from (10, 20, 30) to (11, 22, 33): diagonal sqrt(1 + 4 + 9), tolerance 3.74e-6.
    box = np.array([[10.0, 20, 30], [11, 22, 33]])
    diag = math.sqrt(14)
    near = [10.5, 21, 31.5]
    for gap, merged in ((0.9e-6 * diag, True), (1.1e-6 * diag, False)):
        p = np.vstack([box, [near, [near[0] + gap, near[1], near[2]]]])
        index, welded = weld(p)
        assert index.tolist() == ([0, 1, 2, 2] if merged else [0, 1, 2, 3]), gap
        assert welded.shape == ((3, 3) if merged else (4, 3))


def test_weld_default_tolerance_is_at_least_1e_12():
    # all within 1e-13: the diagonal's millionth is 1e-19, the floor 1e-12 welds them
    p = np.array([[1.0, 1, 1], [1 + 1e-13, 1, 1], [1.0, 1 + 1e-13, 1]])
    index, welded = weld(p)
    assert index.tolist() == [0, 0, 0] and welded.tolist() == [[1.0, 1, 1]]
    assert weld(p, 1e-14)[0].tolist() == [0, 1, 2]


def test_weld_of_nothing_and_of_one_point():
    index, welded = weld(np.zeros((0, 3)))
    assert index.shape == (0,) and index.dtype == np.int64
    assert welded.shape == (0, 3) and welded.dtype == np.float64
    index, welded = weld([[1.0, 2, 3]])
    assert index.tolist() == [0] and welded.tolist() == [[1, 2, 3]]


# ---------------------------------------------------------------- points and segments


def _closest(p, a, b):
    """The closest point by the projection written out in Python floats."""
    ab = [b[k] - a[k] for k in range(3)]
    ll = sum(x * x for x in ab)
    if ll == 0.0:
        return list(a)
    u = sum((p[k] - a[k]) * ab[k] for k in range(3)) / ll
    u = min(max(u, 0.0), 1.0)
    return [a[k] + u * ab[k] for k in range(3)]


A = np.array([[1.0, 2, 3], [0, 0, 0], [-1, 4, 2], [2, 2, 2]])
B = np.array([[3.0, 2, 3], [0, 0, 5], [1, 1, 1], [2, 2, 2]])  # the last one has length 0
P = np.array([[2.0, 7, 3],    # above the middle of segment 0
              [0.0, 0, -3],   # before a of segment 1
              [5.0, 5, 5],
              [-4, 1, 9],
              [4.0, 2, 3]])   # past b of segment 0


def test_closest_on_segments_projects_clamps_and_keeps_a_for_a_point_segment():
    got = closest_on_segments(P[:, None, :], A, B)  # (5, 4, 3)
    assert got.shape == (5, 4, 3) and got.dtype == np.float64
    want = [[_closest(p, a, b) for a, b in zip(A.tolist(), B.tolist(), strict=True)]
            for p in P.tolist()]
    assert np.allclose(got, want, rtol=0, atol=1e-14)
    assert got[0, 0].tolist() == [2, 2, 3] and got[1, 1].tolist() == [0, 0, 0]
    assert got[4, 0].tolist() == [3, 2, 3] and got[2, 3].tolist() == [2, 2, 2]


def test_closest_on_segments_broadcasts_on_three_axes():
    # points (5, 1, 1, 3) against segments (1, 2, 2, 3)
    a, b = A.reshape(1, 2, 2, 3), B.reshape(1, 2, 2, 3)
    got = closest_on_segments(P.reshape(5, 1, 1, 3), a, b)
    assert got.shape == (5, 2, 2, 3)
    flat = closest_on_segments(P[:, None, :], A, B)
    assert np.allclose(got.reshape(5, 4, 3), flat, rtol=0, atol=0)
    one = closest_on_segments(P[0], A[0], B[0])
    assert one.tolist() == [2, 2, 3]


def test_closest_on_segments_takes_lists_and_integers():
    got = closest_on_segments([[2, 7, 3]], [[1, 2, 3]], [[3, 2, 3]])
    assert got.dtype == np.float64 and got.tolist() == [[2.0, 2.0, 3.0]]


def test_segment_distances_from_every_point_to_every_segment():
    got = segment_distances(P, A, B)
    assert got.shape == (5, 4) and got.dtype == np.float64
    want = [[math.dist(p, _closest(p, a, b)) for a, b in zip(A.tolist(), B.tolist(), strict=True)]
            for p in P.tolist()]
    assert np.allclose(got, want, rtol=1e-15, atol=0)
    assert got[0, 0] == 5.0 and got[1, 1] == 3.0 and got[4, 0] == 1.0


def test_segment_distances_of_one_point_and_one_segment():
    got = segment_distances([[0, 3, 4]], [[0, 0, 0]], [[0, 0, 0]])
    assert got.shape == (1, 1) and got.tolist() == [[5.0]]


@pytest.mark.parametrize("dtype", [np.float32, np.int32])
def test_segment_distances_of_other_dtypes_are_float64(dtype):
    got = segment_distances(np.array([[0, 3, 4]], dtype=dtype), [[0, 0, 0]], [[1, 0, 0]])
    assert got.dtype == np.float64 and got.tolist() == [[5.0]]
