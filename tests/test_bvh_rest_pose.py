"""BVH written from a rig has the rig's rest pose as its zero pose, so the rig's own BVH put back
on it with ``--motion`` plays the rig's own clip.

The cylinder stands Y-up by a rest rotation of -90 degrees about x on its root, so its local
frames are not the world's: a writer that copies local frames into the BVH makes a zero pose
lying along -z, and a retargeter (which takes a BVH's zero pose as its rest) then applies the
rest rotation twice. The chain (built here) has a rest rotation on every joint, a root that
moves, a middle joint whose translation the clip animates (as Fox's hips), a node outside the
skin that is lower than every joint (as a glTF's mesh node), and names that are missing or
shared (which BVH makes ``node_<index>`` and ``name_2``).
"""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import reference
from helpers.bvh_oracle import bvh_world
from helpers.oracles import replay
from scipy.spatial.transform import Rotation

from skin2gltf.cli import cli
from skin2gltf.generate import cylinder, cylinder_mesh
from skin2gltf.io.bvh import write_bvh
from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin
from skin2gltf.skinning import bind_inverses

LENGTH = 4.0


def _rig(pose: str, unnamed: bool = False):
    rig = cylinder(length=LENGTH, segments=8, rings=5, pose=pose,
                   angles_deg=(0.0, 35.0, 80.0, 20.0), playback="once")
    if unnamed:
        rig.skeleton.names[:] = ["", "", ""]
    return rig


NAMINGS = {"named": ["hips", "spine", "head", "ground"], "unnamed": ["", "", "", "ground"],
           "shared": ["bone", "bone", "bone", "ground"]}


def _chain(naming: str = "named") -> Rig:
    """Three joints standing up from (0, 1, 0), each with its own rest rotation, a fourth root
    node ``ground`` at (0, -1, 0) outside the skin, and a clip that moves the root, turns every
    joint and stretches the middle one."""
    def q(axis: str, deg: float) -> list[float]:
        return Rotation.from_euler(axis, deg, degrees=True).as_quat().tolist()

    rest_q = [q("x", -90.0), q("z", 30.0), q("y", -20.0), [0.0, 0.0, 0.0, 1.0]]
    rest_t = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.5], [0.0, 0.0, 1.5], [0.0, -1.0, 0.0]]
    skeleton = Skeleton(list(NAMINGS[naming]), [-1, 0, 1, -1], rest_t, rest_q)
    pos, faces, _ = cylinder_mesh(0.3, 3.0, 8, 7, True)
    rest = reference.world_frames(skeleton, None, [0.0])[0]
    # Z-up mesh along the root's bone, put where the root's frame is at rest.
    world = pos @ rest[0, :3, :3].T + rest[0, :3, 3]
    w1 = np.clip(pos[:, 2] / 1.5, 0.0, 1.0)
    w2 = np.clip(pos[:, 2] / 1.5 - 1.0, 0.0, 1.0)
    weights = np.stack([1.0 - w1, w1 - w2, w2], axis=1)
    mesh = Mesh("chain", world, faces, np.tile([0, 1, 2], (len(pos), 1)), weights)
    skin = Skin(np.arange(3), bind_inverses(skeleton)[:3])
    t = np.arange(5) * 0.25
    turn = np.radians([0.0, 25.0, 60.0, 40.0, -10.0])

    def turned(j: int, axis: list[float]) -> np.ndarray:
        return (Rotation.from_quat(rest_q[j]) * Rotation.from_rotvec(np.outer(turn, axis))
                ).as_quat()

    channels = [
        Channel(0, "translation", t, np.array(rest_t[0]) + np.outer(turn, [0.3, 0.1, -0.2])),
        Channel(0, "rotation", t, Rotation.from_rotvec(np.outer(turn, [0, 1, 0])).as_quat()),
        Channel(1, "rotation", t, turned(1, [1.0, 0.0, 0.0])),
        Channel(1, "translation", t, np.array(rest_t[1]) + np.outer(turn, [0.0, 0.2, 0.4])),
        Channel(2, "rotation", t, turned(2, [0.0, 0.6, 0.8])),
    ]
    return Rig("chain", skeleton, skin, [mesh], [Animation("wave", channels)])


