"""The bundled monster: a procedurally modelled, skinned quadruped with a walk cycle.

Pure numpy, no I/O, no randomness. Authored Z-up like the course's own data: metres, standing
on ``z = 0``, facing -y (its left is +x), about 2.9 m from snout to tail tip. (It is modelled in
glTF's axes, Y-up facing +z, and relabelled exactly: ``(x, y, z) -> (x, -z, y)``.)
:func:`monster_parts` returns the Z-up pieces (what ``skin2gltf monster`` writes);
:func:`monster` the rig stood upright in Y-up glTF space, facing +z.

* Skeleton: ``root`` on the ground, ``hips``, a spine to the ``chest``, two neck joints, the
  ``head`` with a ``jaw``, six tail joints and four legs of four joints each (upper, lower,
  foot, toe): 31 joints, all with identity rest rotations.
* Mesh: a union of closed, swept tubes (body, tail, legs, paws, head, jaw) and smaller closed
  pieces (eyes, brows, nostrils, horns, teeth, claws, back spikes), each counter-clockwise
  seen from outside, with cylindrical UVs in [0, 1] and smooth unit normals.
* Weights: inverse-distance to the bone segments of the piece's own part and its
  neighbours, at most six per vertex, heaviest first; small pieces are rigidly attached.
* Walk: ``KEYS`` samples of periodic functions over one gait cycle (a walking trot, diagonal
  legs in phase), feet placed on the ground by two-bone IK, so that the ``loop`` playback
  (last key blending into the first) has no pop. Walking in place by default; root motion
  of :data:`WALK_DISTANCE` per cycle moves it forward without foot sliding.

Identical output on every machine: transcendental functions (``sin``, ``exp`` ...) may differ
in their last bit between platforms and SIMD code paths, so every float the module returns
is snapped to a binary grid (positions, uvs, normals and keys to 2^-20, weights to 2^-16
with each row summing to exactly 1). The snapped values are also exact in float32.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from . import quat, transforms
from .dtypes import F64, I64
from .geometry import segment_distances, vertex_normals
from .playback import clip_from_keys
from .rig import Mesh, Rig, Scene, Skeleton, Skin, reoriented
from .skinning import bind_inverses, forward_kinematics_rigid, limit_influences

KEYS = 12
"""Key poses in one walk cycle."""
STRIDE = 0.40
"""Metres a planted foot travels backwards relative to the body during its stance."""
DUTY = 0.6
"""Fraction of the cycle each foot is on the ground."""
WALK_DISTANCE = STRIDE / DUTY
"""Root motion (along +z) per cycle at which the planted feet do not slide."""
LIFT = 0.16
"""Height a foot is lifted at mid-swing, metres."""
INFLUENCES = 6

_POS_STEP = 2.0**-20
_WEIGHT_STEP = 2.0**-16
_MIN_WEIGHT = 1e-3
_ANKLE_HEIGHT = 0.12
_LEG_BONE = 0.36
# The head and everything on it is modelled at natural size and then enlarged about the head
# joint, which reads better at a glance.
_HEAD_PIVOT = np.array([0.0, 1.13, 0.86])
_HEAD_SCALE = 1.2
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])

LEGS = ("front_left", "front_right", "hind_left", "hind_right")
# Gait phase of each leg: a trot, the diagonal pairs in phase.
_LEG_PHASE = {"front_left": 0.0, "hind_right": 0.0, "front_right": 0.5, "hind_left": 0.5}


def _snap(a: F64, step: float = _POS_STEP) -> F64:
    """``a`` rounded to multiples of a power of two (exact, platform independent)."""
    return np.round(np.asarray(a, dtype=np.float64) / step) * step


def _enlarge_head(p: F64) -> F64:
    return _HEAD_PIVOT + _HEAD_SCALE * (np.asarray(p, dtype=np.float64) - _HEAD_PIVOT)


def _unit(v: F64) -> F64:
    """Unit vectors along the last axis with plain IEEE arithmetic (no reductions)."""
    n = np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])
    return v / np.where(n == 0.0, 1.0, n)[..., None]


# --------------------------------------------------------------------------- skeleton


def _layout() -> tuple[list[str], list[int], F64, dict[str, F64]]:
    """Joint names, parent indices, rest world positions (N, 3) and bone tips by name.

    A joint's bone is the segment from it to its tip (its main child, or an end point).
    """
    names: list[str] = []
    parents: list[int] = []
    world: list[F64] = []
    tips: dict[str, F64] = {}

    def add(name: str, parent: str | None, pos: Sequence[float]) -> None:
        names.append(name)
        parents.append(-1 if parent is None else names.index(parent))
        world.append(_snap(np.asarray(pos, dtype=np.float64)))

    add("root", None, (0.0, 0.0, 0.0))
    spine = [
        ("hips", (0.0, 0.84, -0.40)),
        ("spine_1", (0.0, 0.86, -0.14)),
        ("spine_2", (0.0, 0.90, 0.12)),
        ("chest", (0.0, 0.94, 0.36)),
        ("neck_1", (0.0, 1.00, 0.56)),
        ("neck_2", (0.0, 1.07, 0.72)),
        ("head", (0.0, 1.13, 0.86)),
    ]
    parent = "root"
    for name, pos in spine:
        add(name, parent, pos)
        parent = name
    for (name, _), (_, nxt) in zip(spine[:-1], spine[1:], strict=True):
        tips[name] = _snap(np.asarray(nxt))
    tips["head"] = _snap(_enlarge_head(np.array([0.0, 1.11, 1.30])))
    add("jaw", "head", _enlarge_head(np.array([0.0, 1.06, 0.88])))
    tips["jaw"] = _snap(_enlarge_head(np.array([0.0, 1.00, 1.27])))
    tail = [(0.84, -0.60), (0.82, -0.77), (0.79, -0.93), (0.75, -1.08), (0.70, -1.22),
            (0.65, -1.35), (0.60, -1.47)]
    parent = "hips"
    for i, (y, z) in enumerate(tail[:-1]):
        add(f"tail_{i + 1}", parent, (0.0, y, z))
        tips[f"tail_{i + 1}"] = _snap(np.array([0.0, tail[i + 1][0], tail[i + 1][1]]))
        parent = f"tail_{i + 1}"
    for leg in LEGS:
        front = leg.startswith("front")
        hip, knee, ankle, toe, tip = _leg_points(leg)
        add(f"leg_{leg}_upper", "chest" if front else "hips", hip)
        add(f"leg_{leg}_lower", f"leg_{leg}_upper", knee)
        add(f"leg_{leg}_foot", f"leg_{leg}_lower", ankle)
        add(f"leg_{leg}_toe", f"leg_{leg}_foot", toe)
        tips[f"leg_{leg}_upper"] = world[-3]
        tips[f"leg_{leg}_lower"] = world[-2]
        tips[f"leg_{leg}_foot"] = world[-1]
        tips[f"leg_{leg}_toe"] = _snap(tip)
    return names, parents, np.array(world), tips


def _leg_points(leg: str) -> tuple[F64, F64, F64, F64, F64]:
    """Rest world positions of one leg's hip, knee, ankle and toe joints and its toe's tip."""
    front = leg.startswith("front")
    sx = 1.0 if leg.endswith("left") else -1.0
    z = 0.36 if front else -0.40
    hip = np.array([0.22 * sx, 0.74, z])
    ankle = np.array([0.27 * sx, _ANKLE_HEIGHT, z + 0.02])
    # Two bones of equal length; elbows bend backwards, knees forwards.
    d = ankle[1:] - hip[1:]
    half = 0.5 * np.sqrt(d @ d)
    back = np.array([-d[1], d[0]]) / (2.0 * half)
    off = np.sqrt(_LEG_BONE**2 - half**2) * (1.0 if front else -1.0)
    knee_yz = 0.5 * (hip[1:] + ankle[1:]) + off * back
    knee = np.array([0.5 * (hip[0] + ankle[0]), knee_yz[0], knee_yz[1]])
    toe = ankle + np.array([0.0, -0.06, 0.15])
    tip = toe + np.array([0.0, -0.015, 0.09])
    return hip, knee, ankle, toe, tip


def _skeleton() -> tuple[Skeleton, F64, dict[str, F64]]:
    names, parents, world, tips = _layout()
    p = np.array(parents)
    local = world - np.where(p[:, None] >= 0, world[np.maximum(p, 0)], 0.0)
    rot = np.tile(quat.IDENTITY, (len(names), 1))
    return Skeleton(names, p, local, rot), world, tips


# --------------------------------------------------------------------------- tubes


def _spline(nodes: F64, per_segment: int = 24) -> F64:
    """Centripetal Catmull-Rom curve through ``nodes`` (n, D); knots from the first 3 columns.

    The ends are extended by reflection, so two nodes give a straight segment. Returns the
    dense samples (m, D), both end nodes included.
    """
    p = np.asarray(nodes, dtype=np.float64)
    ext = np.vstack([2.0 * p[0] - p[1], p, 2.0 * p[-1] - p[-2]])
    out = []
    for i in range(p.shape[0] - 1):
        p0, p1, p2, p3 = ext[i : i + 4]
        t0 = 0.0
        t1 = t0 + np.sqrt(np.sqrt(np.sum((p1[:3] - p0[:3]) ** 2)))
        t2 = t1 + np.sqrt(np.sqrt(np.sum((p2[:3] - p1[:3]) ** 2)))
        t3 = t2 + np.sqrt(np.sqrt(np.sum((p3[:3] - p2[:3]) ** 2)))
        t = np.linspace(t1, t2, per_segment, endpoint=False)[:, None]
        a1 = ((t1 - t) * p0 + (t - t0) * p1) / (t1 - t0)
        a2 = ((t2 - t) * p1 + (t - t1) * p2) / (t2 - t1)
        a3 = ((t3 - t) * p2 + (t - t2) * p3) / (t3 - t2)
        b1 = ((t2 - t) * a1 + (t - t0) * a2) / (t2 - t0)
        b2 = ((t3 - t) * a2 + (t - t1) * a3) / (t3 - t1)
        out.append(((t2 - t) * b1 + (t - t1) * b2) / (t2 - t1))
    out.append(p[-1:])
    return np.vstack(out)


def _rows(length: float, c0: float, c1: float, middle: int, cap: int) -> tuple[F64, F64]:
    """Arc-length positions of the rings and their radius factors, with rounded end caps.

    Each cap is a quarter ellipse of length ``c0`` (start) or ``c1`` (end) along the curve,
    sampled evenly in angle; ``middle`` rings lie evenly between them.
    """
    if c0 + c1 > length:
        c0, c1 = c0 * length / (c0 + c1), c1 * length / (c0 + c1)
    theta = 0.5 * np.pi * np.arange(1, cap + 1) / cap
    s_start, f_start = c0 * (1.0 - np.cos(theta)), np.sin(theta)
    s_end, f_end = length - c1 * (1.0 - np.cos(theta[::-1])), np.sin(theta[::-1])
    if length - c0 - c1 <= 1e-9:  # a sphere or ellipsoid: the two caps share their equator
        return np.concatenate([s_start, s_end[1:]]), np.concatenate([f_start, f_end[1:]])
    s_mid = np.linspace(c0, length - c1, middle + 2)[1:-1]
    return (
        np.concatenate([s_start, s_mid, s_end]),
        np.concatenate([f_start, np.ones(middle), f_end]),
    )


def _tube(
    nodes: Sequence[Sequence[float]],
    segments: int,
    middle: int,
    cap: int = 5,
    ref: F64 = _X,
    cap_scale: tuple[float, float] = (1.0, 1.0),
) -> tuple[F64, I64, F64, F64]:
    """A closed generalised cylinder swept through ``nodes`` of ``(x, y, z, r_side, r_up)``.

    The cross-section is an ellipse with radius ``r_side`` along the transported ``ref``
    direction ``B`` and ``r_up`` along ``N = T x B``; both ends are closed by rounded caps
    meeting at a pole on the first and last node. The ring seam and the poles are split for
    the UVs (u around, v along, both in [0, 1]); normals are computed on the welded surface
    so the splits do not show.

    Returns positions (V, 3), faces (T, 3) counter-clockwise seen from outside, unit normals
    (V, 3) and uvs (V, 2).
    """
    dense = _spline(np.asarray(nodes, dtype=np.float64))
    step = np.sqrt(np.sum(np.diff(dense[:, :3], axis=0) ** 2, axis=1))
    s_dense = np.concatenate([[0.0], np.cumsum(step)])
    length = float(s_dense[-1])
    caps = [cap_scale[0] * dense[0, 3:5].mean(), cap_scale[1] * dense[-1, 3:5].mean()]
    s, factor = _rows(length, caps[0], caps[1], middle, cap)
    centre = np.column_stack([np.interp(s, s_dense, dense[:, k]) for k in range(5)])
    grad = np.gradient(dense[:, :3], s_dense, axis=0)
    tangent = _unit(np.column_stack([np.interp(s, s_dense, grad[:, k]) for k in range(3)]))
    rows = s.shape[0]
    side = _sweep_frames(centre[:, :3], tangent, ref)
    up = np.cross(tangent, side)
    ang = 2.0 * np.pi * np.arange(segments) / segments
    cos, sin = np.cos(ang)[None, :, None], np.sin(ang)[None, :, None]
    ring = (
        centre[:, None, :3]
        + (factor * centre[:, 3])[:, None, None] * cos * side[:, None, :]
        + (factor * centre[:, 4])[:, None, None] * sin * up[:, None, :]
    )
    welded = _snap(np.concatenate([ring.reshape(-1, 3), dense[[0, -1], :3]]))
    welded_normals = _snap(vertex_normals(welded, _welded_faces(rows, segments)))
    src, faces, uvs = _split_seams(rows, segments, s / length)
    return welded[src], faces, _unit(welded_normals[src]), uvs


def _sweep_frames(centre: F64, tangent: F64, ref: F64) -> F64:
    """Unit side vectors (rows, 3) of the rings at ``centre`` (rows, 3) with unit ``tangent``
    (rows, 3): rotation-minimising frames by double reflection (Wang et al. 2008), starting
    from ``ref`` made normal to the first tangent."""
    rows = centre.shape[0]
    side = np.empty((rows, 3))
    b = ref - (ref @ tangent[0]) * tangent[0]
    side[0] = b / np.sqrt(b @ b)
    for i in range(rows - 1):
        v1 = centre[i + 1] - centre[i]
        c1 = v1 @ v1
        r_l = side[i] - (2.0 / c1) * (v1 @ side[i]) * v1
        t_l = tangent[i] - (2.0 / c1) * (v1 @ tangent[i]) * v1
        v2 = tangent[i + 1] - t_l
        c2 = v2 @ v2
        r_n = r_l if c2 < 1e-30 else r_l - (2.0 / c2) * (v2 @ r_l) * v2
        side[i + 1] = _unit(r_n - (r_n @ tangent[i + 1]) * tangent[i + 1])
    return side


def _welded_faces(rows: int, segments: int) -> I64:
    """Triangles of the welded tube: ``rows`` rings of ``segments`` vertices, then the two
    poles (vertices ``rows * segments`` and the one after)."""
    pole0, pole1 = rows * segments, rows * segments + 1
    j = np.arange(segments)
    j1 = (j + 1) % segments
    wf = [np.column_stack([np.full(segments, pole0), j1, j])]
    for i in range(rows - 1):
        a, c = i * segments, (i + 1) * segments
        wf += [np.column_stack([a + j, a + j1, c + j1]), np.column_stack([a + j, c + j1, c + j])]
    last = (rows - 1) * segments
    wf.append(np.column_stack([last + j, last + j1, np.full(segments, pole1)]))
    return np.concatenate(wf)


def _split_seams(rows: int, segments: int, v_rows: F64) -> tuple[I64, I64, F64]:
    """The tube with its seam and poles split for the UVs: rings of ``segments + 1`` vertices
    (the seam repeated), one pole copy per segment. Returns each split vertex's welded vertex
    (see :func:`_welded_faces`), the split triangles and the snapped uvs; ``v_rows`` (rows,)
    is each ring's v."""
    pole0, pole1 = rows * segments, rows * segments + 1
    j = np.arange(segments)
    cols = segments + 1
    jj = np.arange(cols)
    ring_src = (np.arange(rows)[:, None] * segments + (jj % segments)[None, :]).reshape(-1)
    src = np.concatenate([ring_src, np.full(segments, pole0), np.full(segments, pole1)])
    v_ring = np.repeat(v_rows, cols)
    u_ring = np.tile(jj / segments, rows)
    u_pole = (j + 0.5) / segments
    uvs = np.column_stack(
        [
            np.concatenate([u_ring, u_pole, u_pole]),
            np.concatenate([v_ring, np.zeros(segments), np.ones(segments)]),
        ]
    )
    p0, p1 = rows * cols, rows * cols + segments
    faces = [np.column_stack([p0 + j, j + 1, j])]
    for i in range(rows - 1):
        a, c = i * cols, (i + 1) * cols
        faces += [np.column_stack([a + j, a + j + 1, c + j + 1]),
                  np.column_stack([a + j, c + j + 1, c + j])]
    last = (rows - 1) * cols
    faces.append(np.column_stack([last + j, last + j + 1, p1 + j]))
    return src, np.concatenate(faces), _snap(uvs)


