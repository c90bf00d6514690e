"""Baked caches: every format, read back by readers written here from the layouts in the issue
(not by skin2gltf.io.caches.read_cache), equals the .npz bake; the .npz equals the float64
reference; the morph-target glTF is validator-clean and three.js plays the cached positions."""

from __future__ import annotations

import json
import re
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import reference as ref
from helpers.arrays import read_npz
from helpers.command import run
from helpers.gltf_docs import Doc
from helpers.oracles import assert_valid, replay

from skin2gltf import evaluate, fastskin, generate, playback
from skin2gltf.bake import bake_cache
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io import caches, gltf_morph
from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.rig import Mesh

FPS = 12.0


# --- independent readers, from the layouts in the issue -----------------------------------------


def read_pc2(path: Path) -> tuple[tuple, np.ndarray]:
    data = path.read_bytes()
    header = struct.unpack_from("<12siiffi", data, 0)
    _, _, points, _, _, samples = header
    pos = np.frombuffer(data, "<f4", samples * points * 3, 32).reshape(samples, points, 3)
    assert len(data) == 32 + samples * points * 12
    return header, pos


def read_mdd(path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = path.read_bytes()
    frames, points = struct.unpack_from(">ii", data, 0)
    times = np.frombuffer(data, ">f4", frames, 8)
    start = 8 + 4 * frames
    pos = np.frombuffer(data, ">f4", frames * points * 3, start).reshape(frames, points, 3)
    assert len(data) == start + frames * points * 12
    return times, pos


# --- the rig: two meshes with different influence counts ----------------------------------------


@pytest.fixture(scope="module")
def rig():
    base = generate.cylinder(segments=8, rings=6, length=2.0)
    m = base.meshes[0]
    second = Mesh(
        "second",
        m.positions + [0.7, 0.0, 0.2],
        m.faces,
        np.column_stack([m.joints[:, ::-1], np.full(len(m.joints), 2)]),
        np.column_stack([0.8 * m.weights[:, ::-1], np.full(len(m.joints), 0.2)]),
        uvs=np.column_stack([m.positions[:, 0], m.positions[:, 2]]),
    )
    return replace(base, meshes=[m, second])


@pytest.fixture(scope="module")
def times(rig):
    return playback.clip_times(rig.animation(None), FPS, 0.5, 4.0)


@pytest.fixture(scope="module")
def reference(rig, times):
    """float64 positions and normals of all meshes, concatenated in mesh order, by the
    independent evaluation of tests/helpers/reference.py (normals: area-weighted vertex normals of
    the rest triangles where a mesh has none, blended by the same matrices)."""
    mats = independent_skin_matrices(rig, times)
    pos, nrm = [], []
    for m in rig.meshes:
        normals = m.normals if m.normals is not None else area_normals(m.positions, m.faces)
        pos.append(ref.lbs(m.positions, m.joints, m.weights, mats))
        n = np.einsum("vk,fvkij->fvij", m.weights, mats[:, m.joints, :3, :3]) @ normals[..., None]
        n = n[..., 0]
        nrm.append(n / np.linalg.norm(n, axis=-1, keepdims=True))
    return np.concatenate(pos, axis=1), np.concatenate(nrm, axis=1)


def independent_skin_matrices(rig, times):
    """Skinning matrices by scipy forward kinematics, the bind pose being the rest frames."""
    joints = np.asarray(rig.skins[0].joints)
    rest = ref.world_frames(rig.skeleton, None, [0.0])[0]
    return ref.skin_matrices(ref.world_frames(rig.skeleton, rig.animation(None), times), joints,
                             np.linalg.inv(rest[joints]))


def area_normals(p, faces):
    n = np.zeros_like(p)
    cross = np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]])
    for k in range(3):
        np.add.at(n, faces[:, k], cross)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def npz(rig, times, tmp_path_factory):
    path = tmp_path_factory.mktemp("npz") / "bake.npz"
    bake_cache(rig, rig.animation(None), times, path, fps=FPS, normals=True)
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def scale(ref: np.ndarray) -> float:
    return float(np.abs(ref).max())


# --- .npz ---------------------------------------------------------------------------------------


def test_npz_equals_float64_reference(npz, reference, times):
    ref_pos, ref_nrm = reference
    assert sorted(npz) == ["normals", "positions", "times"]
    assert npz["positions"].dtype == np.float32 and npz["normals"].dtype == np.float32
    assert npz["positions"].shape == ref_pos.shape == (len(times), 2 * 66, 3)
    np.testing.assert_array_equal(npz["times"], times)
    # float32 kernel: a few float32 ulps of the scene's scale (see tests/test_fastskin.py).
    assert np.abs(npz["positions"] - ref_pos).max() <= 1e-6 * scale(ref_pos)
    assert np.abs(npz["normals"] - ref_nrm).max() <= 1e-5


