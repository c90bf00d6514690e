"""Real faults during a write: a full disk (a file-size limit), signals at chosen points,
SIGKILL, two writers of one .gltf + .bin at once, FIFOs, sockets and devices as targets, and
outputs that are inputs of the same command.

Each runs the real command in a subprocess and asserts what the README's "Reliability" section
promises: the old output intact (byte for byte), no temporary left, one ``Error:`` line, and the
documented exit status (2 for an error, 128 + the signal's number for a signal).
"""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.oracles import validate
from helpers.paths import ROOT

from skin2gltf.io.atomic import HOST_TAG, STALL_ENV

MONSTER = ROOT / "fixtures" / "monster.obj"
SMALL = ["--segments", "6", "--rings", "3"]


def env(**extra: str) -> dict[str, str]:
    e = dict(os.environ, PYTHONPATH=str(ROOT), PYOPENGL_PLATFORM="osmesa",
             PYTHONDONTWRITEBYTECODE="1")
    e.pop(STALL_ENV, None)
    e.update(extra)
    return e


def limit_file_size(size: int):
    """A preexec_fn: a file-size limit of ``size`` bytes (``ulimit -f``), like a full disk."""
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return apply


def sk(*args, cwd: Path, fsize: int | None = None, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "skin2gltf.cli", *map(str, args)], cwd=cwd,
                          env=env(**extra), capture_output=True, text=True, timeout=300,
                          preexec_fn=limit_file_size(fsize) if fsize else None)


def here(*args, cwd: Path) -> None:
    """Run a command in this process (quicker) where no fault is wanted: an old output."""
    from click.testing import CliRunner

    from skin2gltf.cli import cli

    old = os.getcwd()
    os.chdir(cwd)
    try:
        r = CliRunner().invoke(cli, [*map(str, args), "-q"])
    finally:
        os.chdir(old)
    assert r.exit_code == 0, r.output


def start(*args, cwd: Path, stall: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "skin2gltf.cli", *map(str, args)], cwd=cwd,
                            env=env(**{STALL_ENV: stall}), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def one_error(r: subprocess.CompletedProcess | tuple, status: int) -> str:
    code, err = (r.returncode, r.stderr) if isinstance(r, subprocess.CompletedProcess) else r
    lines = err.splitlines()
    assert code == status, err
    assert len(lines) == 1 and lines[0].startswith("Error: "), err
    return lines[0]


def wait_for(test, what: str, seconds: float = 60.0) -> None:
    end = time.monotonic() + seconds
    while not test():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def referenced_bin(gltf: Path) -> Path:
    return gltf.parent / json.loads(gltf.read_bytes())["buffers"][0]["uri"]


# --- a full disk: the file-size limit ---------------------------------------------------------

WRITERS = {  # name: (arguments writing OLD, arguments writing a different, larger NEW)
    "glb": (["cylinder", "-o", "out.glb", *SMALL], ["cylinder", "-o", "out.glb"]),
    "gltf+bin": (["cylinder", "-o", "out.gltf", *SMALL], ["cylinder", "-o", "out.gltf"]),
    "bvh": (["convert", "c.glb", "-o", "out.bvh", "--fps", "2"],
            ["convert", "c.glb", "-o", "out.bvh", "--fps", "60"]),
    "npz": (["bake", "c.glb", "-o", "out.npz", "--fps", "2"],
            ["bake", "c.glb", "-o", "out.npz", "--fps", "30"]),
    "morph gltf": (["bake", "c.glb", "-o", "out.gltf", "--fps", "2"],
                   ["bake", "c.glb", "-o", "out.gltf", "--fps", "30"]),
    "png": (["preview", "c.glb", "-o", "out.png", "--size", "16x16"],
            ["preview", "c.glb", "-o", "out.png", "--size", "200x150"]),
    "gif": (["preview", "c.glb", "-o", "out.gif", "--size", "16x16", "--fps", "2"],
            ["preview", "c.glb", "-o", "out.gif", "--size", "120x90", "--fps", "8"]),
    "mp4": (["preview", "c.glb", "-o", "out.mp4", "--size", "16x16", "--fps", "2"],
            ["preview", "c.glb", "-o", "out.mp4", "--size", "160x120", "--fps", "12"]),
    "course triple": (["monster", "-o", "."], ["monster", "-o", "."]),
}


