"""The numpy DQS/CoR normals under a blended stretch ``S`` are ``S^-T n`` renormalised: where
``S`` is invertible they equal numpy.linalg.inv's, and where it is singular (a vertex without
weight, a half-and-half blend of a matrix and its mirror) the bake still runs and gives a
finite normal, unit or zero, as the fused kernel does, instead of a LinAlgError."""

import numpy as np
import pytest

from skin2gltf.deformers import cor, dqs

N0 = np.array([[0.0, 0.6, 0.8], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
P0 = np.array([[0.1, 0.2, 0.3], [0.5, -0.2, 0.1], [0.0, 0.4, -0.3]])


def _mats(*diagonals):
    m = np.zeros((1, len(diagonals), 4, 4))
    for j, d in enumerate(diagonals):
        m[0, j] = np.diag([*d, 1.0])
    return m


def test_an_invertible_stretch_gives_the_inverse_transpose():
    mats = _mats((2.0, 1.0, 0.5), (1.0, 3.0, 1.0))
    joints, weights = np.array([[0, 1]] * 3), np.array([[0.25, 0.75]] * 3)
    _, n = dqs(P0, joints, weights, mats, normals=N0)
    s = 0.25 * np.diag([2.0, 1.0, 0.5]) + 0.75 * np.diag([1.0, 3.0, 1.0])
    want = N0 @ np.linalg.inv(s)  # rows: (S^-T n)^T = n^T S^-1
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    assert np.allclose(n[0], want, atol=1e-12)


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_singular_stretches_give_finite_normals(method):
    # vertex 0 without weight under non-rigid matrices; vertex 1 half a matrix, half its mirror
    mats = _mats((2.0, 1.0, 1.0), (-2.0, 1.0, 1.0))
    joints = np.array([[0, 1], [0, 1], [0, 1]])
    weights = np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 0.0]])
    if method == "dqs":
        _, n = dqs(P0, joints, weights, mats, normals=N0)
    else:
        _, n = cor(P0, joints, weights, mats, P0, np.ones(3, bool), normals=N0)
    assert np.all(np.isfinite(n))
    lengths = np.linalg.norm(n[0], axis=1)
    assert np.all((np.abs(lengths - 1.0) < 1e-12) | (lengths == 0.0))
    assert abs(lengths[2] - 1.0) < 1e-12  # the ordinary vertex is untouched by the others
