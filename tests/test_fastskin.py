"""The fast LBS kernel against float64 references: skinning.linear_blend and einsum.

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
from helpers.rigs import random_rig

from skin2gltf import fastskin, quat, transforms
from skin2gltf.errors import Skin2GltfError
from skin2gltf.skinning import linear_blend

EPS32 = float(np.finfo(np.float32).eps) / 2  # unit roundoff 2**-24
T = fastskin.TILE
G = fastskin.GROUP  # tiles per parallel work item

KERNELS = ["numpy"]
if fastskin.backend() == "numba":
    # Every vector width runs on any machine (LLVM splits vectors wider than the registers).
    KERNELS += [f"numba-{w}{s}" for w in fastskin.WIDTHS for s in ("", "-stream")]


@pytest.fixture(params=KERNELS)
def kernel(request, monkeypatch):
    """The kernel to use: ``numba-<width>`` bakes with that vector width (as if chosen for the
    CPU); ``-stream`` forces non-temporal stores even for tiny outputs."""
    name, *rest = request.param.split("-")
    if rest:
        monkeypatch.setattr(fastskin, "FRAME_BLOCK", int(rest[0]))
    if "stream" in rest:
        monkeypatch.setattr(fastskin, "STREAM_BYTES", 0)
    return name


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
    (2 * T, 4, 64, 16),  # exactly one frame block
    (T + 17, 3, 5, 33),  # two blocks and one frame
    (G * T + 2 * T + 9, 4, 30, 18),  # two groups of tiles, the last one short
]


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


def test_far_from_origin_and_large_scale(kernel):
    """The bound is relative to the terms, so a rig 1 km away at 100 m scale is judged fairly."""
    rng = np.random.default_rng(7)
    p, _, j, w, mats = random_rig(rng, T + 5, 4, 20, 9, scale=100.0, offset=1000.0)
    out = np.empty((9, T + 5, 3), dtype=np.float32)
    fastskin.Blender(p, j, w).into(out, mats, kernel=kernel)
    ref = linear_blend(p, j, w, mats)
    assert np.all(np.abs(out - ref) <= error_bound(p, j, w, mats))


def test_kernels_agree_and_accept_3x4(kernel):
    rng = np.random.default_rng(3)
    p, n, j, w, mats = random_rig(rng, 2 * T + 1, 4, 12, 11)
    a = np.empty((11, 2 * T + 1, 3), dtype=np.float32)
    b = np.empty_like(a)
    fastskin.Blender(p, j, w).into(a, mats, kernel="numpy")
    fastskin.Blender(p, j, w).into(b, mats[:, :, :3, :], kernel=kernel)
    assert np.allclose(a, b, rtol=0, atol=1e-5)


def test_float32_error_on_the_benchmark_rig(kernel):
    """Float32 inside holds 1e-6 of the bounding-box diagonal against a float64 einsum.

    The rig is the benchmark's (bench/bench_bake.py ``random_case``: Gaussian rest points,
    4 influences of 64 joints, random rigid frames) at a smaller size; the error measured there
    is about 1e-7 of the diagonal, so the 1e-6 bound has headroom and is also what float32
    output can hold (its own rounding is 6e-8 of the coordinates).
    """
    rng = np.random.default_rng(2024)
    v, k, nj, f = 3 * T + 5, 4, 64, 40
    p = rng.normal(size=(v, 3))
    j = rng.integers(0, nj, size=(v, k))
    w = rng.random((v, k)) + 0.05
    w /= w.sum(axis=1, keepdims=True)
    q = quat.normalize(rng.normal(size=(f, nj, 4)))
    mats = transforms.matrix_from_trs(rng.normal(size=(f, nj, 3)), q, np.ones((f, nj, 3)))
    out = np.empty((f, v, 3), dtype=np.float32)
    fastskin.Blender(p, j, w).into(out, mats, kernel=kernel)
    ph = np.concatenate([p, np.ones((v, 1))], axis=1)
    ref = np.einsum("vk,fvkij,vj->fvi", w, mats[:, j, :3, :], ph)  # float64 throughout
    diag = np.linalg.norm(ref.max(axis=1) - ref.min(axis=1), axis=-1)  # per frame
    rel = np.abs(out - ref).max(axis=(1, 2)) / diag
    assert rel.max() <= 1e-6, f"worst frame: {rel.max():.2e} of its bounding-box diagonal"


def test_zero_normal_stays_zero(kernel):
    p = np.zeros((1, 3))
    n = np.array([[1.0, 0.0, 0.0]])
    j = np.array([[0, 1]])
    w = np.array([[0.5, 0.5]])
    mats = np.tile(np.eye(4), (1, 2, 1, 1))
    mats[0, 1, :3, :3] = np.diag([-1.0, 1.0, 1.0])  # the two influences cancel
    out = np.empty((1, 1, 3), np.float32)
    nout = np.empty((1, 1, 3), np.float32)
    fastskin.Blender(p, j, w, n).into(out, mats, nout, kernel=kernel)
    assert np.all(nout == 0.0)
    assert np.all(linear_blend(p, j, w, mats, normals=n)[1] == 0.0)


def test_nan_and_unweighted_vertices(kernel):
    """A NaN weight poisons only its vertex; a vertex without weights stays at the origin."""
    rng = np.random.default_rng(5)
    p, _, j, w, mats = random_rig(rng, T + 3, 2, 4, 3)
    w[5] = [np.nan, 1.0]
    w[T + 1] = 0.0
    out = np.empty((3, T + 3, 3), np.float32)
    fastskin.Blender(p, j, w).into(out, mats, kernel=kernel)
    assert np.isnan(out[:, 5]).all()
    assert np.all(out[:, T + 1] == 0.0)
    rest = np.ones(T + 3, bool)
    rest[[5, T + 1]] = False
    ref = linear_blend(p[rest], j[rest], w[rest], mats)
    assert np.all(np.abs(out[:, rest] - ref) <= error_bound(p[rest], j[rest], w[rest], mats))


def test_unaligned_output(kernel):
    """An output that starts off a 4-byte boundary is written correctly (no streaming)."""
    rng = np.random.default_rng(6)
    p, _, j, w, mats = random_rig(rng, T + 7, 3, 6, 17)
    size = 17 * (T + 7) * 3
    out = np.frombuffer(bytearray(4 * size + 1), dtype=np.float32, count=size, offset=1)
    out = out.reshape(17, T + 7, 3)
    assert not out.flags.aligned
    fastskin.Blender(p, j, w).into(out, mats, kernel=kernel)
    assert np.all(np.abs(out - linear_blend(p, j, w, mats)) <= error_bound(p, j, w, mats))


def test_into_checks_its_arguments():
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
            fastskin.Blender(p, j, w).into(out, mats)
    with pytest.raises(Skin2GltfError, match="matrices"):
        fastskin.Blender(p, j + 4, w).into(good, mats)  # joint index beyond the matrices
    with pytest.raises(Skin2GltfError, match="normals"):
        fastskin.Blender(p, j, w).into(good, mats, good.copy())
    with pytest.raises(Skin2GltfError, match="shape"):
        fastskin.Blender(p, j, w).into(good, mats[0])
    with pytest.raises(Skin2GltfError, match="differ"):
        fastskin.Blender(p, j[:, :1], w)
    with pytest.raises(Skin2GltfError, match="negative"):
        fastskin.Blender(p, j - 1, w)


@pytest.mark.skipif(bool(os.environ.get("SKIN2GLTF_NO_NUMBA")), reason="numba disabled on purpose")
def test_numba_kernel_is_installed():
    """The Makefile installs the `fast` extra: losing numba would silently slow bakes 10x."""
    assert fastskin.backend() == "numba"
