"""--resample and --simplify: the error they report, and the one --simplify keeps within TOL, is
that of the written clip against the INPUT clip, on the skinned mesh.

Judged independently: the clips sampled by scipy's Slerp and numpy (tests/helpers/reference.py) and
skinned by a reference linear blend, or both files replayed in three.js, at times the test
chooses itself (every key time of either clip and the midpoints, and a far denser grid).
"""

import re
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.oracles import replay, replay_info
from helpers.paths import SHARED
from helpers.reference import lbs, skin_matrices, world_frames
from scipy.spatial.transform import Rotation

from skin2gltf.cli import cli
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.rig import Animation, Channel

RESAMPLED = re.compile(r"resampled clip .* at (\S+) fps: .* worst vertex error \S+ m = (\S+) x "
                       r"diagonal against the input")
SIMPLIFIED = re.compile(r"simplified clip .*: ([\d,]+) -> ([\d,]+) keys, .* worst vertex error "
                        r"\S+ m = (\S+) x diagonal")
BVH = SHARED / "samples" / "bvh" / "mixamo_freebvh.bvh"
CESIUM = SHARED / "samples" / "gltf" / "CesiumMan.glb"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def wavy_rig(fps=24.0, seconds=1.5, amplitude=1.0):
    """The cylinder with a clip keyed ``fps`` times a second: its root and its middle joint
    swing and twist along sines of different periods (the root about its own rest turn), so
    that a key's corner matters."""
    rig = cylinder(segments=8, rings=9)
    names = rig.skeleton.names
    t = np.arange(round(seconds * fps) + 1) / fps
    rest = Rotation.from_quat(rig.skeleton.rotations[names.index("joint_0")])
    sway = Rotation.from_rotvec(np.stack([amplitude * 0.3 * np.sin(2 * np.pi * 0.7 * t),
                                          np.zeros_like(t),
                                          amplitude * 0.2 * np.sin(2 * np.pi * 1.1 * t + 1)],
                                         axis=1))
    bend = Rotation.from_rotvec(np.stack([amplitude * 0.6 * np.sin(2 * np.pi * 0.9 * t + 0.5),
                                          amplitude * 0.3 * np.cos(2 * np.pi * 0.6 * t),
                                          np.zeros_like(t)], axis=1))
    clip = Animation("wave", [
        Channel(names.index("joint_0"), "rotation", t, (rest * sway).as_quat()),
        Channel(names.index("joint_1"), "rotation", t, bend.as_quat())])
    return replace(rig, animations=[clip])


def union_times(a, b):
    """Every key time of either clip and the midpoint between each two consecutive ones."""
    keys = np.union1d(np.concatenate([c.times for c in a.channels]),
                      np.concatenate([c.times for c in b.channels]))
    return np.sort(np.concatenate([keys, 0.5 * (keys[1:] + keys[:-1])]))


def skinned(rig, clip, times):
    """(F, V, 3) every vertex of the rig's one mesh at ``times``, by the reference LBS."""
    (mesh,) = rig.meshes
    skin = rig.skins[mesh.skin]
    mats = skin_matrices(world_frames(rig.skeleton, clip, times), skin.joints,
                         skin.inverse_binds)
    return lbs(mesh.positions, mesh.joints, mesh.weights, mats)


def error_against(rig, reference, clip, times):
    """Worst vertex distance of ``clip`` from ``reference`` over ``times``, as a fraction of the
    bounding-box diagonal of ``reference``'s vertices there."""
    a, b = skinned(rig, reference, times), skinned(rig, clip, times)
    diagonal = np.linalg.norm(a.max(axis=(0, 1)) - a.min(axis=(0, 1)))
    return float(np.linalg.norm(a - b, axis=-1).max() / diagonal)


def positions(path, times):
    return np.concatenate([m["positions"] for m in replay(path, times)["meshes"]], axis=1)


def three_error(full, other, times):
    """Worst vertex distance between two files replayed by three.js at ``times``, over the
    diagonal of the first's vertices."""
    a, b = positions(full, times), positions(other, times)
    return float(np.linalg.norm(a - b, axis=-1).max()
                 / np.linalg.norm(a.max(axis=(0, 1)) - a.min(axis=(0, 1))))


# --- --resample -----------------------------------------------------------------------------


