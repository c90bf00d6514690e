"""Retargeting a clip from one skeleton onto another with different rest poses and lengths.

Pure numpy, no I/O. Quaternions xyzw, float64. Both skeletons are taken in the same world axes
(glTF's: Y-up), facing the same way.

Each mapped target joint turns, in world axes, by what its source joint turns relative to its
own rest orientation: ``W_j(t) = D_s(t) W_j(rest)`` with ``D_s(t) = Q_s(t) Q_s(rest)^-1``,
``Q`` and ``W`` world rotations. Its local rotation is then ``W_parent(t)^-1 W_j(t)``, so rest
poses may differ (a T-pose onto an A-pose, bones along other axes). Unmapped joints keep their
rest local transform. The *hip* (the first target joint mapped to a source root) also gets the
source root's world position scaled by the ratio of hip heights (the hip's height above the
lowest joint at rest); the target's own bone lengths are kept everywhere else. Without a mapped
source root (only arms mapped, say) no joint is moved, only turned.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import quat, transforms
from .errors import Skin2GltfError
from .rig import Animation, Channel, Skeleton
from .skinning import forward_kinematics, forward_kinematics_rigid, rest_world, sample_local

F64 = NDArray[np.float64]


def normalized_name(name: str) -> str:
    """A joint name for matching: lower case, without a prefix such as ``mixamorig:`` or ``a|``."""
    for sep in (":", "|"):
        name = name.rsplit(sep, 1)[-1]
    return name.strip().lower()


def match_by_name(target_names: list[str], source_names: list[str]) -> dict[int, int]:
    """``{target joint: source joint}`` for names equal under :func:`normalized_name`.

    A normalised name that several source joints share matches the first of them.
    """
    source: dict[str, int] = {}
    for i, n in enumerate(source_names):
        source.setdefault(normalized_name(n), i)
    out = {}
    for j, n in enumerate(target_names):
        s = source.get(normalized_name(n))
        if s is not None:
            out[j] = s
    return out


#: Name matching that pairs fewer rig joints than this (and under half of them) is refused
#: unless a joint map is given.
MIN_PAIRED = 3
#: ... and so is one pairing under this fraction of the rig's joints that moves fewer than
#: :data:`MIN_GROUPS` of the body's groups (or any, on a rig whose body is not found).
MIN_FRACTION = 0.25
MIN_GROUPS = 3


@dataclass
class Coverage:
    """How much of the body a pairing of rig joints moves.

    Attributes
    ----------
    paired : rig joints paired with a motion joint.
    joints : the rig's joints (its skins' joints; every node of a bare skeleton).
    groups : the body groups found on the rig (:func:`skin2gltf.humanoid.body_groups`),
        restricted to ``joints``.
    still : the groups found of which no joint is paired, in :data:`GROUPS` order.
    """

    paired: list[int]
    joints: list[int]
    groups: dict[str, list[int]]
    still: list[str]

    @property
    def too_little(self) -> bool:
        """True when the pairing moves almost nothing: fewer than :data:`MIN_PAIRED` joints
        and under half of them, or under :data:`MIN_FRACTION` of them and fewer than
        :data:`MIN_GROUPS` groups of the body."""
        paired, total = len(self.paired), len(self.joints)
        moved = len(self.groups) - len(self.still)
        return (paired < MIN_PAIRED and 2 * paired < total) or (
            paired < MIN_FRACTION * total and moved < MIN_GROUPS)


def coverage(target: Skeleton, mapping: Mapping[int, int], joints: list[int]) -> Coverage:
    """Which of the body's groups (hips, spine, head, arms, legs) the pairing ``mapping``
    (``{rig joint: motion joint}``) leaves still, on the rig's ``joints``."""
    from .humanoid import GROUPS, body_groups

    rest = rest_world(target)[:, :3, 3]
    keep = set(joints)
    groups = {g: [j for j in js if j in keep] for g, js in
              body_groups(target.names, target.parents, rest).items()}
    groups = {g: js for g, js in groups.items() if js}
    still = [g for g in GROUPS if g in groups and not any(j in mapping for j in groups[g])]
    return Coverage(sorted(j for j in mapping if j in keep), list(joints), groups, still)


