"""Previews of a character that travels: the camera follows it (the default when it travels
farther than its own size, with a note), or frames the whole path (`--camera-motion fixed`)."""

from __future__ import annotations

import math
import os

import imageio.v3 as iio
import numpy as np
import pytest
from click.testing import CliRunner
from helpers.bvh_samples import walk_bvh

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf.cli import cli  # noqa: E402
from skin2gltf.render import (  # noqa: E402
    MARGIN,
    PreviewScene,
    camera_for,
    camera_path,
    project,
    render_frames,
    travel_and_size,
)

SIZE = (160, 120)
NOTE = "note: the camera follows the character"

def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def silhouette(image: np.ndarray) -> np.ndarray:
    """The weight colours of ``--mode weights`` (saturated), not the grey floor or the ink."""
    rgb = image[..., :3].astype(int)
    return rgb.max(axis=-1) - rgb.min(axis=-1) > 80


def box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """Centre x, centre y, width, height of the mask's bounding box, in pixels."""
    rows, cols = np.nonzero(mask)
    assert rows.size, "no silhouette"
    return ((cols.min() + cols.max() + 1) / 2, (rows.min() + rows.max() + 1) / 2,
            cols.max() + 1 - cols.min(), rows.max() + 1 - rows.min())


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    path = tmp_path_factory.mktemp("follow") / "walk.bvh"
    path.write_text(walk_bvh(20.0))
    return path


def gif_frames(src, tmp_path, *extra):
    out = tmp_path / "w.gif"
    r = run("preview", src, "-o", out, "--mode", "weights", "--fps", "5", "--size",
            f"{SIZE[0]}x{SIZE[1]}", *extra)
    assert r.exit_code == 0, r.output
    return iio.imread(out, index=None)[..., :3], r.stderr


def test_a_clip_that_travels_20_m_is_followed_by_default_and_said_so(walk, tmp_path):
    frames, stderr = gif_frames(walk, tmp_path)
    assert stderr.count(NOTE) == 1 and "--camera-motion fixed" in stderr
    first, last = box(silhouette(frames[0])), box(silhouette(frames[-1]))
    w, h = SIZE
    for cx, cy, _bw, bh in (first, last):
        assert abs(cx - w / 2) < 0.1 * w and abs(cy - h / 2) < 0.12 * h
        assert bh > 0.5 * h  # the figure fills the frame, not a speck
    assert abs(first[3] - last[3]) <= 0.1 * first[3]  # and keeps its size
    assert abs(first[2] - last[2]) <= 0.2 * first[2] + 2


def test_camera_motion_fixed_frames_the_whole_path_as_before(walk, tmp_path):
    follow, _ = gif_frames(walk, tmp_path, "--camera-motion", "follow", "-q")
    fixed, stderr = gif_frames(walk, tmp_path, "--camera-motion", "fixed")
    assert NOTE not in stderr
    first, last = box(silhouette(fixed[0])), box(silhouette(fixed[-1]))
    assert last[0] - first[0] > 0.4 * SIZE[0]  # it crosses the frame
    assert last[3] < 0.5 * box(silhouette(follow[-1]))[3]  # a small figure on a long floor


def test_quiet_hides_the_note_and_a_rig_in_place_keeps_the_fixed_camera(walk, tmp_path):
    _, stderr = gif_frames(walk, tmp_path, "-q")
    assert stderr == ""
    glb = tmp_path / "cyl.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    r = run("preview", glb, "-o", a, "--size", "64x48", "--time", "2")
    assert r.exit_code == 0 and NOTE not in r.stderr
    assert run("preview", glb, "-o", b, "--size", "64x48", "--time", "2",
               "--camera-motion", "fixed").exit_code == 0
    assert np.array_equal(iio.imread(a), iio.imread(b))


def test_bad_camera_motion_is_one_error_line(walk, tmp_path):
    r = run("preview", walk, "-o", tmp_path / "x.png", "--camera-motion", "orbit")
    assert r.exit_code == 2 and "--camera-motion" in r.stderr
    assert not (tmp_path / "x.png").exists()


