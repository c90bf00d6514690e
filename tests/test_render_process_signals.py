"""The render children end with the preview: a stop signal to the command while both
children of a movie are busy leaves neither behind, not even as a zombie, when the command
exits (the first child, told to end, kills and reaps the second; before, the first was killed
and the second was left to find its pipe closed)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork"),
              pytest.mark.xdist_group("render_process_signals")]

#: A movie long enough that the children are still rendering when the signal comes; the
#: children's pids printed as soon as both exist (the second is the first one's child).
MOVIE = """
import sys, time
from skin2gltf import render_process
render_process._spare_cpu = lambda: True
render_process._cpus = lambda: 2
start = render_process.start
def started(*a, **k):
    worker = start(*a, **k)
    first = worker.pid
    for _ in range(2000):
        try:
            with open(f"/proc/{first}/task/{first}/children") as f:
                kids = f.read().split()
        except OSError:
            kids = []
        if kids:
            break
        time.sleep(0.005)
    print("pids", first, *kids, flush=True)
    return worker
render_process.start = started
from skin2gltf.cli import main
sys.argv = ["skin2gltf", "preview", sys.argv[1], "-o", sys.argv[2], "--size", "320x240",
            "--end", "6", "--fps", "60", "-q"]
main()
"""


def _alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _exists(pid: int) -> bool:
    return os.path.exists(f"/proc/{pid}")


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux's /proc")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_leaves_no_render_child(tmp_path, signum):
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
    rig = tmp_path / "c.glb"
    subprocess.run([sys.executable, "-c", "from skin2gltf.cli import main; main()", "cylinder",
                    "-o", str(rig)], check=True, env=env, capture_output=True)
    out = tmp_path / "m.gif"
    proc = subprocess.Popen([sys.executable, "-c", MOVIE, str(rig), str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    line = proc.stdout.readline().split()
    assert line[:1] == ["pids"] and len(line) == 3, (line, proc.stderr.read())
    children = [int(p) for p in line[1:]]
    time.sleep(1.5)  # pyrender imported, frames being drawn
    assert all(_alive(p) for p in children)
    os.killpg(proc.pid, signum) if signum == signal.SIGINT else proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert err.count("Error:") == 1 and "Traceback" not in err, err
    assert not out.exists()
    # Reaped before the command exits: the first child ends and reaps the second when told to.
    assert not [p for p in children if _exists(p)], "a render child outlived the preview"


def _last_line_of(code: str) -> str:
    """The last line ``code`` prints, run in a fresh process that must end well."""
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()[-1]


def test_a_child_killed_under_the_preview_is_the_renderers_error():
    code = """
import os, signal, json
import numpy as np
from skin2gltf import render, render_process
render_process._spare_cpu = lambda: True
render_process._cpus = lambda: 2
worker = render_process.start((64, 48))
os.kill(worker.pid, signal.SIGKILL)
os.waitpid(worker.pid, 0)
try:
    for _ in range(64):  # until the pipe's buffer is full, if need be
        worker.prefetch(np.zeros((4, 3000, 3)), np.zeros((1, 3), int), [0, 1, 2, 3], "shaded")
    print(json.dumps("no error"))
except render.RendererUnavailable as e:
    print(json.dumps(str(e)))
"""
    assert "ended unexpectedly" in _last_line_of(code)


def test_a_preview_whose_renderer_died_says_so_in_one_line():
    code = """
import os, signal, json
from skin2gltf import preview, render_process
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
render_process._spare_cpu = lambda: True
render_process._cpus = lambda: 2
worker = preview.start_renderer(preview.MOVIE, (64, 48))
os.kill(worker.pid, signal.SIGKILL)
os.waitpid(worker.pid, 0)
try:
    preview.render_preview(cylinder(), preview.MOVIE, size=(64, 48), end=6.0, fps=40,
                           worker=worker)
    print(json.dumps("no error"))
except Skin2GltfError as e:
    print(json.dumps(str(e)))
"""
    assert "ended unexpectedly" in _last_line_of(code)
