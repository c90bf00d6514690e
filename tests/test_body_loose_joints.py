"""A BVH body whose hips walk away from a root left at the origin does not stretch: joints
that the clip translates away from their parent are no bone's tail (body.loose_joints)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.bvh_samples import walk_bvh

from skin2gltf.body import capsule_body, loose_joints
from skin2gltf.cli import cli
from skin2gltf.rig import Animation, Channel, Skeleton
from skin2gltf.skinning import rest_world


def test_hips_travelling_away_from_a_still_root_do_not_stretch_the_body(tmp_path):
    """Every vertex, as three.js plays the converted file, stays within the figure's own
    size of the hips (as three.js's BVHLoader places them) at the last frame, 4 m away."""
    from helpers.bvh_oracle import bvh_world
    from helpers.oracles import replay

    src = tmp_path / "away.bvh"
    src.write_text(walk_bvh(4.0, root_stays=True))
    out = tmp_path / "away.glb"
    r = CliRunner().invoke(cli, ["convert", str(src), "-o", str(out), "--scale", "1"])
    assert r.exit_code == 0, r.output
    end = 1.0
    verts = np.concatenate([m["positions"][0] for m in replay(out, [end])["meshes"]])
    bones = bvh_world(src, [end])
    hips = bones["world"][0, bones["names"].index("Hips"), :3, 3]
    assert hips[0] == pytest.approx(4.0)
    assert np.linalg.norm(verts - hips, axis=1).max() < 1.3  # head top is 0.95 m above


def test_translation_channels_that_hold_the_offsets_keep_every_bone():
    """Files that give every joint six channels (positions = the offsets) keep their capsules;
    only the joint that moves away from its parent, or bobs by more than a quarter of its
    offset, is loose."""
    offsets = np.array([[0, 0, 0], [0, 0.95, 0], [0, 0.25, 0], [0, 0.45, 0], [0.1, 0, 0]])
    sk = Skeleton(["Root", "Hips", "Spine", "Head", "Leg"], [-1, 0, 1, 2, 1], offsets,
                  np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)))
    t = np.linspace(0.0, 1.0, 5)
    held = [Channel(j, "translation", t, np.tile(offsets[j], (5, 1))) for j in range(5)]
    bob = np.tile(offsets[3], (5, 1))
    bob[:, 1] += 0.01 * np.sin(np.pi * t)  # 1 cm on a 45 cm bone: a bone still
    walk = np.tile(offsets[1], (5, 1))
    walk[:, 0] += 4.0 * t
    clip = Animation("c", [*held[:1], Channel(1, "translation", t, walk), held[2],
                           Channel(3, "translation", t, bob), held[4]])
    assert loose_joints(sk, Animation("held", held)).tolist() == [False] * 5
    assert loose_joints(sk, clip).tolist() == [False, True, False, False, False]
    assert not loose_joints(sk, None).any()
    world = rest_world(sk)[:, :3, 3]
    whole = capsule_body(world, sk.parents)
    cut = capsule_body(world, sk.parents, loose=loose_joints(sk, clip))
    assert whole.heads.shape[0] == 4 and cut.heads.shape[0] == 3  # no Root-Hips capsule
    assert not np.isin(cut.joints[cut.weights > 0], [0]).any()  # no weight on the root
