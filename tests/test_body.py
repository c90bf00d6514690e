"""The generated capsule body follows the bones it was built around."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.bvh_samples import random_bvh, sample

from skin2gltf.body import capsule_body
from skin2gltf.geometry import is_closed, segment_distance, signed_volume
from skin2gltf.io.bvh import parse_bvh, read_bvh, skeleton_and_clip
from skin2gltf.rig import check_rig
from skin2gltf.skinning import bind_inverses, linear_blend, rest_world, world_matrices


def skeleton_case(case):
    if case == "generated":
        return skeleton_and_clip(parse_bvh(random_bvh(seed=21, joints=10), "g.bvh"))
    bvh = sample(case)
    return skeleton_and_clip(parse_bvh(bvh.read_text(), str(bvh)))


@pytest.mark.parametrize("case", ["generated", "mocapbank.bvh", "mixamo_freebvh.bvh"])
def test_rigid_body_stays_within_its_capsules_at_every_time(case):
    skeleton, clip = skeleton_case(case)
    body = capsule_body(rest_world(skeleton)[:, :3, 3], skeleton.parents, blend=0.0)
    times = np.unique(np.concatenate([c.times for c in clip.channels]))[::7]
    world = world_matrices(skeleton, clip, times)
    verts = linear_blend(body.positions, body.joints, body.weights,
                         world @ bind_inverses(skeleton))
    head = world[:, body.owners][..., :3, 3]  # (F, B, 3)
    tail = world[:, np.asarray(_tails(skeleton, body))][..., :3, 3]
    d = _distances(verts, head, tail, body.vertex_bone)
    assert np.all(d <= body.radii[body.vertex_bone] * (1 + 1e-9) + 1e-12)


def _tails(skeleton, body):
    """Tail joint of each bone, found from the bone's rest end point."""
    rest = rest_world(skeleton)[:, :3, 3]
    return [int(np.argmin(np.linalg.norm(rest - t, axis=1))) for t in body.tails]


def _distances(verts, head, tail, vb):
    ab = tail[:, vb] - head[:, vb]
    ll = np.sum(ab * ab, axis=-1)
    u = np.clip(np.sum((verts - head[:, vb]) * ab, axis=-1) / ll, 0.0, 1.0)
    return np.linalg.norm(verts - head[:, vb] - u[..., None] * ab, axis=-1)


def test_every_bone_has_a_closed_outward_capsule_and_end_sites_are_reached():
    bvh = sample("mocapbank.bvh")
    skeleton, _ = skeleton_and_clip(parse_bvh(bvh.read_text(), str(bvh)))
    rest = rest_world(skeleton)[:, :3, 3]
    body = capsule_body(rest, skeleton.parents)
    tails = set(_tails(skeleton, body))
    ends = [j for j, n in enumerate(skeleton.names) if n.endswith("_end")
            and np.linalg.norm(rest[j] - rest[skeleton.parents[j]]) > 0]
    assert ends and set(ends) <= tails
    per = body.positions.shape[0] // body.owners.size
    faces_per = body.faces.shape[0] // body.owners.size
    for b in range(body.owners.size):
        f = body.faces[b * faces_per:(b + 1) * faces_per] - b * per
        p = body.positions[b * per:(b + 1) * per]
        assert is_closed(p, f)
        assert signed_volume(p, f) > 0
        assert np.all(segment_distance(p, body.heads[b], body.tails[b]) <= body.radii[b] + 1e-12)


def test_smooth_weights_sum_to_one_and_meet_at_joints():
    bvh = sample("mixamo_freebvh.bvh")
    rig = read_bvh(bvh)
    assert check_rig(rig) == []
    body = capsule_body(rest_world(rig.skeleton)[:, :3, 3], rig.skeleton.parents)
    assert np.allclose(body.weights.sum(axis=1), 1.0)
    # Where two bones meet at a joint, the two capsules' nearest rings share their weights.
    sp = rig.skeleton.parents
    spine = rig.skeleton.names.index("mixamorig:Spine")
    above = np.flatnonzero((body.owners == sp[spine]) & np.isin(np.arange(body.owners.size),
                                                                 _bones_to(body, spine, rig)))
    below = np.flatnonzero(body.owners == spine)
    assert above.size == 1 and below.size >= 1

    def weight_of(bones, joint, at):
        v = np.isin(body.vertex_bone, bones)
        p = body.positions[v]
        near = np.linalg.norm(p - at, axis=1) < 0.2 * np.linalg.norm(p - at, axis=1).max()
        w = np.where(body.joints[v] == joint, body.weights[v], 0.0).sum(axis=1)
        return w[near]

    at = rest_world(rig.skeleton)[spine, :3, 3]
    assert np.all(weight_of(above, spine, at) > 0.2)
    assert np.all(weight_of(below, sp[spine], at) > 0.2)


def _bones_to(body, joint, rig):
    rest = rest_world(rig.skeleton)[:, :3, 3]
    return np.flatnonzero(np.linalg.norm(body.tails - rest[joint], axis=1) < 1e-9)
