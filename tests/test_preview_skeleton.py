"""`preview --mode skeleton` on the rigs people have: zero-length bones, nodes that are no
joint, several skins, joints whose parent is no joint, scale channels; bones and joints drawn
where an independent forward kinematics (scipy here, three.js for the real samples) puts the
joints."""

from __future__ import annotations

import os

import imageio.v3 as iio
import numpy as np
import pytest
from click.testing import CliRunner
from helpers.bvh_samples import BVH_SAMPLES, SAMPLE_NAMES
from helpers.gltf_raw import Raw
from helpers.paths import SAMPLES
from scipy.spatial.transform import Rotation

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf.cli import cli  # noqa: E402
from skin2gltf.playback import STILL, preview_times  # noqa: E402
from skin2gltf.preview import render_preview, scene_arrays, skeleton_joints  # noqa: E402
from skin2gltf.render import PreviewScene, camera_for, project, render_frames  # noqa: E402
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin  # noqa: E402
from skin2gltf.skinning import bind_inverses, rest_world  # noqa: E402

GLTF_SAMPLES = ("CesiumMan.glb", "Fox.glb", "RiggedSimple.gltf", "RobotExpressive.glb",
                "SimpleSkin.gltf")
SIZE = (200, 150)


def joint_coloured(image: np.ndarray) -> np.ndarray:
    """The red of the joint spheres (seen through the translucent mesh, too)."""
    rgb = image.astype(int)
    return (rgb[..., 0] > 110) & (rgb[..., 0] > rgb[..., 1] + 50) & (rgb[..., 0] > rgb[..., 2] + 40)


def assert_markers_at(image: np.ndarray, uv: np.ndarray, far: float = 12.0) -> None:
    """A joint marker within 2 pixels of every projected joint ``uv`` (N, 2), and no marker
    farther than ``far`` pixels from all of them."""
    marks = joint_coloured(image)
    h, w = marks.shape
    for j, (x, y) in enumerate(uv):
        col, row = int(x), int(y)
        assert 0 <= col < w and 0 <= row < h, f"joint {j} projects outside ({x:.1f}, {y:.1f})"
        window = marks[max(row - 2, 0): row + 3, max(col - 2, 0): col + 3]
        assert window.any(), f"no marker at joint {j} ({x:.1f}, {y:.1f})"
    rows, cols = np.nonzero(marks)
    dist = np.hypot(cols[:, None] + 0.5 - uv[None, :, 0], rows[:, None] + 0.5 - uv[None, :, 1])
    assert dist.min(axis=1).max() < far


# --------------------------------------------------------------------------------------
# A rig built here with the structures real exporters write
# --------------------------------------------------------------------------------------

