"""The renderer in processes of its own (skin2gltf/render_process.py) renders what one process
renders.

A child is forked only from a process that has not imported OpenGL, so each check runs in a
fresh interpreter: the reference there is the in-process path (``render.render_frames``: each
frame rendered alone in a fresh context, which tests/test_render_stream.py ties to the
stream), run after the children are done; for the command, a fresh process that imported
OpenGL first, which renders in itself.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

from skin2gltf.cli import cli

SETUP = """
import json, os, sys
import numpy as np
from skin2gltf import render, render_process
from skin2gltf.generate import cylinder
from skin2gltf.preview import scene_arrays
rig = cylinder()
clip = rig.animations[0]
scene = render.PreviewScene(**scene_arrays(rig, clip, np.linspace(0.0, clip.duration, 7)))
SIZE = (64, 48)
render_process._spare_cpu = lambda: True  # one child even when the machine is busy
_cpus = render_process._cpus
render_process._cpus = lambda: 2  # children on a one-CPU runner too
"""


def _python(code: str, **env: str) -> dict:
    run_env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa", **env}
    out = subprocess.run([sys.executable, "-c", SETUP + code], capture_output=True, text=True,
                         env=run_env, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


FRAMES_BOTH_WAYS = """
mode, processes, indices = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
worker = render_process.start(SIZE, mode, processes=processes)
assert worker is not None
view = render._build_view(scene, "three-quarter", SIZE)
import time
time.sleep(float(sys.argv[4]))  # long enough, the children draw their small scene first
if "stale" in sys.argv[5]:  # another scene's normals sent ahead: not this job's
    worker.prefetch(scene.positions * [1.0, 2.0, 1.0], scene.faces, indices, mode)
if "ahead" in sys.argv[5]:
    worker.prefetch(scene.positions, scene.faces, indices, mode)
seen = []
got = list(worker.frames(scene, mode, view, SIZE, indices, lambda d, n: seen.append((d, n)),
                         True))
worker.close()
alone = [render.render_frames(scene, mode=mode, size=SIZE, frame_indices=[i])[0]
         for i in indices]
print(json.dumps({"equal": [bool(np.array_equal(a, b)) for a, b in zip(got, alone)],
                  "count": len(got), "progress": seen,
                  "moved": not np.array_equal(got[0], got[-1]),
                  "no_child_now": render_process.start(SIZE) is None}))
"""


@pytest.mark.parametrize(("mode", "processes", "wait", "normals"), [
    ("shaded", 1, 0.0, ""), ("shaded", 2, 0.0, ""), ("skeleton", 2, 0.0, ""),
    ("weights", 2, 0.0, "ahead"), ("shaded", 2, 4.0, "stale ahead"), ("skeleton", 1, 4.0, ""),
    ("wireframe", 2, 0.0, "ahead"), ("shaded", 1, 0.0, "stale")])
def test_frames_from_the_children_are_the_frames_rendered_in_one_process(mode, processes, wait,
                                                                         normals):
    """Asked at once, a child renders the job as soon as pyrender is imported; asked later,
    after drawing its small warm-up scene in the same context; with the vertex normals sent
    ahead, or another scene's (which it must not use)."""
    indices = [0, 3, 1, 6, 5]  # out of order: each child its share, taken back in order
    code = FRAMES_BOTH_WAYS.replace("sys.argv[1]", repr(mode)).replace(
        "int(sys.argv[2])", str(processes)).replace("sys.argv[3]", repr(json.dumps(indices))
                                                    ).replace("sys.argv[4]", repr(str(wait))
                                                              ).replace("sys.argv[5]",
                                                                        repr(normals))
    seen = _python(code)
    assert seen["count"] == len(indices)
    assert seen["equal"] == [True] * len(indices)
    assert seen["moved"]  # the frames differ, so a mixed-up order would show
    assert seen["progress"] == [[k, len(indices)] for k in range(1, len(indices) + 1)]
    assert seen["no_child_now"]  # OpenGL is imported here now: no child is forked


