"""A channel two of whose key times round to one float32 time (as a glTF file stores times)
is left on its own times by :func:`skin2gltf.quantized.shared_key_times`, and the rest of its
clip still shares theirs; before, putting it on a shared set raised a ValueError (a traceback
from ``convert --compress``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from helpers.rigs import star_rig
from scipy.spatial.transform import Rotation

from skin2gltf.quantized import shared_key_times
from skin2gltf.rig import Animation, Channel


def test_a_channel_with_keys_on_one_float32_time_keeps_its_own_times():
    near = np.array([0.0, 100.0, 100.000001, 101.0])  # the middle two: one float32 time
    assert np.unique(near.astype("<f4")).size == 3
    a = np.array([0.0, 50.0, 101.0])
    b = np.array([0.0, 60.0, 101.0])
    rng = np.random.default_rng(3)
    clip = Animation("close", [
        Channel(1, "rotation", near, Rotation.random(4, random_state=1).as_quat()),
        Channel(2, "translation", a, rng.normal(size=(3, 3))),
        Channel(3, "translation", b, rng.normal(size=(3, 3)))])
    rig = replace(star_rig(6, 2, vertices=50), animations=[clip])
    out = shared_key_times(rig).animations[0].channels
    np.testing.assert_array_equal(out[0].times, near)
    np.testing.assert_array_equal(out[0].values, clip.channels[0].values)
    # the two others share one set of times holding both of theirs (three keys saved a view)
    np.testing.assert_array_equal(out[1].times, np.union1d(a, b))
    np.testing.assert_array_equal(out[2].times, np.union1d(a, b))
