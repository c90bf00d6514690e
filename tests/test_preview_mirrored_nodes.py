"""A mesh under a node that mirrors (a negative determinant) has clockwise front faces, as
glTF says and three.js draws it: the preview winds its triangles the other way, so that the
single-sided clay shows the quad's front, not nothing."""

from __future__ import annotations

import os

import numpy as np
import pytest
from helpers.gltf_build import FLOAT, USHORT, Gltf

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf.io.load import load_rig  # noqa: E402
from skin2gltf.preview import mirror_wound, render_preview  # noqa: E402

QUAD = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]


def _quad_file(tmp_path, scale: list[float], wound: list[int]):
    """A quad facing +z when ``wound`` is counter-clockwise, under a node scaled by
    ``scale``; no material (glTF's default: single-sided)."""
    g = Gltf()
    pos = g.accessor(QUAD, FLOAT, "VEC3", min=[0.0, 0.0, 0.0], max=[1.0, 1.0, 0.0])
    idx = g.accessor(wound, USHORT, "SCALAR")
    g.js["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]
    g.js["nodes"] = [{"mesh": 0, "scale": scale}]
    g.js["scenes"] = [{"nodes": [0]}]
    g.js["scene"] = 0
    return g.save(tmp_path / "quad.gltf")


def _clay_pixels(path) -> int:
    rig = load_rig(path)
    (image,) = render_preview(rig, "still", size=(96, 96), camera="front")
    rgb = image.astype(np.int16)
    return int(np.count_nonzero(rgb[..., 2] - rgb[..., 0] > 25))


@pytest.mark.parametrize("scale", [[1.0, 1.0, 1.0], [-1.0, 1.0, 1.0], [1.0, 1.0, -1.0]])
def test_the_front_of_a_quad_is_drawn_whether_or_not_its_node_mirrors(tmp_path, scale):
    """Counter-clockwise corners under a plain node, or under a mirror in x (still facing
    +z, now clockwise seen from there): the front camera sees the front either way. A mirror
    in z turns the front away: nothing of the quad is drawn then."""
    front = [0, 1, 2, 0, 2, 3]
    shown = _clay_pixels(_quad_file(tmp_path, scale, front))
    if scale[2] < 0:
        assert shown == 0
    else:
        assert shown > 0.1 * 96 * 96


def test_mirror_wound_reverses_only_the_meshes_of_mirroring_nodes(tmp_path):
    rig = load_rig(_quad_file(tmp_path, [-1.0, 1.0, 1.0], [0, 1, 2, 0, 2, 3]))
    world = np.tile(np.eye(4), (1, 1, 1))
    (same,) = mirror_wound(rig.meshes, world)
    assert np.array_equal(same.faces, rig.meshes[0].faces)
    world[0, 0, 0] = -2.0
    (turned,) = mirror_wound(rig.meshes, world)
    assert np.array_equal(turned.faces, rig.meshes[0].faces[:, ::-1])
