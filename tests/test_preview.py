"""`skin2gltf preview` from the shell's point of view (rendering itself: test_render.py)."""

import imageio.v3 as iio
import numpy as np
import pytest
from click.testing import CliRunner
from scipy.ndimage import binary_erosion

from skin2gltf.cli import cli
from skin2gltf.render import BACKGROUND


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def rigid_glb(tmp_path_factory):
    p = tmp_path_factory.mktemp("preview") / "rigid.glb"
    assert run("cylinder", "-o", p, "--weights", "rigid").exit_code == 0
    return p


def mesh_mask(img):
    """Pixels far from the background and the grey floor: the rig."""
    rgb = img.astype(np.int64)
    saturation = rgb.max(axis=-1) - rgb.min(axis=-1)
    return saturation > 60


@pytest.mark.parametrize("time", ["0", "3"])
def test_still_size_and_rigid_weights_are_all_blue(rigid_glb, tmp_path, time):
    out = tmp_path / "w.png"
    r = run("preview", rigid_glb, "-o", out, "--mode", "weights", "--size", "320x240",
            "--time", time)
    assert r.exit_code == 0, r.output
    img = iio.imread(out)
    assert img.shape == (240, 320, 3)
    # Inside the mesh's silhouette (away from anti-aliased outlines), every pixel is the
    # single-joint colour of equation 17, pure blue: every vertex has one joint.
    inner = binary_erosion(mesh_mask(img), iterations=2)
    px = img[inner].astype(np.int64)
    assert inner.sum() > 1000
    blue = (px[:, 0] < 40) & (px[:, 1] < 40) & (px[:, 2] > 200)
    assert blue.mean() > 0.985


def test_sheet_of_the_four_keys_and_determinism(rigid_glb, tmp_path):
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    for out in (a, b):
        r = run("preview", rigid_glb, "-o", out, "--sheet", "4x1", "--end", "3",
                "--size", "160x120")
        assert r.exit_code == 0, r.output
    img = iio.imread(a)
    assert img.shape == (120, 640, 3)
    assert np.array_equal(img, iio.imread(b))
    cells = [img[:, 160 * k : 160 * (k + 1)] for k in range(4)]
    for k in range(3):
        assert np.abs(cells[k].astype(int) - cells[k + 1]).sum() > 0  # the keys differ


def test_gif_clip_keeps_the_rig_inside_the_frame(rigid_glb, tmp_path):
    out = tmp_path / "c.gif"
    r = run("preview", rigid_glb, "-o", out, "--fps", "2", "--size", "160x120", "--quiet")
    assert r.exit_code == 0, r.output
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 12  # 0 .. 5.5 s at 2 fps: the ping-pong's seam (6 s) is left out
    for f in frames[..., :3]:
        diff = np.abs(f.astype(int) - np.array(BACKGROUND)).sum(axis=-1) > 30
        share = diff.mean()
        assert 0.03 < share < 0.8
        assert not diff[0].any() and not diff[-1].any()
        assert not diff[:, 0].any() and not diff[:, -1].any()


@pytest.mark.parametrize("args,needle", [
    (["--size", "10x"], "--size"),
    (["--size", "0x10"], "--size"),
    (["--size", "8x8"], "--size: 8x8 is smaller than 16x16 pixels"),
    (["--size", "15x300", "--sheet", "2x1"], "--size: 15x300 is smaller than 16x16 pixels"),
    (["--mode", "xray"], "--mode"),
    (["--sheet", "4"], "--sheet"),
    (["--fps", "0", "-o", "{tmp}/x.gif"], "--fps"),
    (["-o", "{tmp}/x.jpg"], "x.jpg"),
    (["--sheet", "2x2", "-o", "{tmp}/x.gif"], "--sheet"),
    (["--clip", "dance"], "dance"),
])
def test_bad_preview_options(rigid_glb, tmp_path, args, needle):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "-o" not in args:
        args = ["-o", str(tmp_path / "x.png"), *args]
    r = run("preview", rigid_glb, *args)
    assert r.exit_code == 2, r.output
    errors = r.stderr.splitlines()  # exactly one line, the Error: line
    assert len(errors) == 1 and errors[0].startswith("Error: ") and needle in errors[0], r.stderr
    assert list(tmp_path.iterdir()) == []


