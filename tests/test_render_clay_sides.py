"""The clay of a rig without materials is single-sided, as glTF's default material is (a
viewer culls its back faces): a quad seen from behind is not drawn, seen from the front it is;
a material that says ``doubleSided`` is drawn from both sides."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf.render import PreviewScene, SurfaceLook, render_frames  # noqa: E402

#: A unit quad in the plane z = 0, counter-clockwise seen from +z (its front).
QUAD = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 1.0, 0.0], [-0.5, 1.0, 0.0]])
FRONT = np.array([[0, 1, 2], [0, 2, 3]])


def _bluish(image: np.ndarray) -> int:
    """Pixels of the clay's hue (blue over red by a margin); the floor and background are
    grey."""
    rgb = image.astype(np.int16)
    return int(np.count_nonzero(rgb[..., 2] - rgb[..., 0] > 25))


def _scene(faces: np.ndarray, looks: list[SurfaceLook] | None = None) -> PreviewScene:
    extra = {} if looks is None else {"looks": looks, "uvs": np.zeros((4, 2)),
                                      "vertex_colors": np.ones((4, 4))}
    return PreviewScene(faces=faces, positions=QUAD[None], times=[0.0], **extra)


def _shown(faces: np.ndarray, looks: list[SurfaceLook] | None = None) -> int:
    (image,) = render_frames(_scene(faces, looks), mode="shaded", size=(96, 96), camera="front",
                             stamp=False)
    return _bluish(image)


def test_clay_is_drawn_from_the_front_and_not_from_behind():
    front = _shown(FRONT)
    assert front > 0.1 * 96 * 96
    assert _shown(FRONT[:, ::-1]) == 0


@pytest.mark.parametrize("double_sided", [False, True])
def test_a_material_says_whether_its_back_is_drawn(double_sided):
    look = [SurfaceLook(start=0, stop=2, base_color=(0.2, 0.3, 1.0, 1.0),
                        double_sided=double_sided)]
    assert _shown(FRONT, look) > 0.1 * 96 * 96
    back = _shown(FRONT[:, ::-1], look)
    assert (back > 0.1 * 96 * 96) if double_sided else back == 0
