"""The one frame loop: bake, quality, preview, the measurement and ``pose`` all pose a rig as
``evaluate`` does, and that is linear blend skinning built from scipy rotations."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from helpers import reference as ref

from skin2gltf import evaluate, keyerror, playback
from skin2gltf.bake import bake_cache
from skin2gltf.deformers import DEFORMERS, METHODS, Deformer
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io import caches
from skin2gltf.preview import scene_arrays
from skin2gltf.quality import quality_report
from skin2gltf.skinning import flat_view

TIMES = np.array([0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 2.75])


@pytest.fixture(scope="module")
def rig():
    return cylinder(segments=8, rings=7, length=2.0, angles_deg=(0, 50, 95))


def scipy_lbs(rig, times):
    """(F, V, 3) every vertex by LBS of scipy-built world frames (tests/helpers/reference.py)."""
    skin, mesh = rig.skins[0], rig.meshes[0]
    world = ref.world_frames(rig.skeleton, rig.animations[0], times)
    rest = ref.world_frames(rig.skeleton, None, [0.0])[0]
    mats = ref.skin_matrices(world, skin.joints, np.linalg.inv(rest[skin.joints]))
    return ref.lbs(mesh.positions, mesh.joints, mesh.weights, mats), world


def test_evaluate_is_scipy_lbs_chunk_by_chunk(rig):
    want, world = scipy_lbs(rig, TIMES)
    chunks = list(evaluate.evaluate(rig, rig.animations[0], TIMES, frames_per_chunk=3))
    assert [c.start for c in chunks] == [0, 3, 6]
    assert np.array_equal(np.concatenate([c.times for c in chunks]), TIMES)
    got = np.concatenate([c.positions[0] for c in chunks])
    assert np.abs(got - want).max() <= 1e-12
    assert np.abs(np.concatenate([c.world for c in chunks]) - world).max() <= 1e-12
    assert np.abs(evaluate.pose(rig, rig.animations[0], TIMES)[0] - want).max() <= 1e-12


def test_bake_writes_what_evaluate_poses(rig, tmp_path):
    want, _ = scipy_lbs(rig, TIMES)
    bake_cache(rig, rig.animations[0], TIMES, tmp_path / "lbs.npz", frames_per_chunk=2)
    _, lbs, _ = caches.read_cache(tmp_path / "lbs.npz")
    assert np.abs(lbs - want).max() <= 1e-5 * np.abs(want).max()  # the fused float32 kernel
    # DQS (and CoR) on their fused float32 kernel: evaluate's float64 poses to float32 rounding.
    bake_cache(rig, rig.animations[0], TIMES, tmp_path / "dqs.npz", deformer="dqs",
               frames_per_chunk=2)
    _, dqs, _ = caches.read_cache(tmp_path / "dqs.npz")
    posed = evaluate.pose(rig, rig.animations[0], TIMES, "dqs")[0]
    assert np.abs(dqs - posed).max() <= 2.0**-21 * np.abs(posed).max()


def test_preview_shows_what_evaluate_poses(rig):
    want, world = scipy_lbs(rig, TIMES)
    arrays = scene_arrays(rig, rig.animations[0], TIMES)
    assert np.abs(arrays["positions"] - want).max() <= 1e-12
    assert np.abs(arrays["joints"] - world[:, :, :3, 3]).max() <= 1e-12


def test_quality_measures_what_evaluate_poses(rig):
    want, _ = scipy_lbs(rig, TIMES)
    faces = rig.meshes[0].faces
    rest = rig.meshes[0].positions
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]],
                                              faces[:, [2, 0]]]), axis=1), axis=0)

    def lengths(p):
        return np.linalg.norm(p[..., edges[:, 1], :] - p[..., edges[:, 0], :], axis=-1)

    def volume(p):
        tri = p[..., faces, :]
        return np.einsum("...i,...i->...", tri[..., 0, :],
                         np.cross(tri[..., 1, :], tri[..., 2, :])).sum(axis=-1) / 6.0

    report = quality_report(rig, rig.animations[0], TIMES, cylinder=None, frames_per_chunk=2)
    ratio = lengths(want) / lengths(rest)
    assert [f["time"] for f in report["frames"]] == TIMES.tolist()
    assert np.allclose([f["edge_ratio_max"] for f in report["frames"]], ratio.max(axis=1),
                       rtol=1e-12, atol=0)
    assert np.allclose([f["volume_ratio"] for f in report["frames"]],
                       volume(want) / volume(rest), rtol=1e-12, atol=0)


def test_the_measurements_own_skinning_equals_evaluate(rig):
    """keyerror.Poser keeps a fast path of its own (its docstring says why): pinned here."""
    flat = flat_view(rig)
    got = keyerror.Poser(flat).positions(rig.animations[0], TIMES)
    want = evaluate.pose(rig, rig.animations[0], TIMES)
    assert np.abs(got[0] - want[0]).max() <= 1e-12 * max(1.0, np.abs(want[0]).max())


def test_every_consumer_takes_its_matrices_from_the_one_loop(rig, tmp_path, monkeypatch):
    """Move every skinning matrix evaluate gives by +1 in x: every consumer's vertices move."""
    real = evaluate.matrices
    asked: list[np.ndarray] = []

    def moved(flat, animation, times):
        world, skin = real(flat, animation, times)
        asked.append(np.asarray(times))
        skin = skin.copy()
        skin[..., 0, 3] += 1.0
        return world, skin

    a = rig.animations[0]
    # Moved rigidly, every joint alike: LBS and DQS move the same way (weights sum to 1).
    dqs = evaluate.pose(rig, a, TIMES, "dqs")[0] + [1.0, 0.0, 0.0]
    want = scipy_lbs(rig, TIMES)[0] + [1.0, 0.0, 0.0]
    monkeypatch.setattr(evaluate, "matrices", moved)
    for method, expected in (("lbs", want), ("dqs", dqs)):
        asked.clear()
        bake_cache(rig, a, TIMES, tmp_path / f"{method}.npz", deformer=method,
                   frames_per_chunk=3)
        assert np.array_equal(np.concatenate(asked), TIMES)
        assert np.abs(caches.read_cache(tmp_path / f"{method}.npz")[1] - expected).max() < 1e-5
    asked.clear()
    assert np.abs(scene_arrays(rig, a, TIMES)["positions"] - want).max() <= 1e-12
    assert np.array_equal(np.concatenate(asked), TIMES)
    asked.clear()
    quality_report(rig, a, TIMES, cylinder=None, frames_per_chunk=4)
    assert np.array_equal(np.concatenate(asked), TIMES)
    flat = flat_view(rig)
    assert np.abs(keyerror.Poser(flat).positions(a, TIMES)[0] - want).max() <= 1e-12