def test_positions_are_world_space_y_up(npz):
    """The cylinder stands along +y: its base ring stays at y = 0, everything else is above it,
    and at the first sample (a 15 degree bend) it is nearly its whole 2 m tall."""
    pos = npz["positions"][:, :66]  # the cylinder itself (linear weights)
    assert pos[:, :, 1].min() >= -1e-6
    assert np.ptp(pos[0, :, 1]) > 1.9  # 2 m tall, mostly along y


def test_npz_without_normals(rig, times, tmp_path, npz):
    path = tmp_path / "p.npz"
    bake_cache(rig, rig.animation(None), times, path, fps=FPS)
    with np.load(path) as z:
        assert sorted(z.files) == ["positions", "times"]
        np.testing.assert_array_equal(z["positions"], npz["positions"])


# --- .pc2 ---------------------------------------------------------------------------------------


def test_pc2_header_field_by_field_and_data(rig, times, tmp_path, npz):
    path = tmp_path / "bake.pc2"
    assert bake_cache(rig, rig.animation(None), times, path, fps=FPS) == [path]
    (magic, version, points, start, rate, samples), pos = read_pc2(path)
    assert magic == b"POINTCACHE2\0"
    assert version == 1
    assert points == 2 * 66
    assert start == pytest.approx(0.5 * FPS)  # first sample at 0.5 s is frame 6
    assert rate == 1.0  # one frame between samples at the cache's own fps
    assert samples == len(times)
    np.testing.assert_array_equal(pos, npz["positions"])


def test_pc2_sample_rate_for_another_fps(rig, times, tmp_path):
    """Baking at 12 samples/s into a 24 fps scene: two frames between samples."""
    path = tmp_path / "b.pc2"
    bake_cache(rig, rig.animation(None), times, path, fps=24.0)
    (_, _, _, start, rate, _), _ = read_pc2(path)
    assert (start, rate) == (12.0, pytest.approx(2.0))


def test_pc2_needs_even_spacing(rig, tmp_path):
    with pytest.raises(Skin2GltfError, match="evenly"):
        bake_cache(rig, None, [0.0, 0.1, 0.3], tmp_path / "u.pc2")
    assert list(tmp_path.iterdir()) == []


# --- .mdd ---------------------------------------------------------------------------------------


def test_mdd_is_big_endian_and_equals_npz(rig, times, tmp_path, npz):
    path = tmp_path / "bake.mdd"
    bake_cache(rig, rig.animation(None), times, path, fps=FPS)
    raw = path.read_bytes()
    assert raw[:4] == len(times).to_bytes(4, "big")
    assert raw[4:8] == (2 * 66).to_bytes(4, "big")
    t, pos = read_mdd(path)
    np.testing.assert_array_equal(t, times.astype(np.float32))
    np.testing.assert_array_equal(pos, npz["positions"])


# --- chunking -----------------------------------------------------------------------------------


@pytest.mark.parametrize("ext", ["npz", "pc2", "mdd", "glb"])
def test_chunk_boundaries_do_not_change_the_bytes(rig, times, tmp_path, ext):
    one, three, single = (tmp_path / f"{n}.{ext}" for n in ("one", "three", "single"))
    anim = rig.animation(None)
    normals = ext in ("npz", "glb")
    bake_cache(rig, anim, times, one, fps=FPS, normals=normals)
    bake_cache(rig, anim, times, three, fps=FPS, normals=normals, frames_per_chunk=3)
    bake_cache(rig, anim, times, single, fps=FPS, normals=normals, frames_per_chunk=1)
    assert len(times) % 3 != 0  # a short last chunk
    assert one.read_bytes() == three.read_bytes() == single.read_bytes()


@pytest.mark.parametrize(("name", "normals", "passes"), [
    ("c.pc2", False, 1), ("c.mdd", False, 1), ("c.npz", False, 1), ("c.npz", True, 2),
    ("c.gltf", False, 1), ("c.glb", False, 2), ("e.gltf", False, 2)])
def test_progress_after_every_chunk_of_every_pass(rig, times, tmp_path, name, normals, passes):
    calls = []
    bake_cache(rig, rig.animation(None), times, tmp_path / name, fps=FPS,
                      normals=normals, frames_per_chunk=3, embed=name == "e.gltf",
                      progress=lambda done, total: calls.append((done, total)))
    f = len(times)
    per_pass = [min(k, f) for k in range(3, f + 3, 3)]  # 3, 6, ..., then the short last chunk
    expected = [(k * f + d, passes * f) for k in range(passes) for d in per_pass]
    assert calls == expected


