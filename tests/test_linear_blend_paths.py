"""``skinning.linear_blend``'s two ways of blending a block of vertices (one matrix product
over the joints the block names, or each vertex's matrices gathered) against a reference built
here from scipy's rotations, one influence at a time."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skin2gltf import skinning


def _matrices(rng: np.random.Generator, frames: int, joints: int) -> np.ndarray:
    m = np.zeros((frames, joints, 4, 4))
    m[..., :3, :3] = Rotation.random(frames * joints, random_state=rng).as_matrix().reshape(
        frames, joints, 3, 3) * rng.uniform(0.5, 2.0, (frames, joints, 1, 1))
    m[..., :3, 3] = rng.normal(size=(frames, joints, 3))
    m[..., 3, 3] = 1.0
    return m


def _reference(p: np.ndarray, j: np.ndarray, w: np.ndarray, m: np.ndarray,
               n: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    out = np.zeros((m.shape[0], p.shape[0], 3))
    turned = None if n is None else np.zeros_like(out)
    for k in range(j.shape[1]):
        mk = m[:, j[:, k]]  # (F, V, 4, 4)
        wk = w[None, :, k, None]
        out += wk * (np.einsum("fvab,vb->fva", mk[..., :3, :3], p) + mk[..., :3, 3])
        if turned is not None:
            turned += wk * np.einsum("fvab,vb->fva", mk[..., :3, :3], n)
    if turned is not None:
        turned /= np.linalg.norm(turned, axis=-1, keepdims=True)
    return out, turned


def _rig(rng: np.random.Generator, vertices: int, influences: int, joints: int):
    p = rng.normal(size=(vertices, 3))
    n = rng.normal(size=(vertices, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    j = rng.integers(0, joints, size=(vertices, influences))
    w = rng.random((vertices, influences))
    w[:, -1] = 0.0  # a padded slot: weight 0 on some joint
    w /= w.sum(axis=1, keepdims=True)
    return p, n, j, w


def _spy(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    calls = {"product": 0, "gathered": 0}
    for name, key in (("_blend_by_product", "product"), ("_blend_gathered", "gathered")):
        real = getattr(skinning, name)

        def counted(*args, real=real, key=key):
            calls[key] += 1
            return real(*args)

        monkeypatch.setattr(skinning, name, counted)
    return calls


@pytest.mark.parametrize("joints, path", [(5, "product"), (400, "gathered")])
def test_each_way_of_blending_matches_the_reference(monkeypatch, joints, path):
    """Few joints a block: the product; hundreds scattered over the vertices: the gather.
    Positions and normals within float64 rounding of the reference, on either path."""
    rng = np.random.default_rng(joints)
    p, n, j, w = _rig(rng, 2000, 4, joints)
    m = _matrices(rng, 7, joints)
    calls = _spy(monkeypatch)
    pos, nrm = skinning.linear_blend(p, j, w, m, normals=n)
    assert calls[path] > 0 and sum(calls.values()) == calls[path]
    want, want_n = _reference(p, j, w, m, n)
    assert np.abs(pos - want).max() < 1e-12
    assert np.abs(nrm - want_n).max() < 1e-12


def test_blocks_of_any_size_give_the_same_positions_to_rounding():
    """The blocks' size (from the budget) changes which exact zeros the products add and
    how the matrix library orders the sums, not the values beyond float64 rounding."""
    rng = np.random.default_rng(3)
    p, n, j, w = _rig(rng, 300, 4, 9)
    m = _matrices(rng, 5, 9)
    whole = skinning.linear_blend(p, j, w, m, normals=n)
    for budget in (1, 1000, 20_000):
        part = skinning.linear_blend(p, j, w, m, normals=n, budget_bytes=budget)
        assert np.abs(whole[0] - part[0]).max() < 1e-13
        assert np.abs(whole[1] - part[1]).max() < 1e-13


def test_a_matrix_that_is_not_finite_spoils_only_the_vertices_that_name_its_joint():
    """A NaN matrix would, in the product, reach every vertex of the block through its zero
    weights; the gathered blend keeps it to the vertices that name the joint."""
    rng = np.random.default_rng(4)
    p, _n, j, w = _rig(rng, 500, 3, 6)
    j[:, 2] = j[:, 0]  # the padded slot names a joint the vertex uses anyway
    m = _matrices(rng, 4, 6)
    m[2, 5, 0, 0] = np.nan
    out = skinning.linear_blend(p, j, w, m)
    names = np.any(j == 5, axis=1)
    assert names.any() and not names.all()
    assert np.isnan(out[2, names]).any(axis=-1).all()
    assert np.isfinite(out[:, ~names]).all() and np.isfinite(out[[0, 1, 3]]).all()
    want, _ = _reference(p, j, w, m)
    assert np.abs(out[:, ~names] - want[:, ~names]).max() < 1e-12


def test_a_large_mesh_stays_within_the_budget():
    """Ten frames of a mesh whose blocks take the product: the rest points laid out by joint,
    the block's matrices and the normals' normalisation all count against the budget (the
    outputs do not)."""
    import tracemalloc

    rng = np.random.default_rng(5)
    v, budget = 100_000, 1 << 20
    p, n, _j, w = _rig(rng, v, 4, 30)
    j = (np.arange(v)[:, None] * 30 // v + np.arange(4)) % 30  # neighbours share joints
    m = _matrices(rng, 10, 30)
    tracemalloc.start()
    try:
        pos, nrm = skinning.linear_blend(p, j, w, m, normals=n, budget_bytes=budget)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    outputs = pos.nbytes + nrm.nbytes
    assert peak - outputs < 2.5 * budget, (peak - outputs) / budget
    want, want_n = _reference(p, j, w, m, n)
    assert np.abs(pos - want).max() < 1e-12 and np.abs(nrm - want_n).max() < 1e-12


@pytest.mark.parametrize("budget", [256 << 10, 1 << 20])
@pytest.mark.parametrize("frames", [1, 3, 40])
def test_both_ways_in_one_call_write_every_vertex_once(monkeypatch, budget, frames):
    """Half the mesh moved by a few joints a block, half by joints scattered over hundreds
    (blocks of 30 to 500 vertices at these budgets): both ways in one call from three frames
    on, the gather alone below, every vertex equal to the reference."""
    rng = np.random.default_rng(frames)
    v, joints = 3000, 300
    p, n, j, w = _rig(rng, v, 4, joints)
    j[: v // 2] = (np.arange(v // 2)[:, None] * 20 // (v // 2) + np.arange(4)) % 20
    m = _matrices(rng, frames, joints)
    calls = _spy(monkeypatch)
    pos, nrm = skinning.linear_blend(p, j, w, m, normals=n, budget_bytes=budget)
    assert calls["gathered"] > 0
    assert (calls["product"] > 0) == (frames >= 3)
    want, want_n = _reference(p, j, w, m, n)
    assert np.abs(pos - want).max() < 1e-12
    assert np.abs(nrm - want_n).max() < 1e-12
