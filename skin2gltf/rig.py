"""The rig model: skeleton, skin, meshes and animations as plain numpy arrays.

Every generator and reader produces a :class:`Rig`; every evaluator and writer consumes one.
Shapes are given in the docstrings; all arrays are float64 (indices int64) and quaternions
are ``x y z w``. Positions are in the rig's own space, which is glTF's Y-up space once a
reader or generator has finished (see :func:`reoriented`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from . import quat, transforms
from .errors import Skin2GltfError

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

PATH_WIDTH = {"translation": 3, "rotation": 4, "scale": 3}
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")


@dataclass
class Skeleton:
    """A tree of nodes (joints) with their rest local transforms.

    Attributes
    ----------
    names : list of N str
    parents : (N,) int64, -1 for a root; every parent index is smaller than its child's.
    translations : (N, 3) local translations (relative to the parent).
    rotations : (N, 4) local xyzw rotations.
    scales : (N, 3) local scales (ones for the course formats).
    """

    names: list[str]
    parents: I64
    translations: F64
    rotations: F64
    scales: F64 = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        n = self.parents.shape[0]
        self.translations = np.asarray(self.translations, dtype=np.float64).reshape(n, 3)
        self.rotations = np.asarray(self.rotations, dtype=np.float64).reshape(n, 4)
        if self.scales is None:
            self.scales = np.ones((n, 3))
        self.scales = np.asarray(self.scales, dtype=np.float64).reshape(n, 3)
        if len(self.names) != n:
            raise Skin2GltfError(f"skeleton: {len(self.names)} names for {n} joints")
        for j, p in enumerate(self.parents):
            if p >= j or p < -1:
                raise Skin2GltfError(f"skeleton: parent {p} of joint {j} is not defined before it")

    def __len__(self) -> int:
        return int(self.parents.shape[0])

    @property
    def roots(self) -> list[int]:
        """Indices of the nodes without a parent."""
        return [int(j) for j in np.flatnonzero(self.parents < 0)]

    def children(self, j: int) -> list[int]:
        """Indices of the direct children of node ``j``."""
        return [int(c) for c in np.flatnonzero(self.parents == j)]


@dataclass
class Skin:
    """Which skeleton nodes deform the meshes, and their inverse bind matrices.

    Attributes
    ----------
    joints : (J,) int64 skeleton node index of each skin joint; mesh ``joints`` index this list.
    inverse_binds : (J, 4, 4) ``joint_from_mesh`` at bind time, column-vector convention.
    name : str
    """

    joints: I64
    inverse_binds: F64
    name: str = "skin"

    def __post_init__(self) -> None:
        self.joints = np.asarray(self.joints, dtype=np.int64).reshape(-1)
        self.inverse_binds = np.asarray(self.inverse_binds, dtype=np.float64).reshape(-1, 4, 4)
        if self.inverse_binds.shape[0] != self.joints.shape[0]:
            raise Skin2GltfError(
                f"skin {self.name!r}: {self.inverse_binds.shape[0]} inverse bind matrices "
                f"for {self.joints.shape[0]} joints"
            )


@dataclass
class Mesh:
    """A triangle mesh bound to the skin.

    Attributes
    ----------
    name : str
    positions : (V, 3) rest positions.
    faces : (T, 3) int64 vertex indices, counter-clockwise seen from outside.
    joints : (V, K) int64 skin joint indices (into ``Skin.joints``); unused slots are 0.
    weights : (V, K) weights; each row sums to 1; unused slots are 0.
    normals : (V, 3) unit normals or None.
    uvs : (V, 2) texture coordinates (glTF convention, v down) or None.
    """

    name: str
    positions: F64
    faces: I64
    joints: I64
    weights: F64
    normals: F64 | None = None
    uvs: F64 | None = None

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        v = self.positions.shape[0]
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        self.joints = np.asarray(self.joints, dtype=np.int64).reshape(v, -1)
        self.weights = np.asarray(self.weights, dtype=np.float64).reshape(v, -1)
        if self.joints.shape != self.weights.shape:
            raise Skin2GltfError(f"mesh {self.name!r}: joints and weights differ in shape")
        if self.normals is not None:
            self.normals = np.asarray(self.normals, dtype=np.float64).reshape(v, 3)
        if self.uvs is not None:
            self.uvs = np.asarray(self.uvs, dtype=np.float64).reshape(v, 2)
        if self.faces.size and (self.faces.min() < 0 or self.faces.max() >= v):
            raise Skin2GltfError(f"mesh {self.name!r}: a face index is out of range")

    @property
    def max_influences(self) -> int:
        """The largest number of non-zero weights of any vertex."""
        if self.weights.size == 0:
            return 0
        return int(np.max(np.count_nonzero(self.weights > 0.0, axis=1)))


@dataclass
class Channel:
    """One animated property of one skeleton node, as a glTF sampler.

    Attributes
    ----------
    node : int skeleton node index.
    path : 'translation', 'rotation' or 'scale'.
    times : (K,) strictly increasing seconds.
    values : (K, C) for LINEAR and STEP, (K, 3, C) for CUBICSPLINE (in-tangent, value,
        out-tangent); C = 3, or 4 for xyzw rotations.
    interpolation : 'LINEAR', 'STEP' or 'CUBICSPLINE'.
    """

    node: int
    path: str
    times: F64
    values: F64
    interpolation: str = "LINEAR"

    def __post_init__(self) -> None:
        if self.path not in PATH_WIDTH:
            raise Skin2GltfError(f"channel path {self.path!r} is not supported")
        if self.interpolation not in INTERPOLATIONS:
            raise Skin2GltfError(f"interpolation {self.interpolation!r} is not supported")
        self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        c = PATH_WIDTH[self.path]
        shape = (-1, 3, c) if self.interpolation == "CUBICSPLINE" else (-1, c)
        self.values = np.asarray(self.values, dtype=np.float64).reshape(shape)
        if self.values.shape[0] != self.times.shape[0]:
            raise Skin2GltfError(
                f"channel {self.path} of node {self.node}: {self.times.shape[0]} times "
                f"for {self.values.shape[0]} values"
            )


@dataclass
class Animation:
    """A named clip: a list of channels."""

    name: str
    channels: list[Channel] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Seconds from 0 to the last key of any channel."""
        return max((float(c.times[-1]) for c in self.channels if c.times.size), default=0.0)

    @property
    def key_count(self) -> int:
        """The number of distinct key times over all channels."""
        if not self.channels:
            return 0
        return int(np.unique(np.concatenate([c.times for c in self.channels])).size)