def test_a_bake_without_normals_chunks_by_the_positions_alone(rig, times, tmp_path, monkeypatch):
    """Without normals a chunk holds about CHUNK_BYTES of positions: 12 bytes a vertex a frame.
    Room for exactly two frames of positions gives chunks of two frames (skinning normals too,
    24 bytes a vertex a frame, would halve them)."""
    v = sum(m.positions.shape[0] for m in rig.meshes)
    monkeypatch.setattr(evaluate, "CHUNK_BYTES", 2 * 12 * v)
    calls = []
    bake_cache(rig, rig.animation(None), times, tmp_path / "c.npz", fps=FPS,
                      progress=lambda done, total: calls.append(done))
    f = len(times)
    assert calls == [min(k, f) for k in range(2, f + 2, 2)]


def test_default_chunk_is_bounded():
    assert evaluate.default_frames_per_chunk(1_000_000, False) == 5  # 60 MB per chunk
    assert evaluate.default_frames_per_chunk(1_000_000, True) == 2
    assert evaluate.default_frames_per_chunk(10, False) > 100_000


# --- no partial output --------------------------------------------------------------------------


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), RuntimeError("bug")])
@pytest.mark.parametrize("ext", ["npz", "pc2", "mdd", "glb", "gltf"])
def test_failing_bake_leaves_nothing(rig, times, tmp_path, monkeypatch, ext, error):
    path = tmp_path / f"bake.{ext}"
    path.write_bytes(b"old")
    chunks = -(-len(times) // 4)
    # .glb reads the frames twice (min/max first): fail while its file is being written.
    fail_at = chunks + 2 if ext == "glb" else 3
    real = fastskin.Blender.into
    calls = []

    def failing(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == fail_at:
            raise error
        return real(self, *args, **kwargs)

    monkeypatch.setattr(fastskin.Blender, "into", failing)
    expected = Skin2GltfError if isinstance(error, OSError) else RuntimeError
    with pytest.raises(expected, match="No space left" if expected is Skin2GltfError else "bug"):
        bake_cache(rig, rig.animation(None), times, path, fps=FPS, frames_per_chunk=4)
    assert len(calls) == fail_at
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"bake.{ext}"]
    assert path.read_bytes() == b"old"


# --- option checks ------------------------------------------------------------------------------


def test_bad_options_name_the_file_or_option(rig, times, tmp_path):
    anim = rig.animation(None)
    cases = [
        (tmp_path / "x.abc", {}, "x.abc"),
        (tmp_path / "x.pc2", {"fps": 0.0}, "--fps"),
        (tmp_path / "x.pc2", {"fps": -3.0}, "--fps"),
        (tmp_path / "x.pc2", {"normals": True}, "--normals"),
        (tmp_path / "x.mdd", {"normals": True}, "--normals"),
        (tmp_path / "x.npz", {"embed": True}, "--embed"),
        (tmp_path / "x.glb", {"embed": True}, "--embed"),
        (tmp_path / "x.npz", {"frames_per_chunk": 0}, "frames_per_chunk"),
    ]
    for path, kwargs, needle in cases:
        with pytest.raises(Skin2GltfError, match=needle) as e:
            bake_cache(rig, anim, times, path, **kwargs)
        assert "\n" not in str(e.value)
    for bad in ([], [0.0, 0.0], [1.0, 0.5], [0.0, np.nan]):
        with pytest.raises(Skin2GltfError, match="x.npz"):
            bake_cache(rig, anim, bad, tmp_path / "x.npz")
    assert list(tmp_path.iterdir()) == []


# --- the morph-target glTF ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def morph_files(rig, times, tmp_path_factory):
    d = tmp_path_factory.mktemp("morph")
    anim = rig.animation(None)
    files = {
        "glb": d / "bake.glb",
        "gltf": d / "bake.gltf",
        "embedded": d / "embedded.gltf",
    }
    assert bake_cache(rig, anim, times, files["glb"], normals=True) == [files["glb"]]
    written = bake_cache(rig, anim, times, files["gltf"], frames_per_chunk=5)
    bin_name = json.loads(files["gltf"].read_bytes())["buffers"][0]["uri"]
    assert re.fullmatch(r"bake\.[0-9a-f]{8}\.bin", bin_name)  # named by its content
    assert written == [files["gltf"], d / bin_name]
    bake_cache(rig, anim, times, files["embedded"], embed=True)
    assert sorted(p.name for p in d.iterdir()) == [
        bin_name,
        "bake.glb",
        "bake.gltf",
        "embedded.gltf",
    ]
    return files


@pytest.mark.parametrize("kind", ["glb", "gltf", "embedded"])
def test_morph_gltf_is_validator_clean(morph_files, kind):
    report = assert_valid(morph_files[kind])
    # The only info: UVs with no material to use them (kept for whoever adds one).
    infos = [(m["code"], m["pointer"]) for m in report["messages"] if m["severity"] == 2]
    assert infos == [("UNUSED_OBJECT", "/meshes/0/primitives/1/attributes/TEXCOORD_0")]


@pytest.mark.parametrize("kind", ["glb", "gltf", "embedded"])
def test_three_plays_the_cached_positions(morph_files, kind, npz, times, engine):
    path = morph_files[kind]
    keys = times.astype(np.float32).astype(np.float64)  # glTF stores key times as float32
    between = (keys[:-1] + keys[1:]) / 2
    three = replay(path, np.concatenate([keys, between]), engine=engine)
    assert three["duration"] == pytest.approx(keys[-1])
    meshes = three["meshes"]
    assert [m["vertex_count"] for m in meshes] == [66, 66]
    assert all(not m["is_skinned"] and m["morph_target_count"] == len(times) for m in meshes)
    got = np.concatenate([m["positions"] for m in meshes], axis=1)
    want = npz["positions"].astype(np.float64)
    tol = 1e-6 * scale(want)  # rest + delta in float32 against the float32 cache
    f = len(times)
    assert np.abs(got[:f] - want).max() <= tol
    # STEP: between two keys a viewer still shows the earlier frame.
    assert np.abs(got[f:] - want[:-1]).max() <= tol


def test_morph_gltf_layout(morph_files, times, npz):
    from helpers.gltf_raw import Raw

    raw = Raw(morph_files["glb"])
    js = raw.json
    assert "skins" not in js and len(js["nodes"]) == 1 and js["scenes"][0]["nodes"] == [0]
    mesh = js["meshes"][0]
    assert mesh["weights"] == [1.0] + [0.0] * (len(times) - 1)
    (channel,) = js["animations"][0]["channels"]
    sampler = js["animations"][0]["samplers"][channel["sampler"]]
    assert channel["target"]["path"] == "weights" and sampler["interpolation"] == "STEP"
    weights = raw.accessor(sampler["output"]).reshape(len(times), len(times))
    np.testing.assert_array_equal(weights, np.eye(len(times)))
    np.testing.assert_array_equal(raw.accessor(sampler["input"]).ravel(), times.astype("<f4"))
    for prim in mesh["primitives"]:
        assert len(prim["targets"]) == len(times)
        assert all(set(t) == {"POSITION", "NORMAL"} for t in prim["targets"])


def test_morph_frame_cap(rig, tmp_path):
    many = np.arange(gltf_morph.MAX_MORPH_FRAMES + 1) / 30.0
    with pytest.raises(Skin2GltfError, match="morph targets"):
        bake_cache(rig, None, many, tmp_path / "big.glb")
    assert list(tmp_path.iterdir()) == []


def test_write_morph_gltf_from_memory(rig, times, npz, tmp_path):
    path = tmp_path / "m.glb"
    gltf_morph.write_morph_gltf(rig, times, npz["positions"], path, normals=npz["normals"])
    assert path.read_bytes() == _bake_bytes(rig, times, tmp_path / "b.glb")


def _bake_bytes(rig, times, path):
    bake_cache(rig, rig.animation(None), times, path, normals=True)
    return path.read_bytes()


# --- our own reader (for inspect) ---------------------------------------------------------------


@pytest.mark.parametrize("ext", ["npz", "pc2", "mdd", "glb", "gltf"])
def test_read_cache_round_trip(rig, times, tmp_path, npz, ext):
    path = tmp_path / f"r.{ext}"
    normals = ext in ("npz", "glb")
    bake_cache(rig, rig.animation(None), times, path, fps=FPS, normals=normals)
    t, pos, nrm = caches.read_cache(path, fps=FPS)
    assert t == pytest.approx(times, abs=1e-6)
    tol = 0.0 if ext in ("npz", "pc2", "mdd") else 1e-6 * scale(npz["positions"])
    assert np.abs(np.asarray(pos, np.float64) - npz["positions"]).max() <= tol
    if normals:
        assert np.abs(nrm - npz["normals"]).max() <= 1e-6
    else:
        assert nrm is None


def test_read_cache_rejects_other_files(tmp_path):
    bad = tmp_path / "bad.pc2"
    bad.write_bytes(b"POINTCACHE3\0" + bytes(20))
    with pytest.raises(Skin2GltfError, match="bad.pc2"):
        caches.read_cache(bad)
    short = tmp_path / "short.mdd"
    short.write_bytes(struct.pack(">ii", 3, 10) + bytes(12))
    with pytest.raises(Skin2GltfError, match="short.mdd"):
        caches.read_cache(short)


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_better_deformers_bake_caches_that_read_back_like_any_other(rig, times, tmp_path,
                                                                     method):
    from skin2gltf import deformers

    mats = independent_skin_matrices(rig, times)
    if method == "dqs":
        expected = np.concatenate([ref.dqs(m.positions, m.joints, m.weights, mats)
                                   for m in rig.meshes], axis=1)
    else:  # CoR's centres are data here (test_deformers checks them against the paper's formula)
        expected = np.concatenate(
            [ref.cor(m.positions, m.joints, m.weights, mats, *deformers.mesh_cor_centers(m))
             for m in rig.meshes], axis=1)
    lbs = np.concatenate([ref.lbs(m.positions, m.joints, m.weights, mats) for m in rig.meshes],
                         axis=1)
    assert np.abs(expected - lbs).max() > 1e-3  # the methods really differ on this rig
    tol = 1e-5 * scale(expected)
    bake_cache(rig, rig.animation(None), times, tmp_path / "c.npz", fps=FPS,
                      deformer=method, frames_per_chunk=5)
    with np.load(tmp_path / "c.npz") as z:
        assert np.abs(z["positions"] - expected).max() <= tol
    bake_cache(rig, rig.animation(None), times, tmp_path / "c.pc2", fps=FPS,
                      deformer=method)
    assert np.abs(read_pc2(tmp_path / "c.pc2")[1] - expected).max() <= tol
    bake_cache(rig, rig.animation(None), times, tmp_path / "c.mdd", fps=FPS,
                      deformer=method)
    assert np.abs(read_mdd(tmp_path / "c.mdd")[1] - expected).max() <= tol
    with pytest.raises(Skin2GltfError, match="--method"):
        bake_cache(rig, None, times, tmp_path / "x.npz", deformer="magic")
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("pose", ["bend", "twist"])
def test_baked_lbs_normals_equal_babylons_skinned_normals(tmp_path, pose):
    """Babylon.js skins normals on the CPU (getNormalsData): an oracle for the bake's normals
    that shares nothing with our code."""
    from skin2gltf.io.gltf_write import write_gltf

    rig = generate.cylinder(weights="linear", pose=pose)
    anim = rig.animation(None)
    times = np.linspace(0.0, anim.duration, 9)
    glb = tmp_path / "c.glb"
    write_gltf(rig, glb)
    bake_cache(rig, anim, times, tmp_path / "c.npz", fps=FPS, normals=True)
    with np.load(tmp_path / "c.npz") as z:
        ours = z["normals"].astype(np.float64)
    theirs = replay(glb, times, engine="babylon", normals=True)["meshes"][0]["normals"]
    assert ours.shape == theirs.shape
    assert np.abs(theirs - theirs[0]).max() > 0.5  # the normals really turn
    assert np.abs(ours - theirs).max() <= 1e-5


# ---- bake --normals of meshes without normals ---------------------------------------------

@pytest.mark.parametrize("method", ["lbs", "dqs", "cor"])
def test_bake_normals_of_a_gltf_without_normals(method, tmp_path):
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    d = Doc(src)
    del d.js["meshes"][0]["primitives"][0]["attributes"]["NORMAL"]
    plain = d.save(tmp_path / "no_normals.gltf")
    out = tmp_path / "n.npz"
    r = run("bake", plain, "-o", out, "--method", method, "--normals", "--fps", "2")
    assert r.exit_code == 0, r.output
    n = read_npz(out)["normals"]
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)


def test_bake_normals_of_an_obj_without_vn(tmp_path):
    (tmp_path / "r.skeleton").write_text("-1 0 0 0 0 0 0 1\n0 0 1 0 0 0 0 1\n")
    (tmp_path / "r.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nsk 0 1\nsk 0 1\nsk 1 1\n"
                                    "sk 1 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
    for method in ("dqs", "cor"):
        out = tmp_path / f"{method}.npz"
        r = run("bake", tmp_path / "r.obj", "-o", out, "--method", method, "--normals")
        assert r.exit_code == 0, r.output
        assert read_npz(out)["normals"].shape[1:] == (4, 3)
