"""A mesh without normals is drawn flat, as glTF asks of viewers (three.js and Babylon.js do): the
still of a welded mesh without normals is the still of the same triangles with every corner a
vertex of its own (whose smooth normals are the triangles'), built here by hand."""

from dataclasses import replace

import numpy as np
import pytest

from skin2gltf.generate import cylinder
from skin2gltf.playback import STILL
from skin2gltf.preview import drawn_vertices, flat_corners, render_preview


def test_flat_corners_copy_the_meshes_without_normals_per_corner():
    rig = cylinder(segments=8, rings=3)
    a = rig.meshes[0]
    b = replace(a, normals=None)
    src, faces = flat_corners([a, b])
    va, tb = a.positions.shape[0], b.faces.shape[0]
    # a keeps its vertices and faces; b's vertices follow, one per corner of each triangle
    assert np.array_equal(src[:va], np.arange(va))
    assert np.array_equal(faces[: a.faces.shape[0]], a.faces)
    assert np.array_equal(src[va:], va + b.faces.reshape(-1))
    assert np.array_equal(faces[a.faces.shape[0]:], va + np.arange(3 * tb).reshape(tb, 3))
    assert flat_corners([a, a]) is None
    # what the limits count: the vertices drawn, b's corners included
    assert drawn_vertices([a, b]) == va + 3 * tb == src.size


@pytest.fixture(scope="module")
def stills():
    rig = cylinder(segments=10, rings=4)
    m = rig.meshes[0]
    corners = m.faces.reshape(-1)
    unwelded = replace(m, positions=m.positions[corners], joints=m.joints[corners],
                       weights=m.weights[corners], uvs=None if m.uvs is None else m.uvs[corners],
                       normals=m.normals[corners], faces=np.arange(corners.size).reshape(-1, 3))

    def still(mesh):
        return render_preview(replace(rig, meshes=[mesh]), STILL, size=(96, 96), time=1.0)[0]

    return still(m), still(replace(m, normals=None)), still(unwelded)


def test_a_mesh_without_normals_is_drawn_flat(stills):
    smooth, without, by_hand = stills
    assert np.array_equal(without, by_hand)
    assert np.abs(smooth.astype(int) - by_hand.astype(int)).max() > 20  # the faceting shows