# --------------------------------------------------------------------------- weights


def _weights(
    points: F64, bones: Sequence[tuple[int, float]], seg: tuple[F64, F64]
) -> tuple[I64, F64]:
    """Smooth weights (V, 6) of ``points`` for candidate ``bones`` of (joint, strength).

    Raw weight ``strength / (d^2 + eps^2)^3`` with ``d`` the distance to the bone segment,
    so a point near a joint blends the bones meeting there. The six heaviest are kept,
    weights below 1e-3 dropped, and the rest snapped to multiples of 2^-16 that sum to
    exactly 1 (the heaviest absorbs the rounding), heaviest first, unused slots joint 0.
    """
    idx = np.array([j for j, _ in bones], dtype=np.int64)
    strength = np.array([s for _, s in bones])
    d = segment_distances(points, seg[0][idx], seg[1][idx])
    raw = strength[None] / (d * d + 0.02**2) ** 3
    w = raw / raw.sum(axis=1, keepdims=True)
    j, w = limit_influences(np.broadcast_to(idx, w.shape), w, INFLUENCES)
    w = np.where(w < _MIN_WEIGHT, 0.0, w)
    w = w / w.sum(axis=1, keepdims=True)
    w = _snap(w, _WEIGHT_STEP)
    w[:, 0] = 1.0 - w[:, 1:].sum(axis=1)
    order = np.argsort(-w, axis=1, kind="stable")
    w = np.take_along_axis(w, order, axis=1)
    j = np.take_along_axis(j, order, axis=1)
    return np.where(w > 0.0, j, 0), w


