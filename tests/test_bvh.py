"""BVH in and out, judged by three.js's own BVHLoader, scipy's Rotation and round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import reference
from helpers.bvh_oracle import bvh_world
from helpers.bvh_samples import ORDERS, SAMPLE_NAMES, random_bvh, random_tree, sample
from helpers.oracles import assert_valid, replay
from helpers.paths import ROOT, SAMPLES
from scipy.spatial.transform import Rotation

from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.bvh import (
    format_bvh,
    parse_bvh,
    read_bvh,
    skeleton_and_clip,
    write_bvh,
)
from skin2gltf.io.load import load_rig
from skin2gltf.rig import Channel

RNG = np.random.default_rng(11)


def size_of(world: np.ndarray) -> float:
    """The skeleton's size: the largest extent of its joints over all the frames given."""
    p = world[..., :3, 3].reshape(-1, 3)
    return float(np.ptp(p, axis=0).max())


def oracle_times(rig) -> np.ndarray:
    """Frame times and the midpoints between them (at least 9 times in all).

    three's QuaternionLinearInterpolant does a normalised lerp instead of a slerp when two keys
    are closer than about 3.6 degrees (dot >= 0.9995, Quaternion.slerpFlat); the two agree
    exactly at keys and halfway between them, so those are the times compared.
    """
    a = rig.animations[0]
    times = np.unique(np.concatenate([c.times for c in a.channels]))
    pick = np.unique(np.linspace(0, times.size - 1, min(times.size, 7)).round().astype(int))
    mids = (times[pick[:-1]] + times[pick[:-1] + 1]) / 2 if times.size > 1 else times[:0]
    return np.concatenate([times[pick], mids, [-1.0, times[-1] + 1.0]])


def assert_matches_three(path: Path, scale: float = 1.0, **read_options) -> None:
    rig = read_bvh(path, body="none", scale=scale, **read_options)
    times = oracle_times(rig)
    assert times.size >= 9
    ref = bvh_world(path, times)
    ours = reference.world_frames(rig.skeleton, rig.animations[0], times)
    assert len(ref["names"]) == len(rig.skeleton)
    for theirs, mine in zip(ref["names"], rig.skeleton.names, strict=True):
        assert mine == theirs or (theirs == "ENDSITE" and mine.endswith("_end")), (mine, theirs)
    size = size_of(ours)
    err = np.abs(ref["world"][..., :3, 3] - ours[..., :3, 3]).max() / size
    assert err < 1e-6, f"{path.name}: joint positions differ from three.js by {err:.3g} x size"
    rot_err = np.abs(ref["world"][..., :3, :3] - ours[..., :3, :3]).max()
    assert rot_err < 1e-6, f"{path.name}: joint rotations differ from three.js by {rot_err:.3g}"


# -- three.js BVHLoader as the oracle ----------------------------------------------------------


@pytest.mark.parametrize("name", SAMPLE_NAMES)
def test_samples_match_three_bvhloader(name):
    assert_matches_three(sample(name))


GENERATED = {
    **{f"order_{o}": dict(orders=(o,), seed=i) for i, o in enumerate(ORDERS)},
    "mixed_orders_six_channels": dict(orders=ORDERS, six=(2, 4, 5), seed=7, joints=12),
    "interleaved_channels": dict(orders=("YXZ", "XZY"), six=(1, 3), interleave=True, seed=8),
    "several_roots": dict(roots=3, joints=10, orders=("ZYX", "XYZ"), seed=9),
    "crlf_spaces": dict(crlf=True, indent="  ", seed=10, orders=("YZX",)),
    "small_steps": dict(seed=12, angle_range=2.0, frames=30),
}


@pytest.mark.parametrize("case", GENERATED, ids=list(GENERATED))
def test_generated_files_match_three_bvhloader(tmp_path, case):
    path = tmp_path / f"{case}.bvh"
    path.write_bytes(random_bvh(**GENERATED[case]).encode())
    assert_matches_three(path)


def test_several_roots_are_kept():
    bvh = parse_bvh(random_bvh(seed=3, roots=3, joints=9), "r.bvh")
    assert int(np.sum(bvh.parents < 0)) == 3


