"""A following camera over a still's framing samples (``PreviewScene.framing``): the time the
still shows between two of them has no say in the camera's path, and the camera there lies on
the path between them, as a movie's frame or the page (which interpolates the path) sees it."""

from __future__ import annotations

import numpy as np
import pytest

from skin2gltf.render import PreviewScene, camera_path

SIZE = (160, 120)
GRID = np.linspace(0.0, 2.0, 16)  # 2/15 s apart: the turn at 1 s falls between two of them
SHOWN = 1.0


def walk_and_back(times: np.ndarray, framing: np.ndarray | None = None) -> PreviewScene:
    """A unit box that goes 3 m along +z and comes back, turning at 1 s (a ping-pong clip)."""
    corners = np.array(np.meshgrid([0, 1], [0, 2], [0, 1])).reshape(3, -1).T.astype(float)
    z = 3.0 * (1.0 - np.abs(times - 1.0))
    positions = corners[None] + np.column_stack([np.zeros((times.size, 2)), z])[:, None]
    return PreviewScene(faces=np.array([[0, 1, 2], [1, 3, 2]]), positions=positions,
                        times=times, framing=framing)


def eyes(scene: PreviewScene) -> np.ndarray:
    return camera_path(scene, "three-quarter", SIZE, "follow")[0][:, :3, 3]


def test_the_time_shown_lies_on_the_path_between_its_framing_samples():
    times = np.unique(np.append(GRID, SHOWN))
    k = int(np.searchsorted(times, SHOWN))
    path = eyes(walk_and_back(times, framing=np.arange(times.size) != k))
    a = (SHOWN - times[k - 1]) / (times[k + 1] - times[k - 1])
    np.testing.assert_allclose(path[k], (1 - a) * path[k - 1] + a * path[k + 1], atol=1e-9)
    # The framing samples' path is the one without the time shown, moved as one (the camera's
    # distance frames that time's pose too).
    alone = eyes(walk_and_back(GRID))
    moved = np.delete(path, k, axis=0) - alone
    np.testing.assert_allclose(moved, np.broadcast_to(moved[0], moved.shape), atol=1e-9)


def test_framing_must_name_one_frame_per_frame_and_keep_one():
    with pytest.raises(ValueError, match="framing must be"):
        walk_and_back(GRID, framing=np.ones(GRID.size - 1, dtype=bool))
    with pytest.raises(ValueError, match="framing must be"):
        walk_and_back(GRID, framing=np.zeros(GRID.size, dtype=bool))