def test_resampling_24_keys_a_second_at_30_reports_the_error_against_the_input():
    from skin2gltf.resample import resample_with_report

    rig = wavy_rig()
    out, (report,) = resample_with_report(rig, 30, max_influences=None)
    (source,), (resampled,) = rig.animations, out.animations
    times = union_times(source, resampled)
    expected = error_against(rig, source, resampled, times)
    assert expected > 1e-3  # a 30 fps grid cuts the corners of keys 24 a second
    assert report.error.relative == pytest.approx(expected, rel=1e-9)
    assert report.error.times == times.size
    # Those times catch the worst: 24 times as many between them find no more than 1 % more.
    dense = np.linspace(times[0], times[-1], 24 * times.size)
    assert error_against(rig, source, resampled, dense) <= 1.01 * expected
    # At the source's own rate nothing is lost.
    _, (same,) = resample_with_report(rig, 24, max_influences=None)
    assert same.error.relative < 1e-9


def test_the_cli_reports_what_three_js_measures_against_the_input_and_warns(tmp_path):
    full, dense = tmp_path / "full.glb", tmp_path / "dense.glb"
    args = ["--angles", "0,50,-20,80,10,70,-30,40,0", "--seconds-per-key", 1 / 24,
            "--playback", "once"]
    assert run("cylinder", "-o", full, *args).exit_code == 0
    r = run("cylinder", "-o", dense, *args, "--resample", 30)
    assert r.exit_code == 0, r.output
    ((fps, reported),) = RESAMPLED.findall(r.stderr)
    assert float(fps) == 30
    a, b = read_gltf(full).animations[0], read_gltf(dense).animations[0]
    times = union_times(a, b)
    measured = three_error(full, dense, times)
    assert measured > 1e-3
    # The report prints three significant digits.
    assert float(reported) == pytest.approx(measured, rel=2e-3)
    warning = [line for line in r.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warning) == 1 and "--resample 24" in warning[0] and "--simplify" in warning[0]
    # At the source's rate: the same error as three.js finds (float32 noise), and no warning.
    r = run("cylinder", "-o", dense, *args, "--resample", 24)
    assert r.exit_code == 0 and "warning" not in r.stderr, r.output
    ((_, reported),) = RESAMPLED.findall(r.stderr)
    assert float(reported) < 1e-6 and three_error(full, dense, times) < 1e-6


# --- --resample then --simplify: the total against the input -----------------------------------


def test_resample_then_simplify_keeps_the_total_error_against_the_input_within_tol(tmp_path):
    # Gentle keys 24 a second resampled at 30 are about 5e-4 off; --simplify 1e-3 then has what
    # is left, and the whole is within 1e-3 of the input as three.js plays both.
    full, out = tmp_path / "full.glb", tmp_path / "out.glb"
    angles = ",".join(f"{40 * np.sin(k / 10):.3f}" for k in range(40))
    args = ["--angles", angles, "--seconds-per-key", 1 / 24, "--playback", "once"]
    assert run("cylinder", "-o", full, *args).exit_code == 0
    tol = 1e-3
    r = run("cylinder", "-o", out, *args, "--resample", 30, "--simplify", tol)
    assert r.exit_code == 0, r.output
    a, b = read_gltf(full).animations[0], read_gltf(out).animations[0]
    measured = three_error(full, out, np.linspace(0.0, replay_info(full)["animations"][0][
        "duration"], 801))
    measured = max(measured, three_error(full, out, union_times(a, b)))
    assert measured <= tol
    ((_, resampled),) = RESAMPLED.findall(r.stderr)
    ((before, after, reported),) = SIMPLIFIED.findall(r.stderr)
    assert "x diagonal against the input" in r.stderr.splitlines()[1]
    assert 0.1 * tol < float(resampled) < tol
    assert int(after.replace(",", "")) < int(before.replace(",", ""))
    assert float(reported) == pytest.approx(measured, rel=0.02)


def test_simplify_refuses_a_tolerance_that_resampling_alone_exceeds(tmp_path):
    out = tmp_path / "out.glb"
    args = ["--angles", "0,50,-20,80,10,70,-30,40,0", "--seconds-per-key", 1 / 24,
            "--playback", "once", "--resample", 30, "--simplify", 1e-4]
    r = run("cylinder", "-o", out, *args)
    assert r.exit_code == 2 and not out.exists()
    assert r.stderr.startswith("Error: --simplify: clip 'bend' is already ")
    assert "off the input" in r.stderr and "--resample" in r.stderr


# --- --simplify uses its budget -----------------------------------------------------------------