# --------------------------------------------------------------------------- the model


class _Builder:
    """Collects the mesh pieces and their weights."""

    def __init__(self, names: list[str], world: F64, tips: dict[str, F64]) -> None:
        self.names = names
        self.seg = (world, np.array([tips.get(n, world[i]) for i, n in enumerate(names)]))
        self.pieces: list[tuple[str, F64, I64, F64, F64, I64, F64]] = []

    def bones(self, spec: dict[str, float]) -> list[tuple[int, float]]:
        return [(self.names.index(n), s) for n, s in spec.items()]

    def add(
        self,
        name: str,
        tube: tuple[F64, I64, F64, F64],
        bones: dict[str, float],
        attach: Sequence[float] | None = None,
        on_head: bool = False,
    ) -> F64:
        """Add a piece; with ``attach`` every vertex takes the weights of that one point.

        A piece ``on_head`` is enlarged about the head joint (normals and uvs unchanged).
        """
        pos, faces, nrm, uv = tube
        if on_head:
            pos = _snap(_enlarge_head(pos))
        cand = self.bones(bones)
        if attach is None:
            j, w = _weights(pos, cand, self.seg)
        else:
            j, w = _weights(np.asarray(attach, dtype=np.float64)[None], cand, self.seg)
            j, w = np.repeat(j, pos.shape[0], axis=0), np.repeat(w, pos.shape[0], axis=0)
        self.pieces.append((name, pos, faces, nrm, uv, j, w))
        return pos

    def mesh(self) -> Mesh:
        offsets = np.cumsum([0] + [p[1].shape[0] for p in self.pieces])
        return Mesh(
            "monster",
            np.concatenate([p[1] for p in self.pieces]),
            np.concatenate([p[2] + o for p, o in zip(self.pieces, offsets, strict=False)]),
            np.concatenate([p[5] for p in self.pieces]),
            np.concatenate([p[6] for p in self.pieces]),
            normals=np.concatenate([p[3] for p in self.pieces]),
            uvs=np.concatenate([p[4] for p in self.pieces]),
        )