def test_missing_input(tmp_path):
    r = run("preview", tmp_path / "none.glb", "-o", tmp_path / "x.png")
    assert r.exit_code == 2 and "none.glb" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_methods_side_by_side_share_one_camera(tmp_path):
    twist = tmp_path / "twist.glb"
    assert run("cylinder", "-o", twist, "--pose", "twist", "--angles", "0,180",
               "--playback", "once").exit_code == 0
    out = tmp_path / "m.png"
    r = run("preview", twist, "-o", out, "--method", "lbs,dqs,cor", "--time", "1",
            "--size", "160x160")
    assert r.exit_code == 0, r.output
    img = iio.imread(out)
    assert img.shape == (160, 480, 3)
    lbs, dqs, cor = (img[:, 160 * k : 160 * (k + 1)] for k in range(3))
    # LBS collapses the middle of the twisted cylinder (the candy wrapper); DQS and CoR keep
    # it round, so their silhouettes are wider at mid-height, and they agree with each other.
    def width_at_mid(cell):
        m = mesh_mask(cell) | (np.abs(cell.astype(int) - BACKGROUND).sum(-1) > 60)
        rows = np.flatnonzero(m.any(axis=1))
        mid = (rows.min() + rows.max()) // 2
        cols = np.flatnonzero(m[mid])
        return cols.max() - cols.min() + 1 if cols.size else 0

    assert width_at_mid(lbs) < 0.5 * width_at_mid(dqs)
    assert abs(width_at_mid(dqs) - width_at_mid(cor)) <= 2
    bad = run("preview", twist, "-o", tmp_path / "x.png", "--method", "lbs,magic")
    assert bad.exit_code == 2 and "magic" in bad.stderr
    assert not (tmp_path / "x.png").exists()


def test_heat_ramp_is_blenders_weight_paint():
    """The documented stops, and linear in between (written out by hand)."""
    from skin2gltf.preview import heat_colors

    w = np.array([0.0, 0.125, 0.25, 0.5, 0.6, 0.75, 0.875, 1.0, -1.0, 2.0])
    expected = [[0, 0, 1], [0, 0.5, 1], [0, 1, 1], [0, 1, 0], [0.4, 1, 0], [1, 1, 0],
                [1, 0.5, 0], [1, 0, 0], [0, 0, 1], [1, 0, 0]]
    assert np.allclose(heat_colors(w), expected, atol=1e-12)


def test_joint_heat_map_colours_each_vertex_by_its_weight(tmp_path):
    """On the linear cylinder joint 1's weight is z/L: ring z = L/4 is cyan, the base blue."""
    from skin2gltf.generate import cylinder
    from skin2gltf.preview import joint_index, scene_arrays

    rig = cylinder(weights="linear", caps=False)
    assert joint_index(rig, "joint_1") == joint_index(rig, "1") == 1
    a = scene_arrays(rig, rig.animations[0], np.array([0.0]), joint=1)
    height = rig.meshes[0].positions[:, 1]
    assert np.allclose(a["colors"][np.isclose(height, 1.0)], [0, 1, 1], atol=1e-12)
    assert np.allclose(a["colors"][np.isclose(height, 0.0)], [0, 0, 1], atol=1e-12)
    assert np.allclose(a["colors"][np.isclose(height, 3.0)], [1, 1, 0], atol=1e-12)
    glb = tmp_path / "lin.glb"
    assert run("cylinder", "-o", glb, "--no-caps").exit_code == 0
    out = tmp_path / "heat.png"
    r = run("preview", glb, "-o", out, "--mode", "weights", "--joint", "joint_1",
            "--size", "160x240", "--camera", "front")
    assert r.exit_code == 0, r.output
    px = iio.imread(out)[binary_erosion(mesh_mask(iio.imread(out)), iterations=2)]
    px = px.astype(np.int64)
    # Every colour of the ramp from blue through to yellow (weights 0 to 1 - 1/16 reach the
    # top ring at 1, red) shows; nothing else does.
    blue = (px[:, 2] > 200) & (px[:, 0] < 40) & (px[:, 1] < 60)
    red_ish = (px[:, 0] > 200) & (px[:, 2] < 40)
    assert blue.mean() > 0.02 and red_ish.mean() > 0.02
    assert not np.any((px[:, 0] > 100) & (px[:, 2] > 100))  # no magenta: not a ramp colour
    for bad in (["--joint", "nope"], ["--joint", "7"]):
        r = run("preview", glb, "-o", tmp_path / "x.png", "--mode", "weights", *bad)
        assert r.exit_code == 2 and "--joint: " in r.output
    r = run("preview", glb, "-o", tmp_path / "x.png", "--joint", "1")
    assert r.exit_code == 2 and "use it with --mode weights" in r.output
