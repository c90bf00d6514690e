"""The fast LBS kernel against the float64 reference, skinning.linear_blend.

Tolerance: the kernel works in float32. Each output coordinate is a sum of 4K + 1 rounded
products (K influences, 3 rotation/scale terms and a translation each, plus the weight folded into
the rest point), stored once more as float32; its forward error is at most about
``(4K + 2) * eps32 * sum |terms|`` with ``eps32 = 2**-24``. ``sum |terms|`` is exactly
``linear_blend(|p|, joints, w, |S|)``, so the bound is computed per coordinate and holds for any
rig, whatever its scale or distance from the origin. Normals are renormalised: their error is
that bound divided by the length of the blended (unnormalised) normal.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from skin2gltf import fastskin, quat, transforms
from skin2gltf.errors import Skin2GltfError
from skin2gltf.skinning import linear_blend

EPS32 = float(np.finfo(np.float32).eps) / 2  # unit roundoff 2**-24
T = fastskin.TILE

KERNELS = ["numpy"]
if fastskin.backend() == "numba":
    KERNELS.append("numba")


def random_rig(rng, vertices, influences, joints, frames, scale=1.0, offset=0.0):
    """Rest points, normals, joints, weights (some slots unused) and affine skinning matrices."""
    p = offset + scale * rng.normal(size=(vertices, 3))
    n = rng.normal(size=(vertices, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    j = rng.integers(0, joints, size=(vertices, influences))
    w = rng.random((vertices, influences)) ** 2
    if influences > 1:
        w[rng.random((vertices, influences)) < 0.2] = 0.0  # unused slots
        w[:, 0] += 1e-3
    w /= w.sum(axis=1, keepdims=True)
    j = np.where(w > 0, j, 0)
    q = quat.normalize(rng.normal(size=(frames, joints, 4)))
    t = offset + scale * rng.normal(size=(frames, joints, 3))
    s = rng.uniform(0.5, 2.0, size=(frames, joints, 3))  # non-uniform scale: LBS is linear
    mats = transforms.matrix_from_trs(t, q, s)
    return p, n, j, w, mats


def error_bound(p, j, w, mats):
    k = j.shape[1]
    terms = linear_blend(np.abs(p), j, w, np.abs(mats))
    return (4 * k + 8) * EPS32 * terms + 1e-30


CASES = [
    # (vertices, influences, joints, frames)
    (1, 1, 1, 1),
    (2, 2, 3, 2),
    (T - 1, 4, 64, 7),
    (T, 4, 17, 37),
    (T + 1, 6, 70, 5),
    (2 * T + 3, 8, 9, 13),
    (3 * T - 1, 1, 2, 31),
    (37, 8, 70, 1),
]


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("case", CASES, ids=lambda c: "v{}-k{}-j{}-f{}".format(*c))
def test_positions_equal_reference(kernel, case):
    v, k, nj, f = case
    rng = np.random.default_rng(hash(case) % 2**32)
    p, _, j, w, mats = random_rig(rng, v, k, nj, f)
    out = np.full((f, v, 3), np.nan, dtype=np.float32)
    fastskin.Blender(p, j, w).into(out, mats, kernel=kernel)
    ref = linear_blend(p, j, w, mats)
    err = np.abs(out - ref)
    bound = error_bound(p, j, w, mats)
    assert np.all(err <= bound), f"worst error {np.max(err / bound):.2f} x the bound"


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("case", CASES, ids=lambda c: "v{}-k{}-j{}-f{}".format(*c))
def test_normals_equal_reference(kernel, case):
    v, k, nj, f = case
    rng = np.random.default_rng(hash(case) % 2**32 + 1)
    p, n, j, w, mats = random_rig(rng, v, k, nj, f)
    out = np.empty((f, v, 3), dtype=np.float32)
    nout = np.empty((f, v, 3), dtype=np.float32)
    fastskin.Blender(p, j, w, n).into(out, mats, nout, kernel=kernel)
    ref, nref = linear_blend(p, j, w, mats, normals=n)
    assert np.all(np.abs(out - ref) <= error_bound(p, j, w, mats))
    # Independent formulation of the unnormalised normal: blend each influence's linear part.
    lin = mats[:, :, :3, :3]
    raw = np.einsum("vk,fvkij,vj->fvi", w, lin[:, j], n)
    absn = np.einsum("vk,fvkij,vj->fvi", w, np.abs(lin[:, j]), np.abs(n))
    length = np.linalg.norm(raw, axis=-1, keepdims=True)
    bound = (3 * k + 8) * EPS32 * 2 * absn.max(axis=-1, keepdims=True) / length + 8 * EPS32
    assert np.all(np.abs(nout - nref) <= bound)
    assert np.allclose(np.linalg.norm(nout, axis=-1), 1.0, atol=1e-6)


@pytest.mark.parametrize("kernel", KERNELS)
def test_far_from_origin_and_large_scale(kernel):
    """The bound is relative to the terms, so a rig 1 km away at 100 m scale is judged fairly."""
    rng = np.random.default_rng(7)
    p, _, j, w, mats = random_rig(rng, T + 5, 4, 20, 9, scale=100.0, offset=1000.0)
    out = np.empty((9, T + 5, 3), dtype=np.float32)
    fastskin.Blender(p, j, w).into(out, mats, kernel=kernel)
    ref = linear_blend(p, j, w, mats)
    assert np.all(np.abs(out - ref) <= error_bound(p, j, w, mats))


@pytest.mark.parametrize("kernel", KERNELS)
def test_kernels_agree_and_accept_3x4(kernel):
    rng = np.random.default_rng(3)
    p, n, j, w, mats = random_rig(rng, 2 * T + 1, 4, 12, 11)
    a = np.empty((11, 2 * T + 1, 3), dtype=np.float32)
    b = np.empty_like(a)
    fastskin.lbs_into(a, p, j, w, mats)
    fastskin.Blender(p, j, w).into(b, mats[:, :, :3, :], kernel=kernel)
    assert np.allclose(a, b, rtol=0, atol=1e-5)


def test_zero_normal_stays_zero():
    p = np.zeros((1, 3))
    n = np.array([[1.0, 0.0, 0.0]])
    j = np.array([[0, 1]])
    w = np.array([[0.5, 0.5]])
    mats = np.tile(np.eye(4), (1, 2, 1, 1))
    mats[0, 1, :3, :3] = np.diag([-1.0, 1.0, 1.0])  # the two influences cancel
    for kernel in KERNELS:
        out = np.empty((1, 1, 3), np.float32)
        nout = np.empty((1, 1, 3), np.float32)
        fastskin.Blender(p, j, w, n).into(out, mats, nout, kernel=kernel)
        assert np.all(nout == 0.0)
        assert np.all(linear_blend(p, j, w, mats, normals=n)[1] == 0.0)


def test_lbs_into_checks_its_arguments():
    rng = np.random.default_rng(0)
    p, n, j, w, mats = random_rig(rng, 10, 2, 4, 3)
    good = np.empty((3, 10, 3), np.float32)
    bad_outs = [
        np.empty((3, 10, 3), np.float64),
        np.empty((3, 11, 3), np.float32),
        np.empty((3, 10, 6), np.float32)[:, :, :3],
    ]
    for out in bad_outs:
        with pytest.raises(Skin2GltfError, match="out"):
            fastskin.lbs_into(out, p, j, w, mats)
    with pytest.raises(Skin2GltfError, match="matrices"):
        fastskin.lbs_into(good, p, j + 4, w, mats)  # joint index beyond the matrices
    with pytest.raises(Skin2GltfError, match="normals"):
        fastskin.lbs_into(good, p, j, w, mats, normals_in=n)
    with pytest.raises(Skin2GltfError, match="shape"):
        fastskin.lbs_into(good, p, j, w, mats[0])


@pytest.mark.skipif(bool(os.environ.get("SKIN2GLTF_NO_NUMBA")), reason="numba disabled on purpose")
def test_numba_kernel_is_installed():
    """The Makefile installs the `fast` extra: losing numba would silently slow bakes 10x."""
    assert fastskin.backend() == "numba"
