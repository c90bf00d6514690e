"""The console entry point ends the process without Python's teardown (``cli._end``): what
the command printed still arrives whole, the ``atexit`` handlers still run, the exit status is
the command's, and a thread still running is waited for as by an ordinary exit."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from helpers.paths import ROOT


def _buffered() -> dict[str, str]:
    """This environment with the standard streams buffered (as they are on a pipe unless
    PYTHONUNBUFFERED says otherwise), so that what is not flushed would be lost."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env=_buffered())


def test_buffered_output_and_atexit_handlers_come_out_with_the_status():
    done = _python("import atexit\nfrom skin2gltf.cli import _end\n"
                   "atexit.register(lambda: print('atexit ran'))\n"
                   "print('buffered', end='')\n_end(3)\n")
    assert (done.returncode, done.stdout) == (3, "bufferedatexit ran\n")


def test_a_message_is_printed_and_exits_1_as_system_exit_does():
    done = _python("from skin2gltf.cli import _end\n_end('no such thing')\n")
    assert (done.returncode, done.stderr) == (1, "no such thing\n")


def test_a_running_thread_is_waited_for():
    done = _python("import threading, time\nfrom skin2gltf.cli import _end\n"
                   "def late():\n    time.sleep(0.3)\n    print('thread done', flush=True)\n"
                   "threading.Thread(target=late).start()\n_end(5)\n")
    assert (done.returncode, done.stdout) == (5, "thread done\n")


@pytest.mark.parametrize("args, status", [(["--version"], 0), (["convert", "/no/such.obj"], 2)])
def test_the_commands_status_and_words(args, status):
    done = _python(f"from skin2gltf.cli import main\nimport sys\nsys.argv[1:] = {args!r}\n"
                   "main()\n")
    assert done.returncode == status
    assert ("version" in done.stdout) if status == 0 else done.stderr.startswith("Error: ")


def test_a_large_output_through_a_pipe_arrives_whole():
    """A GLB of the monster written to standard output (close to a megabyte, far more than a
    pipe holds) arrives whole: its header's length is its length."""
    monster = str(ROOT / "fixtures" / "monster.obj")
    done = subprocess.run([sys.executable, "-c", "from skin2gltf.cli import main\nimport sys\n"
                           f"sys.argv[1:] = ['convert', {monster!r}, '-o', '-', '--format', "
                           "'glb', '-q']\nmain()\n"], capture_output=True, timeout=120,
                          env=_buffered())
    assert done.returncode == 0, done.stderr
    data = done.stdout
    assert len(data) > 1 << 19 and data[:4] == b"glTF"
    assert int.from_bytes(data[8:12], "little") == len(data)