def _zero_pose(text: str) -> dict[str, np.ndarray]:
    """Joint positions of a BVH's zero pose (every channel 0), read from its text: the sum of
    the OFFSETs from the root down (End Sites left out)."""
    out: dict[str, np.ndarray] = {}
    stack: list[tuple[str | None, np.ndarray]] = []
    pending: str | None = None
    for line in text.split("MOTION")[0].splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] in ("ROOT", "JOINT"):
            pending = " ".join(words[1:])
        elif words[0] == "End":
            pending = None
        elif words[0] == "{":
            base = stack[-1][1] if stack else np.zeros(3)
            stack.append((pending, base))
        elif words[0] == "OFFSET":
            name, base = stack[-1]
            stack[-1] = (name, base + np.array([float(w) for w in words[1:4]]))
            if name is not None:
                out[name] = stack[-1][1]
        elif words[0] == "}":
            stack.pop()
    return out


def _frames(text: str) -> np.ndarray:
    tail = text.split("MOTION")[1].splitlines()
    count = int(tail[1].split()[1])
    dt = float(tail[2].split(":")[1])
    return np.arange(count) * dt


RIGS = {"cylinder-bend": lambda: _rig("bend"), "cylinder-twist": lambda: _rig("twist"),
        "cylinder-unnamed": lambda: _rig("bend", unnamed=True),
        "chain": lambda: _chain("named"), "chain-unnamed": lambda: _chain("unnamed"),
        "chain-shared-names": lambda: _chain("shared")}
#: The BVH names of the chain's joints (by the writer's documented rule).
BVH_NAMES = {"named": ["hips", "spine", "head"], "unnamed": ["node_0", "node_1", "node_2"],
             "shared": ["bone", "bone_2", "bone_3"]}


@pytest.mark.parametrize("case", ["cylinder-bend", "cylinder-twist", "chain",
                                  "chain-shared-names"])
def test_bvh_of_a_turned_rest_puts_joints_where_three_puts_the_gltf_joints(tmp_path, case):
    rig = RIGS[case]()
    write_gltf(rig, tmp_path / "rig.glb")
    write_bvh(rig, tmp_path / "rig.bvh")
    times = _frames((tmp_path / "rig.bvh").read_text())
    three = replay(tmp_path / "rig.glb", times, nodes=True)["nodes"]
    loader = bvh_world(tmp_path / "rig.bvh", times)
    where = {n: i for i, n in enumerate(loader["names"])}
    names = (BVH_NAMES["shared"] if case == "chain-shared-names"
             else rig.skeleton.names[:3])
    for j, name in enumerate(names):
        got = loader["world"][:, where[name], :3, 3]
        want = three[j][:, :3, 3]
        assert np.abs(got - want).max() < 1e-6 * LENGTH, name


def test_bvh_zero_pose_is_the_rigs_rest_pose(tmp_path):
    write_bvh(_rig("bend"), tmp_path / "rig.bvh")
    zero = _zero_pose((tmp_path / "rig.bvh").read_text())
    # The cylinder's joints stand up the y axis at rest: 0, L/2, L.
    want = {"joint_0": [0.0, 0.0, 0.0], "joint_1": [0.0, LENGTH / 2, 0.0],
            "joint_2": [0.0, LENGTH, 0.0]}
    assert set(zero) == set(want)
    for name, p in want.items():
        np.testing.assert_allclose(zero[name], p, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("naming", sorted(NAMINGS))
def test_bvh_zero_pose_of_a_chain_is_its_rest_pose(tmp_path, naming):
    rig = _chain(naming)
    write_bvh(rig, tmp_path / "rig.bvh")
    zero = _zero_pose((tmp_path / "rig.bvh").read_text())
    rest = reference.world_frames(rig.skeleton, None, [0.0])[0, :3, :3, 3]
    assert set(zero) == set(BVH_NAMES[naming])
    for j, name in enumerate(BVH_NAMES[naming]):
        np.testing.assert_allclose(zero[name], rest[j], atol=1e-9, err_msg=name)


@pytest.mark.parametrize("case", sorted(RIGS))
def test_the_rigs_own_bvh_as_motion_replays_its_own_clip(tmp_path, case):
    rig = RIGS[case]()
    src = tmp_path / "rig.glb"
    write_gltf(rig, src)
    write_bvh(rig, tmp_path / "rig.bvh")
    out = tmp_path / "out.glb"
    r = CliRunner().invoke(cli, ["convert", str(src), "--motion", str(tmp_path / "rig.bvh"),
                                 "-o", str(out)])
    assert r.exit_code == 0, r.output
    times = _frames((tmp_path / "rig.bvh").read_text())
    want = replay(src, times)["meshes"][0]["positions"]
    got = replay(out, times)["meshes"][0]["positions"]
    diagonal = float(np.linalg.norm(np.ptp(want.reshape(-1, 3), axis=0)))
    assert np.abs(got - want).max() <= 1e-5 * diagonal