def _mirror(x: float, nodes: Sequence[Sequence[float]]) -> list[list[float]]:
    """Nodes with their x multiplied by ``x`` (1 or -1)."""
    return [[x * n[0], *n[1:]] for n in nodes]


def _top(pos: F64, z: float) -> float:
    """Height of a piece's upper midline at ``z``."""
    near = (np.abs(pos[:, 0]) < 0.04) & (np.abs(pos[:, 2] - z) < 0.04)
    return float(pos[near, 1].max())


def _model(names: list[str], world: F64, tips: dict[str, F64]) -> Mesh:
    """The monster's mesh: the pieces in order (trunk, spikes, head, legs) with their weights."""
    b = _Builder(names, world, tips)
    body, tail = _trunk(b)
    _spikes(b, body, tail)
    _head(b)
    ji = {n: i for i, n in enumerate(names)}
    for leg in LEGS:
        _leg(b, leg, *(world[ji[f"leg_{leg}_{p}"]] for p in ("upper", "lower", "foot", "toe")))
    return b.mesh()


def _trunk(b: _Builder) -> tuple[F64, F64]:
    """The body (hips to head) and the tail; returns their positions."""
    legs_upper = {f"leg_{leg}_upper": 0.3 for leg in LEGS}
    body = b.add(
        "body",
        _tube(
            [[0, 0.86, -0.70, 0.20, 0.22], [0, 0.86, -0.46, 0.27, 0.29],
             [0, 0.87, -0.16, 0.30, 0.31], [0, 0.91, 0.12, 0.32, 0.34],
             [0, 0.95, 0.36, 0.31, 0.33], [0, 1.01, 0.56, 0.21, 0.22],
             [0, 1.07, 0.72, 0.15, 0.16], [0, 1.12, 0.86, 0.12, 0.13]],
            segments=40, middle=48, cap=6,
        ),
        {"hips": 1.0, "spine_1": 1.0, "spine_2": 1.0, "chest": 1.0, "neck_1": 1.0,
         "neck_2": 1.0, "head": 0.5, "tail_1": 1.0, **legs_upper},
    )
    tail = b.add(
        "tail",
        _tube(
            [[0, 0.86, -0.46, 0.16, 0.17], [0, 0.85, -0.60, 0.155, 0.165],
             [0, 0.82, -0.77, 0.13, 0.14], [0, 0.79, -0.93, 0.105, 0.115],
             [0, 0.75, -1.08, 0.085, 0.09], [0, 0.70, -1.22, 0.065, 0.07],
             [0, 0.65, -1.35, 0.045, 0.05], [0, 0.60, -1.47, 0.025, 0.028],
             [0, 0.585, -1.52, 0.012, 0.014]],
            segments=24, middle=40, cap=5,
        ),
        {"hips": 1.0, **{f"tail_{i}": 1.0 for i in range(1, 7)}},
    )
    return body, tail