@dataclass
class Rig:
    """A skinned, animated character: the one model of skin2gltf.

    ``notes`` collects what a reader repaired or noticed in its input (for ``inspect``).
    """

    name: str
    skeleton: Skeleton
    skin: Skin
    meshes: list[Mesh]
    animations: list[Animation] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.skeleton)
        if self.skin.joints.size and (self.skin.joints.min() < 0 or self.skin.joints.max() >= n):
            raise Skin2GltfError(f"skin {self.skin.name!r}: a joint is not a skeleton node")
        j = self.skin.joints.shape[0]
        for m in self.meshes:
            if m.joints.size and (m.joints.min() < 0 or m.joints.max() >= j):
                raise Skin2GltfError(f"mesh {m.name!r}: a joint index is out of range 0..{j - 1}")
        for a in self.animations:
            for c in a.channels:
                if not 0 <= c.node < n:
                    raise Skin2GltfError(f"animation {a.name!r}: node {c.node} does not exist")

    def animation(self, name: str | None) -> Animation | None:
        """The clip called ``name``, or the first clip for None (None when there is none)."""
        if name is None:
            return self.animations[0] if self.animations else None
        for a in self.animations:
            if a.name == name:
                return a
        known = ", ".join(repr(a.name) for a in self.animations) or "none"
        raise Skin2GltfError(f"--clip: no clip named {name!r} (clips: {known})")