@pytest.mark.parametrize("kind", list(WRITERS))
def test_a_full_disk_keeps_the_old_output_and_says_one_line(kind, tmp_path):
    old_args, new_args = WRITERS[kind]
    here("cylinder", "-o", "c.glb", *SMALL, cwd=tmp_path)
    here(*old_args, cwd=tmp_path)
    if kind == "course triple":  # the same content again: make the old one recognisable
        for p in tmp_path.glob("monster.*"):
            p.write_bytes(p.read_bytes() + b"# old\n")
    before = snapshot(tmp_path)
    r = sk(*new_args, cwd=tmp_path, fsize=1024)
    line = one_error(r, 2)
    assert "cannot write" in line and "Traceback" not in r.stderr
    assert "file-size limit" in line, line
    assert snapshot(tmp_path) == before  # the old output, byte for byte; nothing else
    assert temporaries(tmp_path) == []


def test_the_ffmpeg_failure_is_reported_with_ffmpegs_words(tmp_path):
    """MP4: ffmpeg's own status decides; here ffmpeg is a stand-in that fails like a full
    disk, and the old movie stays."""
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\ncat > /dev/null\necho 'av_interleaved_write_frame(): No space "
                    "left on device' >&2\nexit 1\n")
    fake.chmod(0o755)
    here("cylinder", "-o", "c.glb", *SMALL, cwd=tmp_path)
    (tmp_path / "out.mp4").write_bytes(b"the old movie")
    r = sk("preview", "c.glb", "-o", "out.mp4", "--size", "32x24", "--fps", "2", cwd=tmp_path,
           IMAGEIO_FFMPEG_EXE=str(fake))
    assert one_error(r, 2) == ("Error: out.mp4: cannot write: ffmpeg failed (exit status 1): "
                               "av_interleaved_write_frame(): No space left on device")
    assert (tmp_path / "out.mp4").read_bytes() == b"the old movie"
    assert temporaries(tmp_path) == []


# --- signals at chosen points ----------------------------------------------------------------

@pytest.mark.parametrize(("signum", "status", "line"), [
    (signal.SIGTERM, 143, "Error: terminated by SIGTERM"),
    (signal.SIGINT, 130, "Error: interrupted"),
    (signal.SIGHUP, 129, "Error: terminated by SIGHUP"),
])
@pytest.mark.parametrize("name", ["out.gltf", "out.glb"])
def test_a_signal_mid_write_removes_the_temporaries(signum, status, line, name, tmp_path):
    here("cylinder", "-o", name, *SMALL, cwd=tmp_path)
    before = snapshot(tmp_path)
    p = start("cylinder", "-o", name, cwd=tmp_path, stall="fill")
    wait_for(lambda: temporaries(tmp_path), "the temporary file")
    p.send_signal(signum)
    out, err = p.communicate(timeout=60)
    assert one_error((p.returncode, err), status) == line
    assert out == ""
    assert snapshot(tmp_path) == before and temporaries(tmp_path) == []


def test_a_signal_between_the_renames_of_a_set_waits_for_the_set(tmp_path):
    """SIGTERM while a .gltf + .bin or a course triple is being renamed into place is held
    back until the set is whole: the folder has the whole new set, then the command exits 143."""
    here("cylinder", "-o", "out.gltf", *SMALL, cwd=tmp_path)
    old_bin = referenced_bin(tmp_path / "out.gltf")
    p = start("cylinder", "-o", "out.gltf", cwd=tmp_path, stall="commit")
    wait_for(lambda: len(list(tmp_path.glob("out.*.bin"))) == 2, "the new .bin in place")
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    one_error((p.returncode, err), 143)
    new_bin = referenced_bin(tmp_path / "out.gltf")
    assert new_bin != old_bin and new_bin.is_file() and not old_bin.exists()
    assert validate(tmp_path / "out.gltf")[0]["numErrors"] == 0
    assert temporaries(tmp_path) == []

    ref = tmp_path / "ref"
    ref.mkdir()
    here("monster", "-o", ref, cwd=tmp_path)
    course = tmp_path / "course"
    course.mkdir()
    for p_ in ref.iterdir():
        (course / p_.name).write_bytes(b"old " + p_.name.encode())
    obj = course / "monster.obj"
    first = obj.stat().st_ino
    p = start("monster", "-o", course, cwd=tmp_path, stall="commit")
    wait_for(lambda: obj.stat().st_ino != first, "the first file of the triple in place")
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    one_error((p.returncode, err), 143)
    assert snapshot(course) == snapshot(ref) and temporaries(course) == []