def test_a_looser_tolerance_keeps_strictly_fewer_keys_each_within_its_tolerance():
    from skin2gltf.simplify import simplify_rig

    rig = wavy_rig(fps=30, seconds=2.0, amplitude=0.1)
    (source,) = rig.animations
    keys = np.unique(source.channels[0].times)
    times = np.sort(np.concatenate([keys[:-1] + u * np.diff(keys) for u in (0, 0.25, 0.5, 0.75)]
                                   + [keys[-1:]]))
    counts = []
    for tol in (1e-4, 3e-4, 1e-3):
        out, (report,) = simplify_rig(rig, tol, max_influences=None)
        (simple,) = out.animations
        counts.append(sum(c.times.size for c in simple.channels))
        err = error_against(rig, source, simple, times)
        # The reference normalises rotation keys (as Babylon.js and Blender do); the report is
        # of the keys as stored (three.js): both within the tolerance, and the budget used.
        assert err <= tol and report.measured <= tol * report.diagonal, (tol, err)
        assert err > 0.3 * tol
    assert counts[0] > counts[1] > counts[2]


def mesh_frame_moved(rig, scale, offset):
    """The same rig with its mesh's own space scaled and moved (positions ``(p - offset) /
    scale``, inverse binds taking them back): an FBX export's centimetres under a 100x
    armature. Every posed vertex is where it was."""
    from skin2gltf.rig import Skin

    (mesh,) = rig.meshes
    back = np.eye(4)
    back[:3, :3] *= scale
    back[:3, 3] = offset
    skin = rig.skins[0]
    moved = Skin(skin.joints, skin.inverse_binds @ back, name=skin.name)
    return replace(rig, skins=[moved], meshes=[replace(mesh, positions=(mesh.positions - offset)
                                                       / scale)])


def test_the_keys_kept_do_not_depend_on_the_frame_of_the_mesh():
    from skin2gltf.simplify import simplify_rig

    rig = wavy_rig(fps=30, seconds=2.0)
    other = mesh_frame_moved(rig, 100.0, np.array([0.0, 2.0, 0.3]))
    times = np.linspace(0.0, 2.0, 61)
    a = skinned(rig, rig.animations[0], times)
    np.testing.assert_allclose(skinned(other, other.animations[0], times), a, atol=1e-9)
    for tol in (1e-4, 1e-3):
        (x,), (y,) = (simplify_rig(r, tol, max_influences=None)[0].animations
                      for r in (rig, other))
        assert [c.times.size for c in x.channels] == [c.times.size for c in y.channels], tol
        for cx, cy in zip(x.channels, y.channels, strict=True):
            np.testing.assert_array_equal(cx.times, cy.times)
            np.testing.assert_allclose(cx.values, cy.values, atol=1e-9)


@pytest.mark.skipif(not (BVH.is_file() and CESIUM.is_file()),
                    reason=f"the third-party samples are not in {SHARED / 'samples'}")
@pytest.mark.parametrize("src", [CESIUM, BVH], ids=lambda p: p.name)
def test_real_characters_get_smaller_files_for_looser_tolerances(tmp_path, src):
    sizes, worst = [], []
    for tol in (1e-4, 3e-4, 1e-3):
        out = tmp_path / f"{tol:g}.glb"
        r = run("convert", src, "-o", out, "--simplify", tol)
        assert r.exit_code == 0, r.output
        errors = [float(e) for _, _, e in SIMPLIFIED.findall(r.stderr)]
        assert errors and max(errors) <= tol
        sizes.append(out.stat().st_size)
        worst.append(max(errors))
    assert sizes[0] > sizes[1] > sizes[2], sizes
    assert worst[0] < worst[1] < worst[2]


def test_a_rig_too_big_to_pose_at_every_time_is_posed_where_the_bound_is_largest(monkeypatch):
    # With the vertex-pose budget of a rig 40x this size, 64 of the ~1,200 times are posed:
    # half where the per-joint bound is largest, and those hold the worst one.
    import skin2gltf.keyerror as keyerror
    from skin2gltf.resample import resample_with_report

    rig = wavy_rig(seconds=12.0)
    vertices = rig.meshes[0].positions.shape[0]
    monkeypatch.setattr(keyerror, "MEASURE_BUDGET", 16 * vertices)
    out, (report,) = resample_with_report(rig, 30, max_influences=None)
    times = union_times(rig.animations[0], out.animations[0])
    assert report.error.times == times.size > 1000 and report.error.measured_times <= 64
    a, b = skinned(rig, rig.animations[0], times), skinned(rig, out.animations[0], times)
    assert report.error.measured == pytest.approx(np.linalg.norm(a - b, axis=-1).max(), rel=1e-9)
    assert report.error.bound >= report.error.measured
    # The diagonal is the box of the times spread over the clip: nearly the whole clip's.
    diagonal = np.linalg.norm(a.max(axis=(0, 1)) - a.min(axis=(0, 1)))
    assert 0.98 * diagonal <= report.error.diagonal <= diagonal * (1 + 1e-12)
