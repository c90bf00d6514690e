"""A preview loads only what it renders with (skin2gltf/offscreen.py), and pyrender works the same.

The import checks run in fresh interpreters: what a still preview of a glTF leaves in
``sys.modules`` is what its start-up paid for.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from skin2gltf.cli import cli

#: Modules a still preview of a glTF does not need (bone heat, trimesh and what it pulls, the
#: interactive viewer's toolkit and imageio, FreeType for pyrender's text).
NOT_LOADED = ("trimesh", "scipy.spatial", "scipy.sparse", "networkx", "skin2gltf.heat", "pyglet",
              "imageio", "pyrender.viewer", "freetype")


def _python(code: str) -> dict:
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def linear_glb(tmp_path_factory):
    path = tmp_path_factory.mktemp("offscreen") / "linear.glb"
    assert CliRunner().invoke(cli, ["cylinder", "-o", str(path)]).exit_code == 0
    return path


def test_a_still_preview_of_a_gltf_loads_no_trimesh_scipy_networkx_or_heat(linear_glb, tmp_path):
    code = (  # OpenGL imported first: the preview renders in this process, not a forked child
        "import json, sys\nimport OpenGL.GL\n"
        "from skin2gltf.cli import cli\n"  # cli.main, not main: that ends the process
        f"args = ['preview', {str(linear_glb)!r}, '-o', "
        f"{str(tmp_path / 's.png')!r}, '--size', '64x48', '-q']\n"
        "try:\n    cli.main(args, prog_name='skin2gltf')\nexcept SystemExit as e:\n"
        "    assert not e.code, e.code\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith(("
        + ", ".join(repr(m) for m in NOT_LOADED) + ")))))\n"
    )
    loaded = _python(code)
    assert (tmp_path / "s.png").stat().st_size > 0
    assert loaded == []


def test_pyrender_after_load_is_whole_pyrender():
    """What pyrender's users see after load(): ``import trimesh`` is the real one, a
    trimesh mesh converts (pyrender.mesh's trimesh answers from it), and the package's own
    names, the viewer's too, are there when asked for."""
    code = (
        "import json, sys\n"
        "from skin2gltf import offscreen\n"
        "pr = offscreen.load()\n"
        "import trimesh, pyrender\n"
        "real = type(sys.modules['trimesh']).__name__\n"
        "box = trimesh.creation.box()\n"
        "mesh = pr.Mesh.from_trimesh(box)\n"
        "print(json.dumps({'module': real, 'vertices': len(mesh.primitives[0].positions),\n"
        "  'viewer': pyrender.Viewer.__module__, 'same_scene': pyrender.Scene is\n"
        "  pr.Scene.__mro__[2], 'all': sorted(set(pyrender.__all__) - set(dir(pyrender)))}))\n"
    )
    seen = _python(code)
    assert seen == {"module": "module", "vertices": 8, "viewer": "pyrender.viewer",
                    "same_scene": True, "all": []}


def test_tree_scene_poses_and_removals_follow_the_node_tree():
    """The parent map answers what networkx did: a node's pose is its ancestors' matrices
    multiplied down from the root (checked against the products written out), and removing
    a node removes its subtree."""
    from skin2gltf import offscreen

    pr = offscreen.load()
    rng = np.random.default_rng(7)

    def frame() -> np.ndarray:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = q * np.sign(np.linalg.det(q)), rng.normal(size=3)
        return m

    a, b, c = frame(), frame(), frame()
    scene = pr.Scene()
    na = scene.add(pr.PerspectiveCamera(yfov=1.0), pose=a)
    nb = scene.add(pr.DirectionalLight(), pose=b, parent_node=na)
    nc = scene.add(pr.DirectionalLight(), pose=c, parent_node=nb)
    np.testing.assert_allclose(scene.get_pose(na), a, atol=1e-12)
    np.testing.assert_allclose(scene.get_pose(nc), a @ b @ c, atol=1e-12)
    scene.remove_node(nb)
    assert scene.nodes == {na} and scene.light_nodes == set()
    with pytest.raises(ValueError):
        scene.get_pose(nc)
    scene.clear()
    assert scene.nodes == set()


def test_add_at_places_a_node_as_a_pose_at_construction_does():
    from skin2gltf import offscreen

    pr = offscreen.load()
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    pose[:3, 3] = (1.0, 2.0, 3.0)
    scene = pr.Scene()
    node = offscreen.add_at(scene, pr.DirectionalLight(), pose)
    assert np.array_equal(scene.get_pose(node), pose)
    assert node in scene.directional_light_nodes