def test_a_killed_write_leaves_the_old_pair_and_the_next_run_clears_its_temporary(tmp_path):
    here("cylinder", "-o", "out.gltf", *SMALL, cwd=tmp_path)
    before = snapshot(tmp_path)
    p = start("cylinder", "-o", "out.gltf", cwd=tmp_path, stall="fill")
    wait_for(lambda: temporaries(tmp_path), "the temporary file")
    p.kill()
    p.wait(timeout=60)
    left = temporaries(tmp_path)
    assert [re.fullmatch(rf"\.out\.gltf\.{HOST_TAG}-{p.pid}-[0-9a-f]{{8}}\.bin\.part", n)
            is not None for n in left] == [True]  # named for its target and its process
    assert {k: v for k, v in snapshot(tmp_path).items() if not k.startswith(".")} == before
    assert validate(tmp_path / "out.gltf")[0]["numErrors"] == 0  # the old pair, whole

    r = sk("cylinder", "-o", "out.gltf", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert temporaries(tmp_path) == []
    assert sorted(snapshot(tmp_path)) == [referenced_bin(tmp_path / "out.gltf").name, "out.gltf"]


def test_a_temporary_of_a_live_writer_is_kept(tmp_path):
    other = subprocess.Popen(["sleep", "60"])
    try:
        live = tmp_path / f".out.glb.{HOST_TAG}-{other.pid}-0123abcd.part"
        live.write_bytes(b"being written")
        foreign = tmp_path / ".out.glb.ffff-1-0123abcd.part"  # another host's: not judged
        foreign.write_bytes(b"x")
        assert sk("cylinder", "-o", "out.glb", *SMALL, "-q", cwd=tmp_path).returncode == 0
        assert live.read_bytes() == b"being written" and foreign.exists()
    finally:
        other.kill()
        other.wait()


# --- two writers of one .gltf + .bin ----------------------------------------------------------

def test_two_writers_of_one_gltf_never_leave_a_mixed_pair(tmp_path):
    """Both hold between their two renames (stall=commit), so without the folder lock their
    renames interleave; every pair that results must be one writer's whole."""
    for loop in range(3):
        a = start("cylinder", "-o", "out.gltf", "--rings", "3", cwd=tmp_path, stall="commit")
        b = start("cylinder", "-o", "out.gltf", "--rings", "9", cwd=tmp_path, stall="commit")
        for p in (a, b):
            _, err = p.communicate(timeout=120)
            assert p.returncode == 0, err
        doc = json.loads((tmp_path / "out.gltf").read_bytes())
        data = referenced_bin(tmp_path / "out.gltf")
        assert data.stat().st_size == doc["buffers"][0]["byteLength"], loop
        report = validate(tmp_path / "out.gltf")[0]
        assert report["numErrors"] == 0, report["messages"][:3]
        assert sorted(snapshot(tmp_path)) == [data.name, "out.gltf"]  # the loser's .bin removed


# --- targets that are not regular files, and outputs that are inputs -------------------------

def test_a_fifo_target_is_refused_at_once(tmp_path):
    fifo = tmp_path / "out.glb"
    os.mkfifo(fifo)
    r = sk("cylinder", "-o", fifo, *SMALL, cwd=tmp_path)  # the timeout catches a block
    assert one_error(r, 2) == (f"Error: {fifo}: cannot write: it is a FIFO (named pipe), not a "
                               "regular file (only regular files are written or replaced); give "
                               "-o - to write to a pipe")
    assert stat.S_ISFIFO(fifo.stat().st_mode) and temporaries(tmp_path) == []


def test_a_socket_target_is_refused(tmp_path):
    path = tmp_path / "out.glb"
    s = socket.socket(socket.AF_UNIX)
    try:
        s.bind(str(path))
        r = sk("cylinder", "-o", path, *SMALL, cwd=tmp_path)
        assert "it is a socket, not a regular file" in one_error(r, 2)
        assert stat.S_ISSOCK(path.stat().st_mode)
    finally:
        s.close()


@pytest.mark.skipif(os.geteuid() != 0, reason="mknod of a device node needs root")
def test_a_device_target_is_never_replaced(tmp_path):
    dev = tmp_path / "zero.glb"
    os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 5))  # what /dev/zero is
    r = sk("cylinder", "-o", dev, *SMALL, cwd=tmp_path)
    assert "it is a character device, not a regular file" in one_error(r, 2)
    st = dev.stat()
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == os.makedev(1, 5)
    assert temporaries(tmp_path) == []


