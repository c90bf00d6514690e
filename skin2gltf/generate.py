"""Procedural rigs: the classic teaching cylinder.

Pure numpy. Rigs are built in their authored Z-up frame and returned in glTF's Y-up frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import quat, transforms
from .errors import Skin2GltfError
from .playback import clip_from_keys
from .rig import Mesh, Rig, Scene, Skeleton, Skin, reoriented
from .skinning import bind_inverses

WEIGHT_KINDS = ("linear", "rigid", "heat")
MAX_VERTICES = 20_000_000  # a bound against typos such as --segments 100000000
POSES = {"bend": (1.0, 0.0, 0.0), "twist": (0.0, 0.0, 1.0)}  # joint 1's axis, authored Z-up


def cylinder_mesh(
    radius: float, length: float, segments: int, rings: int, caps: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulated cylinder along +z from 0 to ``length``, Z-up.

    ``rings`` rings of ``segments`` points; two triangles per quad, the last point of a ring
    joined to its first; with ``caps`` a centre vertex and a fan closes each end (cap vertices
    are separate so that they get flat normals). Returns positions (V, 3), faces (T, 3) with
    outward, counter-clockwise winding, and unit normals (V, 3).
    """
    ang = 2.0 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang)], axis=1)
    z = np.linspace(0.0, length, rings)
    pos = np.column_stack([np.tile(ring, (rings, 1)), np.repeat(z, segments)])
    nrm = np.tile(np.column_stack([np.cos(ang), np.sin(ang), np.zeros(segments)]), (rings, 1))
    i = np.arange(segments)
    i1 = (i + 1) % segments
    a = (np.arange(rings - 1) * segments)[:, None]  # first point of each lower ring
    b = a + segments
    quads = np.stack([a + i, a + i1, b + i1, a + i, b + i1, b + i], axis=-1)  # (R-1, S, 6)
    faces = [quads.reshape(-1, 3)]
    positions, normals = [pos], [nrm]
    if caps:
        base = pos.shape[0]
        for zi, nz in ((0.0, -1.0), (length, 1.0)):
            rim = np.column_stack([ring, np.full(segments, zi)])
            centre = base + segments
            positions += [rim, [[0.0, 0.0, zi]]]
            normals += [np.tile([0.0, 0.0, nz], (segments + 1, 1))]
            fan = np.column_stack([np.full(segments, centre), base + i1, base + i])
            faces.append(fan if nz < 0 else fan[:, [0, 2, 1]])
            base = centre + 1
    return np.concatenate(positions), np.concatenate(faces), np.concatenate(normals)


def _parse_weights(kind: str, z: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    if kind == "rigid":
        j1 = z >= 0.5 * length
        return np.column_stack([j1.astype(np.int64), np.zeros_like(z, dtype=np.int64)]), (
            np.column_stack([np.ones_like(z), np.zeros_like(z)])
        )
    if kind in ("linear", "heat"):  # heat weights replace these once the rig is built
        w1 = np.clip(z / length, 0.0, 1.0)
        return np.tile([0, 1], (z.size, 1)), np.column_stack([1.0 - w1, w1])
    raise Skin2GltfError(f"{kind!r} is not one of {', '.join(WEIGHT_KINDS)}", option="weights")


def _check_shape(radius: float, length: float, segments: int, rings: int, pose: str,
                 angles_deg: Sequence[float]) -> None:
    """Refuse the :func:`cylinder` arguments it cannot build, each as an error of its option."""
    for option, value in (("radius", radius), ("length", length)):
        if not np.isfinite(value) or value <= 0:
            raise Skin2GltfError(f"{value} is not a positive number", option=option)
    if segments < 3:
        raise Skin2GltfError(f"{segments} is less than 3", option="segments")
    if rings < 2:
        raise Skin2GltfError(f"{rings} is less than 2", option="rings")
    if segments * rings > MAX_VERTICES:  # of two options: the text names both
        raise Skin2GltfError(f"--segments x --rings: {segments} x {rings} vertices is more "
                             f"than {MAX_VERTICES:,}")
    if pose not in POSES:
        raise Skin2GltfError(f"{pose!r} is not one of {', '.join(POSES)}", option="pose")
    if len(angles_deg) == 0:
        raise Skin2GltfError("give at least one angle", option="angles")


def cylinder(
    radius: float = 0.5,
    length: float = 4.0,
    segments: int = 24,
    rings: int = 17,
    caps: bool = True,
    weights: str = "linear",
    angles_deg: Sequence[float] = (0.0, 30.0, 60.0, 90.0),
    seconds_per_key: float = 1.0,
    playback: str = "pingpong",
    interpolation: str = "linear",
    pose: str = "bend",
) -> Rig:
    """The classic teaching rig: a cylinder bent by a 3-joint chain, in Y-up glTF space.

    Authored Z-up: joint 0 at the origin, joint 1 at (0, 0, L/2) local to joint 0, joint 2 at
    (0, 0, L/2) local to joint 1. The clip turns joint 1 through ``angles_deg``: about x for
    ``pose='bend'``, about the bone's own axis (z) for ``pose='twist'``.
    Weights ``rigid`` (z < L/2 to joint 0, else joint 1), ``linear`` (W0 = 1 - z/L,
    W1 = z/L) or ``heat`` (bone heat diffusion, :mod:`skin2gltf.heat`). The whole rig is
    then turned so that +z becomes +y.
    """
    _check_shape(radius, length, segments, rings, pose, angles_deg)
    pos, faces, nrm = cylinder_mesh(radius, length, segments, rings, caps)
    joints, w = _parse_weights(weights, pos[:, 2], length)
    half = 0.5 * length
    skeleton = Skeleton(
        names=["joint_0", "joint_1", "joint_2"],
        parents=[-1, 0, 1],
        translations=[[0.0, 0.0, 0.0], [0.0, 0.0, half], [0.0, 0.0, half]],
        rotations=np.tile(quat.IDENTITY, (3, 1)),
    )
    skin = Skin(np.arange(3), bind_inverses(skeleton), name="cylinder_skin")
    mesh = Mesh("cylinder", pos, faces, joints, w, normals=nrm)
    k = len(angles_deg)
    key_t = np.repeat(skeleton.translations[None], k, axis=0)
    key_q = np.repeat(skeleton.rotations[None], k, axis=0)
    key_q[:, 1] = quat.from_axis_angle(POSES[pose], np.radians(np.asarray(angles_deg)))
    clip = clip_from_keys(
        skeleton,
        key_t,
        key_q,
        name=pose,
        seconds_per_key=seconds_per_key,
        playback=playback,
        interpolation=interpolation,
    )
    rig = reoriented(Rig("cylinder", skeleton, skin, [mesh], [clip], scene=Scene(name="cylinder")),
                     transforms.y_up_from_z_up())
    if weights == "heat":
        from .heat import rig_heat_weights

        rig = rig_heat_weights(rig)
    return rig