def _spikes(b: _Builder, body: F64, tail: F64) -> None:
    """Spikes along the back and the tail, each rigidly on the bone under it."""
    spine_bones = {"hips": 1.0, "spine_1": 1.0, "spine_2": 1.0, "chest": 1.0, "neck_1": 1.0,
                   "neck_2": 1.0}
    tail_bones = {f"tail_{i}": 1.0 for i in range(1, 7)}
    for k, (z, h, part) in enumerate(
        [(0.62, 0.08, body), (0.47, 0.11, body), (0.30, 0.14, body), (0.12, 0.15, body),
         (-0.06, 0.15, body), (-0.24, 0.14, body), (-0.42, 0.12, body), (-0.62, 0.10, tail),
         (-0.80, 0.09, tail), (-0.97, 0.075, tail), (-1.13, 0.06, tail), (-1.27, 0.045, tail)]
    ):
        y = _top(part, z) - 0.03
        r = 0.25 * h + 0.01
        b.add(
            f"spike_{k + 1}",
            _tube([[0, y, z, r, 1.3 * r], [0, y + 0.55 * h, z - 0.2 * h, 0.55 * r, 0.7 * r],
                   [0, y + h + 0.03, z - 0.45 * h, 0.002, 0.002]],
                  segments=8, middle=3, cap=3, ref=_X),
            spine_bones if part is body else tail_bones,
            attach=(0.0, y - 0.1, z),
        )