def test_the_null_device_is_a_sink(tmp_path):
    before = os.stat(os.devnull)
    r = sk("cylinder", "-o", os.devnull, *SMALL, cwd=tmp_path)
    assert r.returncode == 0 and r.stderr.startswith(f"wrote {os.devnull} ("), r.stderr
    r = sk("cylinder", "-o", os.devnull, "--format", "gltf", *SMALL, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    after = os.stat(os.devnull)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev
    assert after.st_ino == before.st_ino


def test_an_input_is_never_the_output(tmp_path):
    here("cylinder", "-o", "rig.glb", *SMALL, cwd=tmp_path)
    os.link(tmp_path / "rig.glb", tmp_path / "hard.glb")
    (tmp_path / "soft.glb").symlink_to("rig.glb")
    before = snapshot(tmp_path)
    r = sk("bake", "rig.glb", "-o", "rig.glb", cwd=tmp_path)
    assert one_error(r, 2) == ("Error: rig.glb: cannot write: it is an input of this command; "
                               "give another output name")
    for other in ("hard.glb", "soft.glb"):  # the same file by another name
        r = sk("convert", "rig.glb", "-o", other, cwd=tmp_path)
        assert one_error(r, 2) == (f"Error: {other}: cannot write: it is an input of this "
                                   "command (rig.glb); give another output name")
    assert snapshot(tmp_path) == before


def test_the_texture_a_preview_read_is_not_its_output(tmp_path):
    for p in MONSTER.parent.glob("monster.*"):
        (tmp_path / p.name).write_bytes(p.read_bytes())
    from PIL import Image

    Image.new("RGB", (4, 4), (200, 30, 30)).save(tmp_path / "monster.png")  # RIG.png: read
    texture = (tmp_path / "monster.png").read_bytes()
    r = sk("preview", "monster.obj", "-o", "monster.png", "--size", "32x24", cwd=tmp_path)
    assert "monster.png: cannot write: it is an input of this command" in one_error(r, 2)
    here("convert", "monster.obj", "-o", "monster.skeleton.glb", cwd=tmp_path)  # a new name
    r = sk("convert", "monster.obj", "-o", "monster.animations", "--format", "glb",
           cwd=tmp_path)
    assert "monster.animations: cannot write: it is an input" in one_error(r, 2)
    assert (tmp_path / "monster.png").read_bytes() == texture
    assert temporaries(tmp_path) == []


def test_an_older_buffer_that_is_an_input_is_not_removed(tmp_path):
    """Buffers of earlier writes of a .gltf are removed after a new pair is in place, but not
    one the command read (here another .gltf's, of the same naming)."""
    here("cylinder", "-o", "a.gltf", *SMALL, cwd=tmp_path)
    (tmp_path / "a.gltf").rename(tmp_path / "rig.gltf")  # rig.gltf names a.<hash8>.bin
    used = referenced_bin(tmp_path / "rig.gltf")
    here("convert", "rig.gltf", "-o", "a.gltf", "--max-influences", "1", cwd=tmp_path)
    assert used.is_file() and referenced_bin(tmp_path / "a.gltf") != used
    assert validate(tmp_path / "rig.gltf")[0]["numErrors"] == 0


def test_inputs_are_protected_for_their_command_only(tmp_path):
    from skin2gltf.io.atomic import write_atomic

    here("cylinder", "-o", "p.glb", *SMALL, cwd=tmp_path)
    here("convert", "p.glb", "-o", "q.glb", cwd=tmp_path)  # p.glb was this command's input
    write_atomic(tmp_path / "p.glb", lambda f: f.write(b"a library write after it"))
    assert (tmp_path / "p.glb").read_bytes() == b"a library write after it"