#: name, parent, translation, rotation (xyzw). Z_UP and Armature are scene nodes, not joints;
#: Z_UP, Armature, _rootJoint and Bone share one origin (RiggedSimple's and Fox's zero-length
#: links); Cylinder carries the mesh; Prop hangs from a joint and carries Finger, a joint of
#: the second skin whose parent is no joint.
NODES = [
    ("Z_UP", -1, (0.3, 0.0, 0.0), tuple(Rotation.from_euler("x", -90, degrees=True).as_quat())),
    ("Armature", 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ("_rootJoint", 1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ("Bone", 2, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ("Bone.001", 3, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)),
    ("Tip", 4, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)),
    ("Cylinder", 1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ("Prop", 5, (0.4, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ("Finger", 7, (0.0, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)),
]
SKIN_JOINTS = ([2, 3, 4, 5], [4, 5, 8])
DRAWN = [2, 3, 4, 5, 8]  # every joint of either skin, once
ANIMATED = 4  # Bone.001 bends and grows
BEND = Rotation.from_euler("x", 60, degrees=True).as_quat()
GROW = 1.5  # the scale key of Bone.001 at t = 1


def code_rig() -> Rig:
    names = [n[0] for n in NODES]
    skeleton = Skeleton(names, [n[1] for n in NODES], [n[2] for n in NODES],
                        [n[3] for n in NODES])
    world = rest_world(skeleton)
    ibm = bind_inverses(skeleton)
    skins = [Skin(np.array(j), ibm[list(j)], name=f"skin{k}") for k, j in enumerate(SKIN_JOINTS)]
    meshes = []
    for k, joints in enumerate(SKIN_JOINTS):
        # A thin prism along the skin's chain, each vertex bound to its nearest joint.
        ends = world[list(joints), :3, 3]
        ring = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.05], [-0.05, 0.0, -0.05]])
        pts = np.concatenate([e + ring for e in ends])
        faces = []
        for r in range(len(ends) - 1):
            for i in range(3):
                a, b = 3 * r + i, 3 * r + (i + 1) % 3
                faces += [(a, b, b + 3), (a, b + 3, a + 3)]
        near = np.repeat(np.arange(len(ends)), 3)
        meshes.append(Mesh(f"m{k}", pts, np.array(faces), near[:, None], np.ones((len(pts), 1)),
                           skin=k, node=6 if k == 0 else None))
    clip = Animation("bend", [
        Channel(ANIMATED, "rotation", [0.0, 1.0], [[0.0, 0.0, 0.0, 1.0], BEND]),
        Channel(ANIMATED, "scale", [0.0, 1.0], [[1.0, 1.0, 1.0], [GROW] * 3]),
        Channel(0, "translation", [0.0, 1.0], [NODES[0][2], (0.3, 0.0, 0.5)]),
    ])
    return Rig("exporters", skeleton, skins, meshes, [clip])


def scipy_world(t: int) -> np.ndarray:
    """World positions (N, 3) of every node at key ``t`` (0 or 1), from scipy rotations."""
    out, frames = [], []
    for j, (_name, parent, tr, q) in enumerate(NODES):
        m = np.eye(4)
        rot, scale = Rotation.from_quat(q), np.ones(3)
        tr = np.array(tr, dtype=float)
        if j == ANIMATED and t == 1:
            rot, scale = Rotation.from_quat(BEND), np.full(3, GROW)
        if j == 0 and t == 1:
            tr = np.array([0.3, 0.0, 0.5])
        m[:3, :3] = rot.as_matrix() * scale
        m[:3, 3] = tr
        frames.append(m if parent < 0 else frames[parent] @ m)
        out.append(frames[-1][:3, 3])
    return np.array(out)


def test_skeleton_joints_are_the_skins_joints_with_their_nearest_joint_ancestor():
    nodes, parents = skeleton_joints(code_rig())
    assert nodes.tolist() == DRAWN
    assert parents.tolist() == [-1, 0, 1, 2, 3]  # Finger hangs from Tip, through Prop


def test_zero_length_links_and_scale_channels_draw_at_the_fk_joints():
    rig = code_rig()
    times = np.array([0.0, 1.0])
    arrays = scene_arrays(rig, rig.animations[0], times)
    scene = PreviewScene(**arrays)
    images = render_frames(scene, mode="skeleton", size=SIZE, stamp=False)
    pose, yfov, _ = camera_for(scene, "three-quarter", SIZE)
    for k, image in enumerate(images):
        expected = scipy_world(k)[DRAWN]
        np.testing.assert_allclose(arrays["joints"][k], expected, atol=1e-12)
        assert_markers_at(image, project(expected, pose, yfov, SIZE))


def test_a_joint_on_its_parent_gets_a_sphere_and_no_bone():
    """Joints 0 and 1 coincide (a zero-length bone): the other bones are still drawn."""
    joints = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.6, 0.0], [0.3, 1.0, 0.0]]])
    tri = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 1.0, 0.0]])
    scene = PreviewScene(faces=[[0, 1, 2]], positions=tri[None], times=[0.0], joints=joints,
                         parents=[-1, 0, 1, 2])
    (image,) = render_frames(scene, mode="skeleton", size=SIZE, camera="front", stamp=False)
    pose, yfov, _ = camera_for(scene, "front", SIZE)
    assert_markers_at(image, project(joints[0], pose, yfov, SIZE))
    rgb = image.astype(int)
    bone = (rgb[..., 0] > 180) & (rgb[..., 1] > 130) & (rgb[..., 0] - rgb[..., 2] > 80)  # amber
    assert bone.sum() > 20


