"""Test data for BVH: the shared sample files and a small, independent BVH text generator.

The generator writes BVH text itself (it does not use skin2gltf's writer), so that files it
makes can judge the reader: random trees, any rotation order per joint, 6-channel joints with
position and rotation channels interleaved, several roots, CRLF, tabs or spaces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from helpers.paths import ROOT
from skin2gltf.rig import Animation, Channel, Skeleton

BVH_SAMPLES = ROOT.parent / "shared" / "samples" / "bvh"
SAMPLE_NAMES = ("mixamo_freebvh.bvh", "mocapbank.bvh")
ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def sample(name: str) -> Path:
    """The path of a shared sample; skips the test (with the reason) when it is absent."""
    import pytest

    path = BVH_SAMPLES / name
    if not path.is_file():
        pytest.skip(f"third-party BVH sample {path} is not there (see shared/samples/bvh)")
    return path


def random_bvh(
    seed: int,
    *,
    joints: int = 9,
    roots: int = 1,
    orders: tuple[str, ...] = ("ZXY",),
    six: tuple[int, ...] = (),
    interleave: bool = False,
    frames: int = 12,
    frame_time: float = 1.0 / 30.0,
    crlf: bool = False,
    indent: str = "\t",
    angle_range: float = 180.0,
) -> str:
    """BVH text of a random skeleton and motion.

    ``joints`` joints (not counting End Sites) in ``roots`` trees; joint ``j`` rotates in
    ``orders[j % len(orders)]``; roots and the joints in ``six`` also have position channels
    (written before the rotations, or interleaved with them when ``interleave``); every leaf
    gets an End Site with a random offset.
    """
    rng = np.random.default_rng(seed)
    per_root = np.array_split(np.arange(joints), roots)
    parent = np.full(joints, -1)
    for block in per_root:
        for k, j in enumerate(block[1:], start=1):
            parent[j] = block[rng.integers(0, k)]
    out: list[str] = ["HIERARCHY"]
    columns: list[np.ndarray] = []

    def vec() -> str:
        return " ".join(f"{x:.5f}" for x in rng.uniform(-20.0, 20.0, 3))

    def emit(j: int, depth: int) -> None:
        pad = indent * depth
        order = orders[j % len(orders)]
        rot = [f"{a}rotation" for a in order]
        pos = [f"{a}position" for a in "XYZ"] if (parent[j] < 0 or j in six) else []
        chans = pos + rot
        if pos and interleave:
            chans = [c for pair in zip(rot, pos, strict=True) for c in pair]
        out.append(f"{pad}{'ROOT' if parent[j] < 0 else 'JOINT'} j{j}_{order}")
        out.append(f"{pad}{{")
        out.append(f"{pad}{indent}OFFSET {vec()}")
        out.append(f"{pad}{indent}CHANNELS {len(chans)} {' '.join(chans)}")
        for c in chans:
            lim = angle_range if c.endswith("rotation") else 30.0
            columns.append(rng.uniform(-lim, lim, frames))
        kids = np.flatnonzero(parent == j)
        for c in kids:
            emit(int(c), depth + 1)
        if kids.size == 0:
            out.extend([f"{pad}{indent}End Site", f"{pad}{indent}{{",
                        f"{pad}{indent}{indent}OFFSET {vec()}", f"{pad}{indent}}}"])
        out.append(f"{pad}}}")

    for block in per_root:
        emit(int(block[0]), 0)
    out += ["MOTION", f"Frames: {frames}", f"Frame Time: {frame_time:.7f}"]
    motion = np.stack(columns, axis=1)
    out += [" ".join(f"{x:.4f}" for x in row) for row in motion]
    end = "\r\n" if crlf else "\n"
    return end.join(out) + end


def random_tree(seed: int, n: int = 12, scaled: bool = True) -> tuple[Skeleton, Animation]:
    """A random skeleton with random rest rotations, a uniform root scale (unless not
    ``scaled``) and a clip turning every joint and moving joints 0 and 3."""
    rng = np.random.default_rng(seed)
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, n)]
    rest_q = Rotation.random(n, random_state=seed).as_quat()
    scales = np.ones((n, 3))
    scales[0] = 2.5 if scaled else 1.0
    sk = Skeleton([f"bone {j}" for j in range(n)], parents, rng.uniform(-1, 1, (n, 3)), rest_q,
                  scales)
    times = np.arange(8) / 24.0
    chans = [Channel(0, "translation", times, rng.uniform(-2, 2, (8, 3))),
             Channel(3, "translation", times, rng.uniform(-1, 1, (8, 3)))]
    for j in range(n):
        chans.append(Channel(j, "rotation", times,
                             Rotation.random(8, random_state=seed + j + 1).as_quat()))
    return sk, Animation("wiggle", chans)


WALK_LIMBS = """{i}JOINT Spine
{i}{{
{i}  OFFSET 0 0.25 0
{i}  CHANNELS 3 Zrotation Xrotation Yrotation
{i}  JOINT Head
{i}  {{
{i}    OFFSET 0 0.45 0
{i}    CHANNELS 3 Zrotation Xrotation Yrotation
{i}    End Site
{i}    {{
{i}      OFFSET 0 0.25 0
{i}    }}
{i}  }}
{i}}}
{i}JOINT LeftLeg
{i}{{
{i}  OFFSET 0.1 0 0
{i}  CHANNELS 3 Zrotation Xrotation Yrotation
{i}  End Site
{i}  {{
{i}    OFFSET 0 -0.9 0
{i}  }}
{i}}}
{i}JOINT RightLeg
{i}{{
{i}  OFFSET -0.1 0 0
{i}  CHANNELS 3 Zrotation Xrotation Yrotation
{i}  End Site
{i}  {{
{i}    OFFSET 0 -0.9 0
{i}  }}
{i}}}
"""


def walk_bvh(travel: float, *, root_stays: bool = False, frames: int = 11,
             frame_time: float = 0.1) -> str:
    """BVH text (metres) of a 1.85 m stick figure whose hips move ``travel`` along +x while
    its legs swing; with ``root_stays`` the hips hang under a ROOT that never moves."""
    hips = ("JOINT Hips\n  {\n    OFFSET 0 0.95 0\n    CHANNELS 6 Xposition Yposition "
            "Zposition Zrotation Xrotation Yrotation\n")
    if root_stays:
        text = ("HIERARCHY\nROOT Root\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation "
                "Yrotation\n  " + hips + WALK_LIMBS.format(i="    ") + "  }\n}\n")
    else:
        text = ("HIERARCHY\n" + hips.replace("JOINT", "ROOT").replace("\n    ", "\n  ")
                .replace("\n  {", "\n{") + WALK_LIMBS.format(i="  ") + "}\n")
    rows = []
    for k in range(frames):
        swing = 25.0 * np.sin(2.0 * np.pi * k / 5.0)
        row = [travel * k / (frames - 1), 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
               0, swing, 0, 0, -swing, 0]
        rows.append(" ".join(f"{x:.6f}" for x in ([0, 0, 0] if root_stays else []) + row))
    return text + f"MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n" + "\n".join(rows) + "\n"


# A standing human figure, metres: (name, parent, offset). Hips 0.94 m above the toes, the
# head's end 0.83 m above the hips: 1.77 m tall.
HUMAN = [("Hips", None, (0, 0, 0)),
         ("Spine", "Hips", (0, 0.1, 0)), ("Chest", "Spine", (0, 0.25, 0)),
         ("Neck", "Chest", (0, 0.2, 0)), ("Head", "Neck", (0, 0.1, 0)),
         ("Head_end", "Head", (0, 0.18, 0))]
for side, s in (("Left", 1), ("Right", -1)):
    HUMAN += [(f"{side}Shoulder", "Chest", (s * 0.05, 0.15, 0)),
              (f"{side}Arm", f"{side}Shoulder", (s * 0.12, 0, 0)),
              (f"{side}ForeArm", f"{side}Arm", (s * 0.28, 0, 0)),
              (f"{side}Hand", f"{side}ForeArm", (s * 0.25, 0, 0)),
              (f"{side}Hand_end", f"{side}Hand", (s * 0.1, 0, 0)),
              (f"{side}UpLeg", "Hips", (s * 0.1, -0.05, 0)),
              (f"{side}Leg", f"{side}UpLeg", (0, -0.42, 0)),
              (f"{side}Foot", f"{side}Leg", (0, -0.42, 0)),
              (f"{side}Foot_end", f"{side}Foot", (0, -0.05, 0.12))]
HUMAN_HEIGHT = 1.77


def human_bvh(joints, unit: float = 1.0, names=None) -> str:
    """BVH of ``joints`` (lengths divided by ``unit``, the unit's size in metres), 3 frames."""
    names = names or [n for n, _, _ in joints]
    kids: dict[str | None, list[int]] = {}
    for k, (_, parent, _) in enumerate(joints):
        kids.setdefault(parent, []).append(k)
    lines = ["HIERARCHY"]
    width = 0

    def emit(k: int, depth: int) -> None:
        nonlocal width
        name, parent, off = joints[k]
        pad = "  " * depth
        vec = " ".join(f"{x / unit:.6f}" for x in off)
        if name.endswith("_end"):
            lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {vec}", f"{pad}}}"])
            return
        chans = (["Xposition", "Yposition", "Zposition"] if parent is None else []) + \
            ["Zrotation", "Xrotation", "Yrotation"]
        width += len(chans)
        lines.extend([f"{pad}{'ROOT' if parent is None else 'JOINT'} {names[k]}", f"{pad}{{",
                      f"{pad}  OFFSET {vec}", f"{pad}  CHANNELS {len(chans)} {' '.join(chans)}"])
        for c in kids.get(name, []):
            emit(c, depth + 1)
        lines.append(f"{pad}}}")

    emit(kids[None][0], 0)
    rows = np.zeros((3, width))
    rows[:, 1] = 0.94 / unit  # the hips stand on the floor
    rows[:, 3] = [0, 10, 20]
    lines += ["MOTION", "Frames: 3", "Frame Time: 0.0333333"]
    lines += [" ".join(f"{x:.6f}" for x in r) for r in rows]
    return "\n".join(lines) + "\n"