ERROR_BOTH_WAYS = """
worker = render_process.start(SIZE, "shaded", processes=int(sys.argv[1]))
view = render._build_view(scene, "three-quarter", SIZE)
try:
    list(worker.frames(scene, "shaded", view, SIZE, [0, 1, 2], None, True))
    child = None
except Exception as e:
    child = [type(e).__name__, str(e)]
worker.close()
try:
    render.warm_renderer(SIZE)
    here = None
except Exception as e:
    here = [type(e).__name__, str(e)]
try:
    os.waitpid(worker.pid, os.WNOHANG)
    reaped = False
except ChildProcessError:
    reaped = True
print(json.dumps({"child": child, "here": here, "reaped": reaped}))
"""


@pytest.mark.parametrize("processes", [1, 2])
def test_a_renderer_that_cannot_start_says_so_as_it_does_in_one_process(processes):
    seen = _python(ERROR_BOTH_WAYS.replace("int(sys.argv[1])", str(processes)),
                   PYOPENGL_PLATFORM="no-such-platform")
    assert seen["here"] is not None and seen["here"][0] == "RendererUnavailable"
    assert seen["child"] == seen["here"]
    assert seen["reaped"]


def test_one_child_only_beside_an_idle_cpu():
    seen = _python("render_process._spare_cpu = lambda: False\n"
                   "one = render_process.start(SIZE)\n"
                   "two = render_process.start(SIZE, processes=2)\n"
                   "print(json.dumps({'one': one is None, 'two': two is None}))\n"
                   "two.close()\n")
    assert seen == {"one": True, "two": False}


def test_no_child_once_opengl_is_imported():
    import OpenGL  # noqa: F401 - what the check looks for

    from skin2gltf import render_process

    assert render_process.start((64, 48)) is None


@pytest.fixture(scope="module")
def rigid_glb(tmp_path_factory):
    path = tmp_path_factory.mktemp("render_process") / "rigid.glb"
    assert CliRunner().invoke(cli, ["cylinder", "-o", str(path), "--weights", "rigid"]
                              ).exit_code == 0
    return path


@pytest.mark.parametrize("args", [["-o", "x.png", "--time", "1.5"],
                                  ["-o", "x.gif", "--end", "1", "--fps", "6"],
                                  ["-o", "x.png", "--sheet", "3x1", "--mode", "skeleton"],
                                  ["-o", "x.png", "--method", "lbs,dqs", "--time", "2"]])
def test_the_command_writes_the_bytes_it_writes_rendering_in_itself(rigid_glb, tmp_path, args):
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
    outputs = []
    forked = ("from skin2gltf import render_process\nrender_process._spare_cpu = lambda: True\n"
              "render_process._cpus = lambda: 2\n")
    for first in (forked, "import OpenGL.GL\n"):
        folder = tmp_path / ("forked" if first is forked else "in")
        folder.mkdir()
        argv = ["preview", str(rigid_glb), *args, "--size", "64x48", "-q"]
        code = (f"{first}import sys\nfrom skin2gltf.cli import main\n"
                f"sys.argv = ['skin2gltf', *{argv!r}]\nmain()\n")
        done = subprocess.run([sys.executable, "-c", code], cwd=folder, env=env,
                              capture_output=True, timeout=300)
        assert done.returncode == 0, done.stderr
        outputs.append(((folder / args[1]).read_bytes(), done.stdout, done.stderr))
    assert outputs[0] == outputs[1]


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs a process that may run on two CPUs, and to pin it to one")
def test_no_child_on_one_cpu():
    seen = _python("render_process._cpus = _cpus\n"
                   "os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
                   "one = render_process.start(SIZE)\n"
                   "os.sched_setaffinity(0, set(range(os.cpu_count())))\n"
                   "two = render_process.start(SIZE)\n"
                   "print(json.dumps({'one': one is None, 'two': two is None}))\n"
                   "two.close()\n")
    assert seen == {"one": True, "two": False}
