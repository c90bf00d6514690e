"""Blender 5.0.1 (``bpy`` from PyPI, in ``.venv-blender``) plays our files as ``bake`` says.

Run by ``make test-blender`` (``pytest -m blender tests/blender``), never by ``make test``: it needs
the ~375 MB ``bpy`` wheel, which ``make blender-env`` installs. A missing Blender environment fails
these tests (it does not skip them). ``blender_eval.py`` runs inside that environment; here we
match its vertices to ours by rest position and compare with ``skin2gltf bake``.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

from skin2gltf.cli import cli

pytestmark = pytest.mark.blender

ROOT = Path(__file__).resolve().parents[2]
BLENDER_PY = ROOT / ".venv-blender" / "bin" / "python"
SCRIPT = Path(__file__).resolve().parent / "blender_eval.py"
MONSTER = ROOT / "fixtures" / "monster.obj"
FPS = 24  # Blender's default scene rate, which its glTF importer keeps


def run(*args):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert r.exit_code == 0, r.output
    return r


def blender(*args, out: Path) -> dict[str, np.ndarray]:
    assert BLENDER_PY.exists(), f"{BLENDER_PY} is missing: run `make blender-env`"
    proc = subprocess.run([str(BLENDER_PY), str(SCRIPT), *map(str, args), "--out", str(out)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return dict(np.load(out))


def diag(p: np.ndarray) -> float:
    return float(np.linalg.norm(p.max(axis=(0, 1)) - p.min(axis=(0, 1))))


def matched(result: dict[str, np.ndarray], rest: np.ndarray) -> np.ndarray:
    """Blender's positions (T, V, 3) in the order of our ``rest`` vertices (V, 3)."""
    assert "rest_0" in result and "rest_1" not in result, "expected one deformed mesh"
    dist, idx = cKDTree(result["rest_0"]).query(rest)
    assert dist.max() <= 1e-6 * float(np.ptp(rest, axis=0).max())
    return result["pos_0"][:, idx]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Cylinder and monster written with and without --resample 24, baked at 48 fps (every frame
    time and half frame of Blender's 24 fps) and at 24 fps as .pc2/.mdd/.npz."""
    d = tmp_path_factory.mktemp("blender")
    out = {}
    for name, src in (("cylinder", None), ("monster", MONSTER)):
        for tag, extra in (("raw", []), ("r24", ["--resample", FPS])):
            glb = d / f"{name}_{tag}.glb"
            if src is None:
                run("cylinder", "-o", glb, *extra)
            else:
                run("convert", src, "-o", glb, *extra)
            half = d / f"{name}_{tag}_48.npz"
            run("bake", glb, "-o", half, "--fps", 2 * FPS)
            out[name, tag] = (glb, dict(np.load(half)))
        glb = out[name, "r24"][0]
        for ext in (".pc2", ".mdd", ".npz"):
            run("bake", glb, "-o", d / f"{name}{ext}", "--fps", FPS)
        run("bake", glb, "-o", d / f"{name}_zup.pc2", "--fps", FPS, "--z-up")
        out[name, "dir"] = d
    return out


def replay_error(files, name, tag, tmp_path):
    glb, baked = files[name, tag]
    times = baked["times"]
    theirs = blender("gltf", glb, "--times", ",".join(repr(float(t)) for t in times),
                     out=tmp_path / "b.npz")
    from skin2gltf.io.gltf_read import read_gltf

    rest = read_gltf(glb).meshes[0].positions
    ours = baked["positions"].astype(np.float64)
    err = np.linalg.norm(matched(theirs, rest) - ours, axis=-1).max(axis=1) / diag(ours)
    assert np.abs(ours - ours[:1]).max() > 1e-2 * diag(ours)  # the clip moves the mesh
    return times, err


@pytest.mark.parametrize("name", ["cylinder", "monster"])
def test_resampled_at_24_fps_blender_plays_like_bake_at_frames_and_half_frames(
        files, name, tmp_path):
    times, err = replay_error(files, name, "r24", tmp_path)
    assert times.size >= 2 * 6 * FPS  # the whole clip, every frame and half frame
    worst = int(np.argmax(err))
    assert err.max() <= 1e-5, f"{name}: {err.max():.3g} of the diagonal at t={times[worst]:.4g}"
    print(f"{name} --resample {FPS}: Blender vs bake {err.max():.3g} of the diagonal")


@pytest.mark.parametrize("name, at_least", [("cylinder", 1e-4), ("monster", 2e-6)])
def test_without_resample_blender_interpolates_rotations_per_component(
        files, name, at_least, tmp_path):
    """Blender turns a LINEAR rotation sampler into per-component linear curves (not slerp):
    between sparse keys it differs from every glTF viewer. This is why --resample exists."""
    times, err = replay_error(files, name, "raw", tmp_path)
    keys = np.isin(np.round(times, 6), np.round(np.arange(0, times[-1] + 1), 6))
    assert err[keys].max() <= 1e-5  # on the source's keys Blender agrees
    assert err.max() >= at_least, f"{name}: only {err.max():.3g} between keys"
    print(f"{name} without --resample: Blender vs bake {err.max():.3g} of the diagonal")


@pytest.mark.parametrize("name", ["cylinder", "monster"])
@pytest.mark.parametrize("ext", [".pc2", ".mdd"])
def test_mesh_cache_modifier_reads_our_cache_exactly(files, name, ext, tmp_path):
    d = files[name, "dir"]
    baked = np.load(d / f"{name}.npz")
    ours = baked["positions"].astype(np.float64)
    frames = np.arange(ours.shape[0])
    theirs = blender("cache", files[name, "r24"][0], d / f"{name}{ext}", "--fps", FPS,
                     "--frames", ",".join(map(str, frames)), "--forward=+Z", "--up=-Y",
                     out=tmp_path / "c.npz")["pos_0"]
    err = np.abs(theirs - ours).max() / diag(ours)
    assert err <= 1e-6, f"{name}{ext}: {err:.3g}"


@pytest.mark.parametrize("name", ["cylinder", "monster"])
def test_z_up_cache_reads_with_the_modifier_defaults(files, name, tmp_path):
    d = files[name, "dir"]
    ours = np.load(d / f"{name}.npz")["positions"].astype(np.float64)
    frames = np.arange(ours.shape[0])
    cache = d / f"{name}_zup.pc2"
    theirs = blender("cache", files[name, "r24"][0], cache, "--fps", FPS,
                     "--frames", ",".join(map(str, frames)), "--forward=+Y", "--up=+Z",
                     out=tmp_path / "z.npz")["pos_0"]
    assert np.abs(theirs - ours).max() <= 1e-6 * diag(ours)
    # ... and the Y-up cache with those defaults is far off (the axes are the whole point).
    wrong = blender("cache", files[name, "r24"][0], d / f"{name}.pc2", "--fps", FPS,
                    "--frames", "0", "--forward=+Y", "--up=+Z", out=tmp_path / "w.npz")["pos_0"]
    assert np.abs(wrong[0] - ours[0]).max() > 1e-2 * diag(ours)


def test_int16_rotation_keys_play_like_the_same_keys_in_float32(tmp_path):
    """Rotation outputs as normalized shorts (what --simplify writes) are read as such: Blender
    plays the monster with its keys on the int16 lattice stored as SHORT exactly as it plays the
    same numbers stored as float32."""
    from dataclasses import replace

    from skin2gltf.io.gltf_read import read_gltf
    from skin2gltf.io.gltf_write import write_gltf
    from skin2gltf.quantize import snorm16_rotations

    src = tmp_path / "m24.glb"
    run("convert", MONSTER, "-o", src, "--resample", FPS)
    rig = read_gltf(src)
    (clip,) = rig.animations

    def with_rotations(f):
        chans = [replace(c, values=f(c.values)) if c.path == "rotation" else c
                 for c in clip.channels]
        return replace(rig, animations=[replace(clip, channels=chans)])

    shorts, floats = tmp_path / "shorts.glb", tmp_path / "floats.glb"
    write_gltf(with_rotations(snorm16_rotations), shorts)
    # A hair off the lattice, so the writer keeps float32 (the same numbers, rounded to it).
    write_gltf(with_rotations(lambda v: snorm16_rotations(v) * (1 + 1e-12)), floats)
    from helpers.gltf_raw import Raw

    for path, ctype in ((shorts, 5122), (floats, 5126)):
        js = Raw(path).json
        (anim,) = js["animations"]
        assert {js["accessors"][anim["samplers"][c["sampler"]]["output"]]["componentType"]
                for c in anim["channels"] if c["target"]["path"] == "rotation"} == {ctype}
    times = np.arange(0, 2 * 6 * FPS + 1) / (2 * FPS)
    arg = ",".join(repr(float(t)) for t in times)
    rest = rig.meshes[0].positions
    a = matched(blender("gltf", shorts, "--times", arg, out=tmp_path / "s.npz"), rest)
    b = matched(blender("gltf", floats, "--times", arg, out=tmp_path / "f.npz"), rest)
    assert np.abs(a - a[:1]).max() > 1e-2 * diag(a)  # the clip moves the mesh
    err = np.linalg.norm(a - b, axis=-1).max() / diag(a)
    assert err <= 1e-6, f"SHORT and float32 keys differ in Blender by {err:.3g} of the diagonal"