def _head(b: _Builder) -> None:
    """The head and the jaw, then each side's eye, brow, nostril, horn, teeth and fang."""
    b.add(
        "head",
        _tube(
            [[0, 1.15, 0.74, 0.10, 0.10], [0, 1.18, 0.86, 0.16, 0.15],
             [0, 1.19, 0.98, 0.165, 0.14], [0, 1.15, 1.10, 0.13, 0.10],
             [0, 1.12, 1.22, 0.105, 0.075], [0, 1.11, 1.32, 0.085, 0.06]],
            segments=36, middle=26, cap=6, cap_scale=(1.0, 0.7),
        ),
        {"head": 1.0, "neck_2": 0.5},
        on_head=True,
    )
    b.add(
        "jaw",
        _tube(
            [[0, 1.05, 0.82, 0.10, 0.07], [0, 1.02, 0.96, 0.11, 0.06],
             [0, 1.00, 1.10, 0.095, 0.045], [0, 1.00, 1.22, 0.075, 0.04],
             [0, 1.00, 1.29, 0.06, 0.035]],
            segments=28, middle=20, cap=5, cap_scale=(1.0, 0.8),
        ),
        {"jaw": 1.0},
        on_head=True,
    )
    for sx, side in ((1.0, "left"), (-1.0, "right")):
        _face_side(b, sx, side)


def _face_side(b: _Builder, sx: float, side: str) -> None:
    """One side's pieces on the head (``sx`` 1 for the left, -1 for the right), each rigidly
    on the head joint but the lower teeth, on the jaw."""
    def on_head(name: str, nodes: list[list[float]], segments: int, middle: int, cap: int,
                ref: F64) -> None:
        b.add(name, _tube(nodes, segments=segments, middle=middle, cap=cap, ref=ref),
              {"head": 1.0}, attach=(0.0, 1.13, 1.0), on_head=True)

    on_head(f"eye_{side}", _mirror(sx, [[0.11, 1.25, 0.985, 0.045, 0.045],
                                        [0.11, 1.25, 1.015, 0.045, 0.045]]), 14, 0, 5, _Y)
    on_head(f"brow_{side}", _mirror(sx, [[0.07, 1.31, 0.93, 0.05, 0.03],
                                         [0.11, 1.30, 1.00, 0.05, 0.03],
                                         [0.11, 1.28, 1.04, 0.04, 0.025]]), 12, 3, 3, _Y)
    on_head(f"nostril_{side}", _mirror(sx, [[0.045, 1.17, 1.25, 0.025, 0.02],
                                            [0.045, 1.165, 1.29, 0.025, 0.02]]), 12, 0, 4, _Y)
    on_head(f"horn_{side}", _mirror(sx, [[0.09, 1.25, 0.90, 0.045, 0.045],
                                         [0.15, 1.36, 0.82, 0.036, 0.036],
                                         [0.21, 1.43, 0.70, 0.025, 0.025],
                                         [0.24, 1.44, 0.58, 0.014, 0.014],
                                         [0.25, 1.41, 0.49, 0.002, 0.002]]), 12, 16, 3, _Y)
    # Upper teeth hang from the snout, lower teeth stand on the jaw; a long fang each side
    # hangs outside the jaw.
    for k, z in enumerate((1.02, 1.10, 1.17)):
        x = sx * (0.085 - 0.1 * (z - 1.02))
        on_head(f"tooth_upper_{side}_{k + 1}",
                [[x, 1.07, z, 0.014, 0.014], [x, 1.005, z + 0.005, 0.002, 0.002]], 6, 1, 2, _X)
        b.add(f"tooth_lower_{side}_{k + 1}",
              _tube([[0.93 * x, 1.02, z + 0.04, 0.013, 0.013],
                     [0.93 * x, 1.075, z + 0.035, 0.002, 0.002]],
                    segments=6, middle=1, cap=2, ref=_X),
              {"jaw": 1.0}, attach=(0.0, 1.0, 1.0), on_head=True)
    on_head(f"fang_{side}", _mirror(sx, [[0.085, 1.08, 1.215, 0.02, 0.02],
                                         [0.09, 1.00, 1.225, 0.012, 0.012],
                                         [0.087, 0.945, 1.23, 0.002, 0.002]]), 8, 4, 3, _X)


def _leg(b: _Builder, leg: str, up: F64, lo: F64, ft: F64, toe: F64) -> None:
    """One leg's tube, its paw and three claws; ``up``, ``lo``, ``ft`` and ``toe`` are its
    joints' rest world positions."""
    front = leg.startswith("front")
    parent = "chest" if front else "hips"
    thick = 1.0 if front else 1.12
    nodes = [[*(up + [0, 0.12, 0]), 0.09 * thick, 0.09 * thick],
             [*up, 0.13 * thick, 0.14 * thick],
             [*(0.5 * (up + lo)), 0.105 * thick, 0.12 * thick],
             [*lo, 0.08, 0.085],
             [*(0.5 * (lo + ft)), 0.07, 0.07],
             [*ft, 0.06, 0.062],
             [*(ft + [0, -0.04, 0.01]), 0.055, 0.055]]
    b.add(
        f"leg_{leg}",
        _tube(nodes, segments=20, middle=28, cap=4),
        {parent: 0.6, f"leg_{leg}_upper": 1.0, f"leg_{leg}_lower": 1.0,
         f"leg_{leg}_foot": 0.6},
    )
    x, z = ft[0], ft[2]
    b.add(
        f"paw_{leg}",
        _tube([[x, 0.072, z - 0.08, 0.08, 0.06], [x, 0.07, z + 0.01, 0.095, 0.068],
               [x, 0.06, z + 0.14, 0.09, 0.058], [x, 0.052, z + 0.24, 0.065, 0.045]],
              segments=20, middle=10, cap=4, ref=_X, cap_scale=(0.8, 0.8)),
        {f"leg_{leg}_lower": 0.3, f"leg_{leg}_foot": 1.0, f"leg_{leg}_toe": 1.0},
    )
    for k, dx in enumerate((-0.05, 0.0, 0.05)):
        cx = x + dx
        b.add(
            f"claw_{leg}_{k + 1}",
            _tube([[cx, 0.045, z + 0.20, 0.017, 0.017], [cx, 0.035, z + 0.27, 0.011, 0.011],
                   [cx, 0.006, z + 0.305, 0.002, 0.002]],
                  segments=6, middle=2, cap=2, ref=_X),
            {f"leg_{leg}_toe": 1.0}, attach=toe,
        )