def test_the_deformers_are_a_table_the_value_names():
    assert METHODS == tuple(DEFORMERS) == ("lbs", "dqs", "cor")
    assert [DEFORMERS[m].needs_centres for m in METHODS] == [False, False, True]
    assert all(DEFORMERS[m].help for m in METHODS)
    assert Deformer(" DQS ").method == "dqs" and evaluate.as_deformer("cor").row is DEFORMERS["cor"]
    with pytest.raises(Skin2GltfError) as e:
        Deformer("lbx")
    assert (e.value.option, e.value.message) == ("method", "'lbx' is not one of lbs, dqs, cor")


def test_cor_takes_its_store_and_sigma_from_the_deformer(rig):
    cache: dict = {}
    evaluate.pose(rig, rig.animations[0], TIMES[:2], Deformer("cor", cache, sigma=0.25))
    from skin2gltf.deformers import cor_cache_key

    assert list(cache) == [cor_cache_key(flat_view(rig).meshes[0], 0.25)]


def test_no_times_no_chunks_and_pose_is_empty(rig):
    assert list(evaluate.evaluate(rig, None, np.zeros(0))) == []
    (p,) = evaluate.pose(rig, None, np.zeros(0))
    assert p.shape == (0, rig.meshes[0].positions.shape[0], 3)
    with pytest.raises(Skin2GltfError, match="frames_per_chunk"):
        list(evaluate.bake_chunks(rig, None, TIMES, frames_per_chunk=-1))


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[-1])
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name.split(".")[-1] for a in node.names)
    return names


def test_no_format_module_evaluates():
    io = Path(evaluate.__file__).parent / "io"
    for path in sorted(io.glob("*.py")):
        used = _imports(path) & {"evaluate", "deformers", "fastskin", "bake", "quality"}
        assert not used, f"{path.name} imports {sorted(used)}"


def test_the_time_rule_and_the_loop_import_one_way():
    assert "playback" not in _imports(Path(evaluate.__file__).parent / "skinning.py")
    assert not _imports(Path(playback.__file__)) & {"evaluate", "deformers", "preview"}