def reoriented(rig: Rig, matrix: F64) -> Rig:
    """The rig with a rigid rotation ``matrix`` (4x4, no translation) applied to all of it.

    Meshes, root joints and root animation channels are rotated; inverse bind matrices become
    ``IBM @ matrix^-1`` so that every skinned vertex is the old one rotated. This is how a
    Z-up source is stood upright in Y-up glTF.
    """
    r = np.asarray(matrix, dtype=np.float64)
    qc = quat.quat_from_matrix(r[:3, :3])
    sk = rig.skeleton
    roots = sk.parents < 0
    t = sk.translations.copy()
    q = sk.rotations.copy()
    t[roots] = quat.rotate(qc, t[roots])
    q[roots] = quat.multiply(qc, q[roots])
    skeleton = replace(sk, translations=t, rotations=q)
    meshes = [
        replace(
            m,
            positions=transforms.transform_points(r, m.positions),
            normals=None if m.normals is None else transforms.transform_vectors(r, m.normals),
        )
        for m in rig.meshes
    ]
    skin = replace(rig.skin, inverse_binds=rig.skin.inverse_binds @ transforms.invert(r))
    animations = []
    for a in rig.animations:
        channels = []
        for c in a.channels:
            if sk.parents[c.node] < 0 and c.path == "translation":
                c = replace(c, values=quat.rotate(qc, c.values))
            elif sk.parents[c.node] < 0 and c.path == "rotation":
                c = replace(c, values=quat.multiply(qc, c.values))
            channels.append(c)
        animations.append(replace(a, channels=channels))
    return replace(rig, skeleton=skeleton, skin=skin, meshes=meshes, animations=animations)


def check_rig(rig: Rig, tolerance: float = 1e-5) -> list[str]:
    """Rules of glTF skinning that the rig breaks, one readable line each (empty if none).

    Checks weights (negative, not summing to 1, all zero), the same joint twice in one
    vertex, non-unit rotations in the skeleton and in rotation keys, and key times that are
    negative or not strictly increasing.
    """
    out: list[str] = []
    for m in rig.meshes:
        w = m.weights
        if np.any(w < 0.0):
            out.append(f"mesh {m.name!r}: {int(np.any(w < 0, axis=1).sum())} vertices have "
                       f"negative weights (lowest {w.min():.6g})")
        s = w.sum(axis=1)
        zero = s == 0.0
        if w.shape[1] == 0:
            out.append(f"mesh {m.name!r}: no skinning weights (convert computes bone-heat "
                       "weights)")
        elif np.any(zero):
            out.append(f"mesh {m.name!r}: {int(zero.sum())} vertices have no weight at all")
        off = np.abs(s - 1.0) > tolerance * max(w.shape[1], 1)
        off &= ~zero
        if np.any(off):
            worst = s[off][np.argmax(np.abs(s[off] - 1.0))]
            out.append(f"mesh {m.name!r}: {int(off.sum())} vertices have weights that do not "
                       f"sum to 1 (worst sum {worst:.6g})")
        used = np.where(w != 0.0, m.joints, -1 - np.arange(w.shape[1]))
        srt = np.sort(used, axis=1)
        dup = np.any((srt[:, 1:] == srt[:, :-1]) & (srt[:, 1:] >= 0), axis=1)
        if np.any(dup):
            out.append(f"mesh {m.name!r}: {int(dup.sum())} vertices list the same joint twice")
    n = np.linalg.norm(rig.skeleton.rotations, axis=1)
    bad = np.flatnonzero(np.abs(n - 1.0) > tolerance)
    for j in bad:
        out.append(f"joint {rig.skeleton.names[j]!r}: rotation is not unit length "
                   f"(|q| = {n[j]:.6g})")
    for a in rig.animations:
        for c in a.channels:
            who = f"animation {a.name!r}, {c.path} of {rig.skeleton.names[c.node]!r}"
            if c.times.size and c.times[0] < 0.0:
                out.append(f"{who}: negative key time {c.times[0]:.6g}")
            if np.any(np.diff(c.times) <= 0.0):
                out.append(f"{who}: key times are not strictly increasing")
            if c.path == "rotation":
                vals = c.values[:, 1] if c.interpolation == "CUBICSPLINE" else c.values
                qn = np.linalg.norm(vals, axis=-1)
                if np.any(np.abs(qn - 1.0) > tolerance):
                    out.append(f"{who}: rotation keys are not unit length "
                               f"(|q| from {qn.min():.6g} to {qn.max():.6g})")
    return out