def test_preview_skeleton_of_the_code_rig_through_the_command(tmp_path):
    """The whole command, on a file holding the rig above (written by convert's writer)."""
    from skin2gltf.io.gltf_write import write_gltf

    src = tmp_path / "exporters.glb"
    write_gltf(code_rig(), src)
    out = tmp_path / "s.png"
    r = CliRunner().invoke(cli, ["preview", str(src), "-o", str(out), "--mode", "skeleton",
                                 "--size", "96x72", "-q"])
    assert r.exit_code == 0, r.output
    assert joint_coloured(iio.imread(out)).sum() > 10


# --------------------------------------------------------------------------------------
# Every real sample
# --------------------------------------------------------------------------------------


def sample_path(name: str):
    folder = BVH_SAMPLES if name.endswith(".bvh") else SAMPLES
    path = folder / name
    if not path.is_file():
        pytest.skip(f"third-party sample {path} is not there (see shared/samples)")
    return path


@pytest.mark.parametrize("name", GLTF_SAMPLES + SAMPLE_NAMES)
@pytest.mark.parametrize("kind", ["still", "sheet", "gif"])
def test_preview_skeleton_works_on_every_sample(name, kind, tmp_path):
    src = sample_path(name)
    out = tmp_path / ("s.gif" if kind == "gif" else "s.png")
    args = ["preview", str(src), "-o", str(out), "--mode", "skeleton", "--size", "64x48", "-q"]
    if kind == "sheet":
        args += ["--sheet", "2x1"]
    if kind == "gif":
        args += ["--fps", "4", "--end", "0.5"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    frames = iio.imread(out, index=None) if kind == "gif" else iio.imread(out)[None]
    assert frames.shape[0] == (3 if kind == "gif" else 1)
    for f in frames:
        assert joint_coloured(f[..., :3]).any()


def oracle_joints(name: str, src) -> np.ndarray:
    """World positions (J, 3) of every skin joint at t = 0 of the first clip, from three.js."""
    if name.endswith(".bvh"):
        from helpers.bvh_oracle import bvh_world

        return bvh_world(src, [0.0])["world"][0, :, :3, 3]
    from helpers.oracles import replay

    joints = sorted({j for s in Raw(src).json.get("skins", []) for j in s["joints"]})
    nodes = replay(src, [0.0], nodes=True)["nodes"]
    return np.array([nodes[j][0][:3, 3] for j in joints])


@pytest.mark.parametrize("name", GLTF_SAMPLES + SAMPLE_NAMES)
def test_skeleton_of_every_sample_is_drawn_where_three_js_puts_the_joints(name):
    from skin2gltf.io.bvh import read_bvh
    from skin2gltf.io.gltf_read import read_gltf

    src = sample_path(name)
    rig = read_bvh(src, scale=1.0) if name.endswith(".bvh") else read_gltf(src)
    clip = rig.animation(None)
    times, shown = preview_times(clip, STILL, time=0.0)
    arrays = scene_arrays(rig, clip, times)
    expected = oracle_joints(name, src)
    ours = arrays["joints"][int(shown[0])]
    size = float(np.linalg.norm(np.ptp(arrays["positions"].reshape(-1, 3), axis=0)))
    # The same set of points (each drawn joint at a three.js joint and back).
    d = np.linalg.norm(ours[:, None] - expected[None], axis=2)
    assert d.min(axis=1).max() < 1e-5 * size and d.min(axis=0).max() < 1e-5 * size
    scene = PreviewScene(**arrays)
    (image,) = render_frames(scene, mode="skeleton", size=SIZE, frame_indices=[int(shown[0])],
                             stamp=False)
    pose, yfov, _ = camera_for(scene, "three-quarter", SIZE)
    assert_markers_at(image, project(expected, pose, yfov, SIZE), far=8.0)


def test_render_preview_skeleton_of_riggedsimple_is_not_an_error():
    from skin2gltf.io.gltf_read import read_gltf

    rig = read_gltf(sample_path("RiggedSimple.gltf"))
    (image,) = render_preview(rig, STILL, mode="skeleton", size=(64, 48))
    assert image.shape == (48, 64, 3)
