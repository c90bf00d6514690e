"""The preview maps textures through KHR_texture_transform, as the extension defines it: a
quantized mesh (gltfpack's output, ``convert --compress``) keeps integer-range UVs that only the
transform puts onto the image. Expected values from the extension's own 3x3 matrix product
(translation x rotation x scale), written here."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.delivery import have_gltfpack, run_gltfpack
from helpers.paths import HAVE_SAMPLES, SAMPLES

from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.preview import surface_looks, transformed_uvs


def spec_matrix(offset, rotation, scale) -> np.ndarray:
    """KHR_texture_transform's README: matrix = translation * rotation * scale."""
    t = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1]], dtype=float)
    c, s = np.cos(rotation), np.sin(rotation)
    r = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    return t @ r @ np.diag([scale[0], scale[1], 1.0])


@pytest.mark.parametrize(("offset", "rotation", "scale"), [
    ((0.0, 0.0), 0.0, (1.0, 1.0)), ((0.5, -0.25), 0.0, (1.0, 1.0)),
    ((0.0, 0.0), 0.0, (2.0, 3.0)), ((0.0, 0.0), np.pi / 2, (1.0, 1.0)),
    ((0.1, 0.2), 0.7, (15.4, 0.5)),
])
def test_uvs_follow_the_extension_s_matrix(offset, rotation, scale):
    uv = np.random.default_rng(3).uniform(-1, 2, (50, 2))
    got = transformed_uvs(uv, {"offset": list(offset), "rotation": rotation,
                               "scale": list(scale)})
    want = (spec_matrix(offset, rotation, scale) @ np.column_stack([uv, np.ones(50)]).T).T
    np.testing.assert_allclose(got, want[:, :2], rtol=0, atol=1e-12)


def test_defaults_leave_uvs_as_they_are():
    uv = np.random.default_rng(4).uniform(0, 1, (10, 2))
    np.testing.assert_array_equal(transformed_uvs(uv, {}), uv)


@pytest.mark.skipif(not HAVE_SAMPLES, reason="needs the samples in ../shared")
@pytest.mark.skipif(not have_gltfpack(), reason="needs npm gltfpack in tests/js/node_modules")
def test_gltfpack_s_quantized_uvs_reach_the_image_as_the_input_s(tmp_path):
    """gltfpack's Fox: 12-bit UVs whose transform maps them back to the input's UV range."""
    path = tmp_path / "fox.glb"
    run_gltfpack(SAMPLES / "Fox.glb", path, "c")
    rig = read_gltf(path)
    ref = rig.scene.materials[0]["pbrMetallicRoughness"]["baseColorTexture"]
    ext = ref["extensions"]["KHR_texture_transform"]
    m = spec_matrix(ext["offset"], ext.get("rotation", 0.0), ext["scale"])
    uv = rig.meshes[0].uvs
    want = (m @ np.column_stack([uv, np.ones(len(uv))]).T).T[:, :2]
    np.testing.assert_allclose(surface_looks(rig)["uvs"], want, rtol=0, atol=1e-12)
    original = read_gltf(SAMPLES / "Fox.glb").meshes[0].uvs
    step = np.ptp(original, axis=0) / 4095
    np.testing.assert_allclose(want.min(axis=0), original.min(axis=0), atol=step.max())
    np.testing.assert_allclose(want.max(axis=0), original.max(axis=0), atol=step.max())