def _hip_height(world: F64, j: int) -> float:
    """Height (y) of joint ``j`` above the lowest joint, rest world positions (N, 3)."""
    return float(world[j, 1] - world[:, 1].min())


def retarget(
    target: Skeleton,
    source: Skeleton,
    clip: Animation,
    mapping: Mapping[int, int],
    times: F64,
    *,
    name: str | None = None,
) -> Animation:
    """The source clip moved onto the target skeleton.

    Parameters
    ----------
    target, source : the skeletons (same world axes).
    clip : a clip of ``source``.
    mapping : ``{target joint index: source joint index}``; at least one pair.
    times : (F,) key times of the result (usually the clip's own keys).
    name : the clip's name [default: the source clip's].

    Returns
    -------
    Animation
        LINEAR rotation channels for every mapped target joint, and a translation channel for
        the hip (if a source root is mapped); keys at ``times``.
    """
    if not mapping:
        raise Skin2GltfError("retargeting: no joint of the rig matches a joint of the motion")
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    s_tr, s_rot, _ = sample_local(source, clip, t)
    sq, sp = forward_kinematics_rigid(source.parents, s_rot, s_tr)  # (F, N, 4), (F, N, 3)
    sq0, sp0 = forward_kinematics_rigid(source.parents, source.rotations, source.translations)
    tq0, _ = forward_kinematics_rigid(target.parents, target.rotations, target.translations)
    t_world0 = transforms.transform_points(
        forward_kinematics(target.parents, transforms.matrix_from_trs(
            target.translations, target.rotations, target.scales)), np.zeros(3))
    hips = [j for j in sorted(mapping) if source.parents[mapping[j]] < 0]

    f, n = t.size, len(target)
    local_q = np.repeat(target.rotations[None], f, axis=0)
    world_q = np.empty((f, n, 4))
    for j, p in enumerate(target.parents):
        parent_q = world_q[:, p] if p >= 0 else np.tile(quat.IDENTITY, (f, 1))
        if j in mapping:
            s = mapping[j]
            delta = quat.multiply(sq[:, s], quat.conjugate(sq0[s]))
            want = quat.multiply(delta, tq0[j])
            local_q[:, j] = quat.multiply(quat.conjugate(parent_q), want)
        world_q[:, j] = quat.multiply(parent_q, local_q[:, j])
    local_q = quat.make_continuous(local_q, axis=0)

    channels = []
    if hips:
        hip = hips[0]
        h_t, h_s = _hip_height(t_world0, hip), _hip_height(sp0, mapping[hip])
        if h_t > 1e-9 and h_s > 1e-9:
            ratio = h_t / h_s
        else:  # the hip is the lowest joint: compare the skeletons' sizes instead
            ratio = float(np.ptp(t_world0, axis=0).max() / max(np.ptp(sp0, axis=0).max(), 1e-300))
        hip_world = ratio * sp[:, mapping[hip]]
        parent_world = np.tile(np.eye(4), (f, 1, 1))
        for a in _ancestors(target.parents, hip):
            parent_world = parent_world @ transforms.matrix_from_trs(
                target.translations[a], local_q[:, a], target.scales[a])
        hip_local = transforms.transform_points(transforms.invert(parent_world), hip_world)
        channels.append(Channel(hip, "translation", t, hip_local))
    channels += [Channel(j, "rotation", t, local_q[:, j]) for j in sorted(mapping)]
    return Animation(clip.name if name is None else name, channels)


def _ancestors(parents: NDArray[np.int64], j: int) -> list[int]:
    """Ancestors of ``j`` from its root down to its parent."""
    out = []
    p = int(parents[j])
    while p >= 0:
        out.append(p)
        p = int(parents[p])
    return out[::-1]