# -- dialects ---------------------------------------------------------------------------------

CANONICAL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 1 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Leg
\t{
\t\tOFFSET 0 -1 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0 10 20 30
1 2 3 40 50 60 70 80 90
"""

DIALECTS = {
    "crlf": CANONICAL.replace("\n", "\r\n"),
    "spaces_and_trailing_blanks": "\n".join(
        ln.replace("\t", "    ") + "  " for ln in CANONICAL.splitlines()) + "\n\n\n",
    "braces_on_the_same_line": CANONICAL.replace("Hips\n{", "Hips {").replace(
        "Leg\n\t{", "Leg {").replace("0 -1 0\n\t\t}", "0 -1 0 }"),
    "lower_case_keywords": CANONICAL.replace("End Site", "end site").replace(
        "Zrotation", "zrotation").replace("MOTION", "motion").replace("Frames:", "frames:"),
    "blank_lines_and_bom": "\ufeff\n" + CANONICAL.replace("MOTION\n", "\nMOTION\n\n"),
    "offset_after_channels": CANONICAL.replace(
        "\tOFFSET 0 1 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "\tOFFSET 0 1 0"),
    "names_with_spaces": CANONICAL.replace("ROOT Hips", "ROOT Bip01  Hips").replace(
        "JOINT Leg", "JOINT Bip01 L Leg"),
    "tabs_in_headers": CANONICAL.replace("Frames: 2", "Frames:\t2").replace(
        "Frame Time: 0.5", "Frame  Time:\t0.5"),
}


@pytest.mark.parametrize("case", DIALECTS, ids=list(DIALECTS))
def test_dialects_read_like_the_canonical_file(tmp_path, case):
    (tmp_path / "a.bvh").write_text(CANONICAL)
    (tmp_path / "b.bvh").write_bytes(DIALECTS[case].encode())
    a, b = (read_bvh(tmp_path / n, body="none") for n in ("a.bvh", "b.bvh"))
    names = ["Hips", "Leg", "Leg_end"]
    if case == "names_with_spaces":
        names = ["Bip01 Hips", "Bip01 L Leg", "Bip01 L Leg_end"]
    assert a.skeleton.names == ["Hips", "Leg", "Leg_end"] and b.skeleton.names == names
    t = np.linspace(0, 0.5, 5)
    assert np.array_equal(reference.world_frames(a.skeleton, a.animations[0], t),
                          reference.world_frames(b.skeleton, b.animations[0], t))


def test_canonical_values_and_options(tmp_path):
    (tmp_path / "a.bvh").write_text(CANONICAL)
    rig = read_bvh(tmp_path / "a.bvh", body="none", scale=0.01)
    w = reference.world_frames(rig.skeleton, rig.animations[0], [0.5])[0]
    # The root's translation is its OFFSET plus its position channels.
    assert np.allclose(w[0, :3, 3], [0.01, 0.03, 0.03])
    r = Rotation.from_euler("ZXY", [40, 50, 60], degrees=True).as_matrix()
    assert np.allclose(w[0, :3, :3], r)
    assert np.allclose(w[1, :3, 3], w[0, :3, 3] + r @ [0, -0.01, 0])
    up = read_bvh(tmp_path / "a.bvh", body="none", up="z")
    wz = reference.world_frames(up.skeleton, up.animations[0], [0.5])[0]
    assert np.allclose(wz[:, :3, 3], (w[:, :3, 3] * 100) @ np.array(
        [[1, 0, 0], [0, 0, 1], [0, -1, 0]]).T)
    assert rig.animations[0].key_count == 2
    assert np.allclose(rig.animations[0].channels[0].times, [0.0, 0.5])


def test_zero_frames_is_a_rest_pose(tmp_path):
    p = tmp_path / "z.bvh"
    p.write_text(CANONICAL.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.1\n")
    rig = read_bvh(p)
    assert rig.animations == [] and len(rig.meshes) == 1


def test_reading_is_vectorised_enough_for_long_files(tmp_path):
    # Not a timing test (that is bench/bench_bvh.py): 3,000 frames must come back intact.
    text = random_bvh(seed=5, frames=3000, joints=20)
    bvh = parse_bvh(text, "long.bvh")
    last = np.array(text.strip().splitlines()[-1].split(), dtype=float)
    assert bvh.motion.shape == (3000, last.size) and np.array_equal(bvh.motion[-1], last)


# -- round trips through our writer --------------------------------------------------------------


def round_trip_cases():
    cyl = cylinder()
    monster = load_rig(ROOT / "fixtures" / "monster.obj")
    return {
        "cylinder": (cyl.skeleton, cyl.animations[0]),
        "monster": (monster.skeleton, monster.animations[0]),
        "random_tree": random_tree(4),
    }


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YZX"])
@pytest.mark.parametrize("case", ["cylinder", "monster", "random_tree"])
def test_round_trip_keeps_every_joint_frame(case, order):
    skeleton, clip = round_trip_cases()[case]
    text = format_bvh(skeleton, clip, rotation_order=order)
    back, back_clip = skeleton_and_clip(parse_bvh(text, "rt.bvh"))
    times = np.unique(np.concatenate([c.times for c in clip.channels]))
    back_times = np.unique(np.concatenate([c.times for c in back_clip.channels]))
    assert back_times.size == times.size and np.allclose(back_times, times, atol=1e-9)
    want = reference.world_frames(skeleton, clip, times)
    got = reference.world_frames(back, back_clip, back_times)
    index = {n: i for i, n in enumerate(back.names)}
    same = [index[n.replace(" ", "_")] for n in skeleton.names]
    got = got[:, same]
    size = size_of(want)
    assert np.abs(got[..., :3, 3] - want[..., :3, 3]).max() < 1e-6 * size
    # Rotations: the BVH frame is the rig's without its (uniform) scale, turned back by its
    # rest rotation, so that the BVH's zero pose is the rig's rest pose in world axes.
    def unit(m):
        return m[..., :3, :3] / np.linalg.norm(m[..., :3, :3], axis=-2, keepdims=True)

    rest = unit(reference.world_frames(skeleton, None, [0.0])[0])
    assert np.abs(got[..., :3, :3] - unit(want) @ rest.swapaxes(-1, -2)).max() < 1e-6
    assert len(back) <= len(skeleton) + sum(1 for j in range(len(skeleton))
                                            if j not in skeleton.parents)


def test_round_trip_of_a_read_file_keeps_its_end_sites_and_channels(tmp_path):
    text = random_bvh(seed=2, joints=7, six=(3,))
    first = skeleton_and_clip(parse_bvh(text, "a.bvh"))
    again_text = format_bvh(*first)
    again = skeleton_and_clip(parse_bvh(again_text, "b.bvh"))
    assert again[0].names == first[0].names
    t = np.arange(12) / 30.0
    assert np.allclose(reference.world_frames(*again, t), reference.world_frames(*first, t),
                       atol=1e-8)
    assert "CHANNELS 6" in again_text.split("JOINT j3_ZXY")[1].split("\n")[3]


def test_fps_resamples_and_uneven_keys_need_it(tmp_path):
    rig = cylinder()
    out = tmp_path / "c.bvh"
    write_bvh(rig, out, fps=10)
    back = read_bvh(out, body="none")
    t = np.arange(61) / 10.0
    assert back.animations[0].key_count == 61
    want = reference.world_frames(rig.skeleton, rig.animations[0], t)
    got = reference.world_frames(back.skeleton, back.animations[0], t)
    same = [back.skeleton.names.index(name) for name in rig.skeleton.names]
    assert np.abs(got[:, same][..., :3, 3] - want[..., :3, 3]).max() < 1e-6 * size_of(want)
    sk, clip = random_tree(1)
    clip.channels[0] = Channel(0, "translation", [0.0, 0.1, 0.35], np.zeros((3, 3)))
    with pytest.raises(Skin2GltfError, match="not evenly spaced.*--fps"):
        format_bvh(sk, clip)


def test_non_uniform_scale_cannot_be_written():
    sk, clip = random_tree(2)
    sk.scales[2] = [1.0, 1.0 + 2e-5, 1.0]  # float32 noise: taken as uniform
    format_bvh(sk, clip)
    sk.scales[2] = [1.0, 1.001, 1.0]
    with pytest.raises(Skin2GltfError, match="'bone 2' has a non-uniform"):
        format_bvh(sk, clip)


# -- convert: a body, or the skeleton only -------------------------------------------------------


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.parametrize("body", ["capsules", "none"])
@pytest.mark.parametrize("name", SAMPLE_NAMES)
def test_convert_sample_validates_and_three_replays_the_joints(tmp_path, name, body):
    src = sample(name)
    out = tmp_path / "walk.glb"
    r = run("convert", src, "-o", out, "--scale", "0.01", "--body", body)
    assert r.exit_code == 0, r.output
    assert_valid(out)
    frames = read_bvh(src, body="none").animations[0].key_count
    times = np.linspace(0, frames - 1, 9).round() / 30.0
    played = replay(out, times, nodes=True)
    assert len(played["meshes"]) == (1 if body == "capsules" else 0)
    ref = bvh_world(src, times)["world"][..., :3, 3] * 0.01
    got = np.stack([played["nodes"][j][:, :3, 3] for j in range(ref.shape[1])], axis=1)
    # glTF stores float32: compare within 1e-5 of the skeleton's size.
    assert np.abs(got - ref).max() < 1e-5 * size_of(bvh_world(src, times)["world"]) * 0.01


@pytest.mark.parametrize("case", ["cylinder", "monster", "random_tree"])
def test_three_bvhloader_reads_our_bvh_where_our_rig_puts_the_joints(tmp_path, case):
    skeleton, clip = round_trip_cases()[case]
    path = tmp_path / f"{case}.bvh"
    path.write_text(format_bvh(skeleton, clip, rotation_order="YXZ"))
    times = np.unique(np.concatenate([c.times for c in clip.channels]))
    ref = bvh_world(path, times)
    want = reference.world_frames(skeleton, clip, times)[..., :3, 3]
    # The file lists joints depth first, which need not be the rig's order: match by name.
    where = {n: i for i, n in enumerate(ref["names"]) if n != "ENDSITE"}
    assert sorted(where) == sorted(n.replace(" ", "_") for n in skeleton.names)
    got = ref["world"][:, [where[n.replace(" ", "_")] for n in skeleton.names]][..., :3, 3]
    assert np.abs(got - want).max() < 1e-6 * size_of(reference.world_frames(skeleton, clip, times))


GLTF_SAMPLES = ["SimpleSkin.gltf", "RiggedSimple.gltf", "CesiumMan.glb", "Fox.glb",
                "RobotExpressive.glb"]


@pytest.mark.parametrize("name", GLTF_SAMPLES)
def test_gltf_samples_as_bvh_play_in_three_where_our_rig_puts_the_joints(tmp_path, name):
    src = SAMPLES.parent / "gltf" / name
    if not src.is_file():
        pytest.skip(f"third-party glTF sample {src} is not there")
    rig = load_rig(src)
    out = tmp_path / "x.bvh"
    write_bvh(rig, out)
    clip = rig.animations[0]
    times = np.unique(np.concatenate([c.times for c in clip.channels]))
    times = times[np.linspace(0, times.size - 1, 9).round().astype(int)]
    ref = bvh_world(out, times)
    where = {n: i for i, n in enumerate(ref["names"]) if n != "ENDSITE"}
    # Every skin joint is a BVH joint of the same name, but a still leaf "<parent>_end",
    # which is written as its parent's End Site.
    joints = sorted({int(j) for s in rig.skins for j in s.joints})
    names = [(rig.skeleton.names[j] or f"node_{j}").replace(" ", "_") for j in joints]
    kept = [k for k, n in enumerate(names) if n in where]
    assert all(names[k].endswith("_end") for k in range(len(names)) if k not in kept)
    want = reference.world_frames(rig.skeleton, clip, times)[:, [joints[k] for k in kept]]
    got = ref["world"][:, [where[names[k]] for k in kept]]
    # Exporters' float32 scale keys are uniform only to about 1e-5 (see UNIFORM_SCALE_TOLERANCE).
    assert np.abs(got[..., :3, 3] - want[..., :3, 3]).max() <= 1e-4 * size_of(want)


def test_make_batch_converts_bvh(tmp_path):
    import subprocess

    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    (src / "walk.bvh").write_text(CANONICAL)
    r = subprocess.run(["make", "--no-print-directory", "-C", str(ROOT), "batch", f"SRC={src}",
                        f"DST={dst}"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "scale" not in r.stdout  # no scale forced: the reader's own (its guess) applies
    assert_valid(dst / "walk.glb")


def test_bvh_output_from_the_command_line(tmp_path):
    out = tmp_path / "monster.bvh"
    r = run("convert", ROOT / "fixtures" / "monster.obj", "-o", out, "--rotation-order", "yxz")
    assert r.exit_code == 0, r.output
    text = out.read_text()
    assert "CHANNELS 3 Yrotation Xrotation Zrotation" in text
    assert len(load_rig(out, body="none").skeleton) >= 31


def test_bvh_input_options_are_checked(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    r = run("convert", glb, "-o", tmp_path / "d.glb", "--scale", "0.01")
    assert r.exit_code == 2 and "--scale applies to .bvh input only" in r.output
    src = tmp_path / "a.bvh"
    src.write_text(CANONICAL)
    r = run("convert", src, "-o", tmp_path / "d.glb", "--scale", "-1")
    assert r.exit_code == 2 and "Error: --scale: -1.0 is not a positive number" in r.output
    r = run("convert", src, "-o", tmp_path / "d.bvh", "--clip", "nope")
    assert r.exit_code == 2 and "no clip named 'nope'" in r.output
    r = run("convert", src, "-o", tmp_path / "d.glb", "--fps", "10")
    assert r.exit_code == 2 and "--clip and --fps apply to .bvh output only" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bvh", "c.glb"]
    assert run("convert", src.rename(tmp_path / "UP.BVH"), "-o", tmp_path / "u.glb").exit_code == 0


@pytest.mark.parametrize("command", ["inspect", "preview", "bake"])
def test_other_commands_take_bvh(tmp_path, command):
    src = tmp_path / "a.bvh"
    src.write_text(CANONICAL)
    args = {"inspect": ["--json"], "preview": ["-o", tmp_path / "p.png", "--size", "64x48",
                                               "--quiet"],
            "bake": ["-o", tmp_path / "b.npz"]}[command]
    r = run(command, src, *args)
    assert r.exit_code == 0, r.output
    if command == "inspect":
        assert '"name": "Leg_end"' in r.output and '"problems": []' in r.output


# -- bad files ---------------------------------------------------------------------------------

HEAD = CANONICAL.split("MOTION")[0]
BAD = [
    ("huge_offset", CANONICAL.replace("OFFSET 0 -1 0\n\t\tCHANNELS",
                                      "OFFSET 0 -1e308 0\n\t\tCHANNELS"),
     8, "OFFSET y: '-1e308' is beyond ±1e+12"),
    ("frame_count_of_5000_digits", CANONICAL.replace("Frames: 2", "Frames: " + "9" * 5000), 17,
     "Frames: '" + "9" * 40 + "...' is not a frame count (0 or more, at most 18 digits)"),
    ("huge_frame_value", CANONICAL.replace("1 2 3 40", "1 2e200 3 40"), 20,
     "value 2 '2e200' is beyond ±1e+12"),
    ("no_hierarchy", CANONICAL.replace("HIERARCHY", "HIERARCHIE"), 1,
     "expected HIERARCHY, found 'HIERARCHIE'"),
    ("no_root", "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 1\n", 2, "HIERARCHY has no ROOT"),
    ("missing_motion", HEAD, 15, "no MOTION section"),
    ("missing_motion_with_frames", HEAD + "Frames: 1\n", 16,
     "expected ROOT or MOTION, found 'Frames:'"),
    ("unclosed_brace", CANONICAL.replace("\t}\n}\n", "\t}\n"), 2,
     "unbalanced braces: the block of 'Hips' is never closed"),
    ("extra_brace", CANONICAL.replace("\t}\n}\n", "\t}\n}\n}\n"), 16,
     "unbalanced braces: '}' without a matching '{'"),
    ("unknown_channel", CANONICAL.replace("3 Zrotation", "3 Wrotation"), 9,
     "CHANNELS of 'Leg': unknown channel 'Wrotation' (expected Xposition, Yposition, "
     "Zposition, Xrotation, Yrotation, Zrotation)"),
    ("repeated_channel", CANONICAL.replace("Zrotation Xrotation Yrotation\n\t\tEnd",
                                           "Zrotation Xrotation Zrotation\n\t\tEnd"), 9,
     "CHANNELS of 'Leg': Zrotation is given twice"),
    ("channel_count", CANONICAL.replace("CHANNELS 3", "CHANNELS 7"), 9,
     "CHANNELS of 'Leg': '7' is not a channel count from 0 to 6"),
    ("too_few_channel_names", CANONICAL.replace("CHANNELS 3 Zrotation Xrotation Yrotation",
                                                "CHANNELS 4 Zrotation Xrotation Yrotation"), 10,
     "CHANNELS of 'Leg': unknown channel 'End' (expected Xposition, Yposition, Zposition, "
     "Xrotation, Yrotation, Zrotation)"),
    ("bad_offset", CANONICAL.replace("OFFSET 0 -1 0\n\t\tCHANNELS", "OFFSET 0 x 0\n\t\tCHANNELS"),
     8, "OFFSET y: 'x' is not a number"),
    ("nan_offset", CANONICAL.replace("OFFSET 0 1 0", "OFFSET 0 nan 0"), 4,
     "OFFSET y: 'nan' is not a finite number"),
    ("no_offset", CANONICAL.replace("\t\tOFFSET 0 -1 0\n\t\tCHANNELS", "\t\tCHANNELS"), 13,
     "'Leg' has no OFFSET"),
    ("no_channels", CANONICAL.replace("\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n", ""), 13,
     "'Leg' has no CHANNELS"),
    ("end_site_channels", CANONICAL.replace("\t\t\tOFFSET 0 -1 0\n",
                                            "\t\t\tOFFSET 0 -1 0\n\t\t\tCHANNELS 0\n"), 13,
     "an End Site has no CHANNELS"),
    ("end_site_child", CANONICAL.replace("\t\t\tOFFSET 0 -1 0\n",
                                         "\t\t\tOFFSET 0 -1 0\n\t\t\tJOINT x\n"), 13,
     "an End Site cannot have children"),
    ("joint_outside_root", "HIERARCHY\nJOINT a\n{\n}\n" + "MOTION\n", 2, "JOINT outside any ROOT"),
    ("nested_root", CANONICAL.replace("JOINT Leg", "ROOT Leg"), 6,
     "ROOT inside another joint (use JOINT)"),
    ("no_name", CANONICAL.replace("JOINT Leg", "JOINT"), 6, "JOINT without a name"),
    ("no_brace", CANONICAL.replace("ROOT Hips\n{", "ROOT Hips\nOFFSET"), 3,
     "expected '{' after ROOT Hips, found 'OFFSET'"),
    ("duplicate_name", CANONICAL.replace("JOINT Leg", "JOINT Hips"), 6,
     "joint name 'Hips' is used twice (first on line 2)"),
    ("frames_negative", CANONICAL.replace("Frames: 2", "Frames: -1"), 17,
     "Frames: '-1' is not a frame count (0 or more, at most 18 digits)"),
    ("frames_superscript", CANONICAL.replace("Frames: 2", "Frames: \u00b2"), 17,
     "Frames: '\u00b2' is not a frame count (0 or more, at most 18 digits)"),
    ("channel_count_superscript", CANONICAL.replace("CHANNELS 3", "CHANNELS \u00b3"), 9,
     "CHANNELS of 'Leg': '\u00b3' is not a channel count from 0 to 6"),
    ("frames_missing", CANONICAL.replace("Frames: 2\n", ""), 17,
     "expected 'Frames: ...', found 'Frame Time: 0.5'"),
    ("frame_time_zero", CANONICAL.replace("Frame Time: 0.5", "Frame Time: 0"), 18,
     "Frame Time: '0' is not a positive number of seconds"),
    ("frame_time_missing", HEAD + "MOTION\nFrames: 0\n", 17,
     "the file ends where 'Frame Time:' is expected"),
    ("huge_frame_count", CANONICAL.replace("Frames: 2", "Frames: 1000000000000"), 17,
     "Frames: 1000000000000 but the file has 2 frame lines"),
    ("too_many_frame_lines", CANONICAL + "1 2 3 4 5 6 7 8 9\n", 21,
     "more frame lines than Frames: 2"),
    ("short_frame_line", CANONICAL.replace("1 2 3 40 50 60 70 80 90", "1 2 3 40 50 60 70 80"), 20,
     "frame 1 has 8 values; the 2 joints have 9 channels"),
    ("long_frame_line", CANONICAL.replace("0 0 0 0 0 0 10 20 30", "0 0 0 0 0 0 10 20 30 40"), 19,
     "frame 0 has 10 values; the 2 joints have 9 channels"),
    ("nan_value", CANONICAL.replace("70 80 90", "70 nan 90"), 20,
     "value 8 'nan' is not a finite number"),
    ("infinite_value", CANONICAL.replace("10 20 30", "10 -inf 30"), 19,
     "value 8 '-inf' is not a finite number"),
    ("word_value", CANONICAL.replace("40 50", "40 abc"), 20,
     "value 5 'abc' is not a finite number"),
    ("two_points", CANONICAL.replace("40 50", "40 5.0.1"), 20,
     "value 5 '5.0.1' is not a finite number"),
    ("not_utf8", CANONICAL.encode().replace(b"Leg", b"L\xe9g"), 6, "not UTF-8 text (byte 0xe9)"),
]


@pytest.mark.parametrize(("name", "text", "line", "message"), BAD, ids=[c[0] for c in BAD])
@pytest.mark.parametrize("command", ["convert", "convert-bvh", "inspect", "bake"])
def test_bad_bvh_files_from_the_command_line(tmp_path, command, name, text, line, message):
    bad = tmp_path / f"{name}.bvh"
    bad.write_bytes(text if isinstance(text, bytes) else text.encode())
    before = sorted(p.name for p in tmp_path.iterdir())
    out = {"convert": "out.glb", "convert-bvh": "out.bvh", "bake": "out.npz"}.get(command)
    args = [command.split("-")[0], bad] + (["-o", tmp_path / out] if out else [])
    r = run(*args)
    assert r.exit_code == 2, r.output
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("Error:")]
    assert errors == [f"Error: {bad}:{line}: {message}"], r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_the_bad_file_table_is_all_good_without_its_fault(tmp_path):
    # Each case differs from CANONICAL by its fault alone: the canonical file reads.
    p = tmp_path / "ok.bvh"
    p.write_text(CANONICAL)
    assert len(read_bvh(p).skeleton) == 3


def test_a_lone_joint_has_no_body_but_a_skeleton(tmp_path):
    src = tmp_path / "dot.bvh"
    src.write_text("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation "
                   "Yrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n")
    r = run("convert", src, "-o", tmp_path / "x.glb")
    assert r.exit_code == 2
    assert r.stderr.strip() == (f"Error: {src}: the skeleton has no bone to build a body around "
                                "(use --body none)")
    assert run("convert", src, "-o", tmp_path / "x.glb", "--body", "none").exit_code == 0
    assert_valid(tmp_path / "x.glb")


def test_a_skeleton_only_rig_cannot_be_previewed_or_baked(tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text(CANONICAL)
    r = run("preview", src, "-o", tmp_path / "p.png", "--body", "none", "--quiet")
    assert r.exit_code == 2 and "Error: rig 'a' has no mesh to show" in r.output
    r = run("bake", src, "-o", tmp_path / "b.npz", "--body", "none")
    assert r.exit_code == 2 and "no mesh vertices to bake" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bvh"]