# --------------------------------------------------------------------------- walk cycle


def _rot(axis: F64, degrees: F64) -> F64:
    return quat.from_axis_angle(axis, np.radians(np.asarray(degrees, dtype=np.float64)))


def _ypr(yaw: F64, pitch: F64, roll: F64) -> F64:
    """Rotations (K, 4): yaw about y, then pitch about x, then roll about z, in degrees."""
    return quat.multiply(_rot(_Y, yaw), quat.multiply(_rot(_X, pitch), _rot(_Z, roll)))


def _wrap(a: F64) -> F64:
    return np.arctan2(np.sin(a), np.cos(a))


def _foot_path(phase: F64) -> tuple[F64, F64, F64, F64]:
    """Ankle offset along z, height above rest, foot pitch and toe curl (degrees) at ``phase``.

    Stance (the first ``DUTY`` of the cycle): planted, sliding back by ``STRIDE``. Swing: lifted
    along a sine arc and brought forward with zero speed at both ends.
    """
    stance = phase < DUTY
    u_st = phase / DUTY
    u_sw = np.clip((phase - DUTY) / (1.0 - DUTY), 0.0, 1.0)
    swing_z = -0.5 + u_sw - np.sin(2.0 * np.pi * u_sw) / (2.0 * np.pi)
    dz = STRIDE * np.where(stance, 0.5 - u_st, swing_z)
    arc = np.where(stance, 0.0, np.sin(np.pi * u_sw))
    # Toes hang and curl in mid-swing only, so they clear the ground at lift-off and landing.
    return dz, LIFT * arc, 15.0 * arc * arc, 15.0 * arc * arc


def _walk(skeleton: Skeleton, world: F64) -> tuple[F64, F64]:
    """Key translations (K, N, 3) and xyzw rotations (K, N, 4) of the walk cycle."""
    names = skeleton.names
    ji = {n: i for i, n in enumerate(names)}
    t = np.arange(KEYS) / KEYS
    two_pi = 2.0 * np.pi
    kt = np.repeat(skeleton.translations[None], KEYS, axis=0)
    kq = np.repeat(skeleton.rotations[None], KEYS, axis=0)
    # Highest at the middle of each diagonal pair's stance (phase 0.3 and 0.8).
    kt[:, ji["hips"], 1] += 0.018 * np.cos(2.0 * two_pi * (t - 0.5 * DUTY))
    sway = np.sin(two_pi * t)
    zero = np.zeros(KEYS)
    kq[:, ji["hips"]] = _ypr(2.5 * sway, 1.0 * np.cos(2 * two_pi * t), 2.0 * sway)
    kq[:, ji["spine_1"]] = _ypr(-1.5 * sway, zero, -1.0 * sway)
    kq[:, ji["spine_2"]] = _ypr(-1.5 * sway, zero, -1.0 * sway)
    kq[:, ji["chest"]] = _ypr(-1.0 * sway, -1.0 * np.cos(2 * two_pi * t), -1.5 * sway)
    nod = np.sin(2.0 * two_pi * t + 0.8)
    kq[:, ji["neck_1"]] = _ypr(2.0 * sway, 2.0 * nod, zero)
    kq[:, ji["neck_2"]] = _ypr(2.0 * sway, 2.0 * nod, zero)
    kq[:, ji["head"]] = _ypr(-3.0 * np.sin(two_pi * t + 0.6), -4.0 * nod, zero)
    kq[:, ji["jaw"]] = _rot(_X, 24.0 * (0.5 - 0.5 * np.cos(two_pi * t)))
    for i in range(1, 7):
        lag = two_pi * (t - 0.09 * i)
        kq[:, ji[f"tail_{i}"]] = _ypr(
            (4.0 + 1.8 * i) * np.sin(lag), 2.5 * np.sin(2.0 * lag) - 1.0, zero
        )

    # Feet on the ground by two-bone IK in each leg's sagittal plane, in its parent's frame.
    wq, wt = forward_kinematics_rigid(skeleton.parents, kq, kt)
    for leg in LEGS:
        up, lo, ft, toe = (ji[f"leg_{leg}_{p}"] for p in ("upper", "lower", "foot", "toe"))
        par = skeleton.parents[up]
        dz, dy, pitch, curl = _foot_path((t - _LEG_PHASE[leg]) % 1.0)
        target = world[ft] + np.column_stack([zero, dy, dz])
        d = quat.rotate(quat.conjugate(wq[:, par]), target - wt[:, par]) - kt[:, up]
        a, bb = skeleton.translations[lo], skeleton.translations[ft]
        la, lb = np.hypot(a[1], a[2]), np.hypot(bb[1], bb[2])
        ang_a, ang_b = np.arctan2(a[2], a[1]), np.arctan2(bb[2], bb[1])
        phi0 = _wrap(np.asarray(ang_b - ang_a))
        reach2 = d[:, 1] ** 2 + d[:, 2] ** 2
        cos_phi = np.clip((reach2 - la * la - lb * lb) / (2.0 * la * lb), -1.0, 1.0)
        theta2 = np.sign(phi0) * np.arccos(cos_phi) - phi0
        ey = la * np.cos(ang_a) + lb * np.cos(ang_b + theta2)
        ez = la * np.sin(ang_a) + lb * np.sin(ang_b + theta2)
        theta1 = _wrap(np.arctan2(d[:, 2], d[:, 1]) - np.arctan2(ez, ey))
        kq[:, up] = _rot(_X, np.degrees(theta1))
        kq[:, lo] = _rot(_X, np.degrees(theta2))
        lower_world = quat.multiply(wq[:, par], quat.multiply(kq[:, up], kq[:, lo]))
        kq[:, ft] = quat.multiply(quat.conjugate(lower_world), _rot(_X, pitch))
        kq[:, toe] = _rot(_X, curl)
    kq = _snap(kq)
    kq = kq / np.sqrt(np.sum(kq * kq, axis=-1, keepdims=True))
    return _snap(kt), kq