# --------------------------------------------------------------------------------------
# The camera path itself, without the renderer
# --------------------------------------------------------------------------------------


def sliding_scene(n: int = 9, speed: float = 3.0, sway: float = 0.0) -> PreviewScene:
    """A unit box sliding along +x at ``speed`` m/s (swaying sideways by ``sway``)."""
    corners = np.array(np.meshgrid([0, 1], [0, 2], [0, 1])).reshape(3, -1).T.astype(float)
    times = np.linspace(0.0, 2.0, n)
    shift = np.column_stack([speed * times, np.zeros(n), sway * np.sin(2 * np.pi * 2 * times)])
    positions = corners[None] + shift[:, None]
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    return PreviewScene(faces=faces, positions=positions, times=times)


def test_follow_keeps_every_frame_inside_the_margin_at_one_distance():
    scene = sliding_scene()
    poses, yfov, _ = camera_path(scene, "three-quarter", SIZE, "follow")
    assert poses.shape == (scene.n_frames, 4, 4)
    # Same orientation, eyes moving exactly with a steady slide (the fit is linear in time).
    np.testing.assert_allclose(poses[:, :3, :3], np.broadcast_to(poses[0, :3, :3], (9, 3, 3)),
                               atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, 3] - poses[0, :3, 3],
                               np.column_stack([3.0 * scene.times, np.zeros((9, 2))]),
                               atol=1e-9)
    for k in range(scene.n_frames):
        uv = project(scene.positions[k], poses[k], yfov, SIZE)
        assert np.all(uv >= np.multiply(SIZE, MARGIN) - 1e-6)
        assert np.all(uv <= np.multiply(SIZE, 1 - MARGIN) + 1e-6)
    travel, size = travel_and_size(scene)
    assert travel == pytest.approx(6.0) and size == pytest.approx(math.sqrt(6.0))


def test_follow_smooths_a_sway_and_still_frames_it():
    scene = sliding_scene(n=41, sway=0.2)
    poses, yfov, _ = camera_path(scene, "front", SIZE, "follow")
    # The eye's wobble towards the box is a small part of the box's (0.4 m), away from the
    # clip's ends (where the window is one-sided) and less than it anywhere.
    middle = (scene.times >= 0.5) & (scene.times <= 1.5)
    assert np.ptp(poses[middle, 2, 3]) < 0.1 * 0.4
    assert np.ptp(poses[:, 2, 3]) < 0.4
    for k in range(scene.n_frames):
        uv = project(scene.positions[k], poses[k], yfov, SIZE)
        assert np.all(uv >= np.multiply(SIZE, MARGIN) - 1e-6)
        assert np.all(uv <= np.multiply(SIZE, 1 - MARGIN) + 1e-6)


def test_fixed_path_is_camera_for_on_every_frame():
    scene = sliding_scene()
    poses, _, _ = camera_path(scene, "side", SIZE, "fixed")
    pose, _, _ = camera_for(scene, "side", SIZE)
    np.testing.assert_array_equal(poses, np.broadcast_to(pose, poses.shape))
    a = render_frames(scene, size=(64, 48), frame_indices=[0, 8], stamp=False)
    b = render_frames(scene, size=(64, 48), frame_indices=[0, 8], stamp=False,
                      camera_motion="fixed")
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_deformers_side_by_side_share_one_following_camera(walk, tmp_path):
    out = tmp_path / "m.png"
    r = run("preview", walk, "-o", out, "--mode", "weights", "--method", "lbs,dqs", "--time",
            "1", "--size", f"{SIZE[0]}x{SIZE[1]}", "-q")
    assert r.exit_code == 0, r.output
    img = iio.imread(out)[..., :3]
    left, right = box(silhouette(img[:, :SIZE[0]])), box(silhouette(img[:, SIZE[0]:]))
    assert abs(left[0] - SIZE[0] / 2) < 0.1 * SIZE[0]  # followed, at the end of 20 m
    np.testing.assert_allclose(left, right, atol=2.0)
