"""``convert --compress`` writes a clip's channels on shared key times where that saves bytes
(:func:`skin2gltf.quantized.shared_key_times`) and node rest transforms with fewer digits
(:func:`skin2gltf.io.gltf_compress.written_rest`): the clip plays as before (checked against
scipy's slerp and numpy's linear interpolation of the input keys, not our sampler), what is
measured is what is written, and the file is valid and decodes in three.js."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
from helpers.meshopt_files import decode_views, decode_views_three, load_file
from helpers.oracles import assert_valid
from helpers.rigs import star_rig
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf.deliver import compressed, write
from skin2gltf.io.gltf_compress import Encoding, decoded_keys, written_rest
from skin2gltf.quantized import Geometry, shared_key_times
from skin2gltf.rig import Animation, Channel


def _clip(seed: int = 0) -> Animation:
    """Two rotations and a translation on different key times (0..2 s), and one rotation with
    many keys of its own."""
    rng = np.random.default_rng(seed)
    a = np.array([0.0, 0.5, 1.0, 2.0])
    b = np.array([0.0, 0.7, 1.0, 1.5, 2.0])
    many = np.linspace(0.0, 2.0, 120)

    def rot(t):
        return Rotation.random(t.size, random_state=rng.integers(1 << 30)).as_quat()

    return Animation("mixed", [Channel(1, "rotation", a, rot(a)),
                               Channel(2, "rotation", b, rot(b)),
                               Channel(3, "translation", b, rng.normal(size=(b.size, 3))),
                               Channel(4, "rotation", many, rot(many))])


def _played(c: Channel, t: np.ndarray) -> np.ndarray:
    """The input channel at ``t`` by scipy's slerp (rotations) or numpy's lerp."""
    if c.path == "rotation":
        return Slerp(c.times, Rotation.from_quat(c.values))(t).as_matrix()
    return np.stack([np.interp(t, c.times, c.values[:, k]) for k in range(3)], axis=1)


def test_shared_times_play_as_the_input_and_merge_only_what_pays():
    rig = replace(star_rig(6, 2, vertices=50), animations=[_clip()])
    out = shared_key_times(rig).animations[0]
    times = {c.node: c.times.astype("<f4").tobytes() for c in out.channels}
    # The three sparse channels (4 and 5 keys) share one set of times; the dense one keeps its
    # own (putting 120 keys on three more channels costs more than an accessor).
    assert times[1] == times[2] == times[3] != times[4]
    assert out.channels[0].times.size == 6  # the union of a and b
    dense = np.linspace(0.0, 2.0, 997)
    for c_in, c_out in zip(rig.animations[0].channels, out.channels, strict=True):
        np.testing.assert_allclose(_played(c_out, dense), _played(c_in, dense), atol=1e-9)


def test_node_transforms_are_measured_as_written(tmp_path):
    rig = star_rig(5, 2, vertices=80, seed=3)
    sk = rig.skeleton
    t = sk.translations.copy()
    t[1] = [1.2345678912, 3e-12, -2.5]  # a tiny component beside large ones, long digits
    rig = replace(rig, skeleton=replace(sk, translations=t))
    delivery = compressed(rig)
    out = tmp_path / "nodes.gltf"
    write(delivery, out)
    nodes = json.loads(out.read_text())["nodes"]
    written = np.array([n.get("translation", [0.0, 0.0, 0.0]) for n in nodes[:len(sk)]])
    assert nodes[1]["translation"] == [1.234568, 0, -2.5]
    # What the check poses (decoded_keys) is what the file says, and close to the input.
    shown = decoded_keys(rig, Encoding(Geometry({}, 16)))
    np.testing.assert_array_equal(shown.skeleton.translations, written)
    np.testing.assert_array_equal(written_rest(rig).skeleton.translations, written)
    assert np.abs(written - t).max() < 1e-6


def test_a_file_with_shared_times_is_valid_and_decodes_alike_in_three(tmp_path):
    rig = replace(star_rig(6, 2, vertices=60, seed=4), animations=[_clip(1)])
    out = tmp_path / "shared.glb"
    write(compressed(rig), out)
    assert_valid(out)
    doc, buffers = load_file(out)
    plain = [v for v in doc["bufferViews"] if "extensions" not in v]
    assert not plain  # every view compressed (no image here)
    assert len({a["input"] for a in doc["animations"][0]["samplers"]}) == 2
    assert decode_views_three(doc, buffers) == decode_views(doc, buffers)


def test_times_another_clip_has_are_kept_for_it_shares_them():
    rng = np.random.default_rng(2)
    t, u = np.array([0.0, 0.4, 1.0, 2.0]), np.array([0.0, 0.6, 1.2, 1.6, 2.0])

    def rot(times):
        return Rotation.random(times.size, random_state=int(rng.integers(1 << 30))).as_quat()

    first = Animation("first", [Channel(1, "rotation", t, rot(t))])
    second = Animation("second", [Channel(1, "rotation", t, rot(t)),
                                  Channel(2, "rotation", u, rot(u))])
    alone = shared_key_times(replace(star_rig(4, 2, vertices=30), animations=[second]))
    both = shared_key_times(replace(star_rig(4, 2, vertices=30), animations=[first, second]))
    # Alone, the two sets of times are worth one; beside a clip that has t, t costs nothing.
    assert alone.animations[0].channels[0].times.size == 7  # the union
    np.testing.assert_array_equal(both.animations[1].channels[0].times, t)
    np.testing.assert_array_equal(both.animations[1].channels[1].times, u)