# --------------------------------------------------------------------------- public API


def _z_up(v: F64) -> F64:
    """Vectors (..., 3) of the Y-up model in the Z-up frame: ``(x, y, z) -> (x, -z, y)``.

    A permutation with one sign change, so exact: the snapped grids survive it.
    """
    return np.stack([v[..., 0], -v[..., 2], v[..., 1]], axis=-1)


def _z_up_quat(q: F64) -> F64:
    """xyzw rotations (..., 4) of the Y-up model expressed in the Z-up frame (exact)."""
    return np.concatenate([_z_up(q[..., :3]), q[..., 3:]], axis=-1)


def monster_parts() -> tuple[Skeleton, Mesh, F64, F64]:
    """The bundled monster's pieces, Z-up as in the course files, before they make a Rig.

    Returns
    -------
    skeleton : Skeleton of 31 joints in the bind pose (identity rest rotations), joint 0
        ``root`` on the ground (``z = 0``); the monster faces -y.
    mesh : Mesh ``monster``: positions (V, 3), faces (T, 3) counter-clockwise seen from
        outside, joints (V, 6) int64 into the skeleton's joints and weights (V, 6), heaviest
        first, unused slots joint 0 weight 0, each row summing to exactly 1; unit normals
        (V, 3) and uvs (V, 2) in [0, 1].
    key_translations : (K, N, 3) float64 local translations of the ``KEYS`` walk keys.
    key_rotations : (K, N, 4) float64 local xyzw rotations of the walk keys.

    The keys sample one gait cycle at phases ``k / K``; the last is not a copy of the first.
    """
    skeleton, world, tips = _skeleton()
    mesh = _model(skeleton.names, world, tips)
    kt, kq = _walk(skeleton, world)
    skeleton = replace(skeleton, translations=_z_up(skeleton.translations))
    mesh = replace(mesh, positions=_z_up(mesh.positions), normals=_z_up(mesh.normals))
    return skeleton, mesh, _z_up(kt), _z_up_quat(kq)


def monster(
    seconds_per_key: float = 0.25,
    playback: str = "loop",
    interpolation: str = "linear",
    root_motion: Sequence[float] | None = None,
) -> Rig:
    """The bundled monster as a Rig with its ``walk`` clip, stood upright in Y-up glTF space.

    ``seconds_per_key``, ``playback``, ``interpolation`` and ``root_motion`` (3,), in glTF's
    Y-up axes, are passed to :func:`skin2gltf.playback.clip_from_keys`;
    ``root_motion=(0, 0, WALK_DISTANCE)`` with ``loop`` playback walks it forward (+z) without
    foot sliding. The skin uses every skeleton node, in order, with the bind pose's inverse
    matrices. The same rig as ``convert`` makes of the files ``skin2gltf monster`` writes
    (with ``--root-motion`` in their Z-up axes: ``0,-WALK_DISTANCE,0``).
    """
    skeleton, mesh, kt, kq = monster_parts()
    skin = Skin(np.arange(len(skeleton)), bind_inverses(skeleton), name="monster_skin")
    motion = None if root_motion is None else _z_up(np.asarray(root_motion, dtype=np.float64))
    clip = clip_from_keys(
        skeleton,
        kt,
        kq,
        name="walk",
        seconds_per_key=seconds_per_key,
        playback=playback,
        interpolation=interpolation,
        root_motion=motion,
    )
    rig = Rig("monster", skeleton, skin, [mesh], [clip], scene=Scene(name="monster"))
    return reoriented(rig, transforms.y_up_from_z_up())
