"""The rough edges of the command line: '-' for standard input and output, -q/-v on every
command, usage errors as one line, --max-influences 1 to 8."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.arrays import read_npz
from helpers.course import TREE, file_weights, reference, write_rig
from helpers.gltf_raw import Raw
from helpers.oracles import assert_valid, replay

from skin2gltf.cli import cli

SK = [sys.executable, "-m", "skin2gltf.cli"]


def run(*args, input=None):
    return CliRunner().invoke(cli, [str(a) for a in args], input=input)


@pytest.fixture(scope="module")
def glb(tmp_path_factory):
    p = tmp_path_factory.mktemp("edges") / "c.glb"
    assert run("cylinder", "-o", p, "--segments", "6", "--rings", "3", "-q").exit_code == 0
    return p


def test_cat_glb_into_inspect_dash(glb):
    """A real pipe: `cat c.glb | skin2gltf inspect -` describes the rig, as with its path."""
    piped = subprocess.run([*SK, "inspect", "-", "--json"], input=glb.read_bytes(),
                           capture_output=True, timeout=120)
    assert piped.returncode == 0, piped.stderr
    direct = run("inspect", glb, "--json")
    a, b = json.loads(piped.stdout), json.loads(direct.stdout)
    assert a.pop("name") == "stdin" and b.pop("name") == "c"  # a stream has no file name
    assert a == b
    assert '"vertices": 32' in direct.stdout  # 3 rings of 6 and two capped ends of 7


def test_convert_to_standard_output_equals_the_file(glb, tmp_path):
    out = tmp_path / "out.glb"
    assert run("convert", glb, "-o", out, "-q").exit_code == 0
    piped = subprocess.run([*SK, "convert", str(glb), "-o", "-", "--format", "glb"],
                           capture_output=True, timeout=120)
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout == out.read_bytes()
    assert piped.stderr.decode().splitlines() == [
        f"wrote standard output ({out.stat().st_size:,} bytes)"]
    # A .gltf to standard output is one file: its buffer is embedded.
    r = run("convert", "-", "-o", "-", "--format", "gltf", input=glb.read_bytes())
    assert r.exit_code == 0, r.stderr
    (tmp_path / "piped.gltf").write_bytes(r.stdout_bytes)
    assert Raw(tmp_path / "piped.gltf").json["buffers"][0]["uri"].startswith("data:")
    assert_valid(tmp_path / "piped.gltf")


def test_stdin_gltf_must_embed_and_garbage_is_named_dash(glb, tmp_path):
    r = run("convert", glb, "-o", tmp_path / "split.gltf", "-q")
    assert r.exit_code == 0
    r = run("inspect", "-", input=(tmp_path / "split.gltf").read_bytes())
    assert r.exit_code == 2
    (bin_file,) = tmp_path.glob("split.*.bin")  # named by its content
    assert r.stderr.splitlines() == [
        f"Error: -: /buffers/0/uri: '{bin_file.name}' is a separate file; a .gltf on standard "
        "input "
        "must embed its buffers (data: URIs), or give the file's path"]
    r = run("inspect", "-", input=b"v 0 0 0\n")
    assert r.exit_code == 2 and r.stderr.startswith("Error: -: standard input is neither")
    r = run("inspect", "-", input=b"glTF\x02\x00\x00\x00")
    assert r.exit_code == 2 and r.stderr.startswith("Error: -: ")
    assert len(r.stderr.splitlines()) == 1 and "skin2gltf-stdin" not in r.stderr
    r = run("bake", glb, "-o", "-")  # convert and cylinder write GLB there
    assert r.exit_code == 2 and r.stderr.splitlines() == [
        "Error: -o: give --format (npz, pc2, mdd, glb, gltf) for standard output (-o -)"]
    r = run("convert", glb, "-o", tmp_path / "noext", "--format", "glb", "-q")
    assert r.exit_code == 0 and (tmp_path / "noext").read_bytes()[:4] == b"glTF"
    r = run("convert", glb, "-o", tmp_path / "x.glb", "--format", "gltf")
    assert r.exit_code == 2 and "--format: gltf does not match" in r.stderr


def test_preview_and_bake_to_standard_output(glb, tmp_path):
    r = run("preview", glb, "-o", "-", "--format", "png", "--size", "32x32", "-q")
    assert r.exit_code == 0 and r.stdout_bytes[:8] == b"\x89PNG\r\n\x1a\n"
    r = run("bake", glb, "-o", "-", "--format", "npz", "--fps", "1", "-q")
    assert r.exit_code == 0 and r.stdout_bytes[:2] == b"PK"
    (tmp_path / "b.npz").write_bytes(r.stdout_bytes)
    assert read_npz(tmp_path / "b.npz")["positions"].shape == (7, 32, 3)


def commands_with_args(tmp, glb):
    return {
        "cylinder": ["-o", tmp / "c.glb"],
        "convert": [glb, "-o", tmp / "d.glb"],
        "bake": [glb, "-o", tmp / "e.npz", "--fps", "1"],
        "inspect": [glb],
        "quality": [glb, "--fps", "1"],
        "monster": ["-o", tmp / "m"],
        "preview": [glb, "-o", tmp / "p.png", "--size", "32x32"],
        "batch": [tmp / "m", tmp / "batch"],
    }


def test_every_command_accepts_q_and_v(glb, tmp_path):
    cases = commands_with_args(tmp_path, glb)
    assert set(cases) == set(cli.commands), "a new command needs a case here"
    for name, args in cases.items():
        quiet = run(name, *args, "-q")
        assert quiet.exit_code == 0, (name, quiet.output)
        assert quiet.stderr == "", (name, quiet.stderr)  # no "wrote", no summary
        loud = run(name, *args, "--verbose")
        assert loud.exit_code == 0, (name, loud.output)
        assert quiet.stdout == loud.stdout, name  # the command's own output is the same
    loud = run("convert", glb, "-o", tmp_path / "v.glb", "-v")
    first = loud.stderr.splitlines()[0]
    assert first.startswith(f"read {glb}: 3 joints, 32 vertices, clip 'bend' 6 s")
    r = run("inspect", glb, "-q", "-v")
    assert r.exit_code == 2 and r.stderr.splitlines() == [
        "Error: -q/--quiet and -v/--verbose: give one or the other"]


@pytest.mark.parametrize(("args", "line"), [
    (["preview", "x.glb", "--fpx", "3"],
     "Error: No such option '--fpx'. (Did you mean one of: '--fps', '--up'?)"),
    (["prevew"], "Error: No such command 'prevew'. Did you mean 'preview'?"),
    (["convert"], "Error: Missing argument 'INPUT'."),
    (["convert", "{glb}"], "Error: Missing option '-o' / '--output'."),
    (["convert", "{glb}", "-o", "x.glb", "--max-influences", "9"],
     "Error: Invalid value for '--max-influences': 9 is not in the range 1<=x<=8."),
    (["batch", "{glb}", "out"],
     "Error: Invalid value for 'SRC': Directory '{glb}' is a file."),
    (["monster", "-o", "-"], "Error: Invalid value for '-o' / '--output': '-' (standard "
     "output) holds one file; this writes several into a folder"),
])
def test_usage_errors_are_one_line_exit_2(glb, tmp_path, args, line):
    args = [a.replace("{glb}", str(glb)) for a in args]
    r = run(*args)
    assert r.exit_code == 2
    assert r.stderr.splitlines() == [line.replace("{glb}", str(glb))]
    assert r.stdout == ""


@pytest.mark.parametrize("n", range(1, 9))
def test_max_influences_1_to_8(tmp_path, n):
    obj = write_rig(tmp_path, "six", TREE, pairs=8, nonzero=8, seed=n)
    out = tmp_path / "six.glb"
    r = run("convert", obj, "-o", out, "--max-influences", str(n), "-q")
    assert r.exit_code == 0, r.output
    assert_valid(out)
    raw = Raw(out)
    attrs = raw.json["meshes"][0]["primitives"][0]["attributes"]
    assert ("JOINTS_1" in attrs) == ("WEIGHTS_1" in attrs) == (n > 4)
    w = np.hstack([raw.accessor(attrs[k]) for k in ("WEIGHTS_0", "WEIGHTS_1") if k in attrs])
    assert w.shape[1] == (8 if n > 4 else 4)
    assert np.all(np.count_nonzero(w, axis=1) == n)  # every vertex has 8 joints to choose from
    assert np.all(w[:, n:] == 0)
    # The file holds each vertex's n heaviest joints, renormalised: a reference from the sk
    # lines' text (the joints are the skeleton's lines, which are the skin's joints in order).
    _, dense = file_weights(obj, len(TREE))
    ref_j = np.argsort(-dense, axis=1, kind="stable")[:, :n]
    ref_w = np.take_along_axis(dense, ref_j, axis=1)
    ref_w /= ref_w.sum(axis=1, keepdims=True)
    j = np.hstack([raw.accessor(attrs[k]) for k in ("JOINTS_0", "JOINTS_1") if k in attrs])
    assert np.array_equal(j[:, :n], ref_j)
    assert np.allclose(w[:, :n], ref_w, atol=1e-6)
    if n <= 4:  # three.js skins with JOINTS_0/WEIGHTS_0 only
        times = np.linspace(0, 5, 6)
        ours = reference(obj, times, up="z", influences=n)
        theirs = replay(out, times)["meshes"][0]["positions"]
        assert np.abs(ours - theirs).max() <= 1e-5 * np.ptp(ours, axis=(0, 1)).max()


def test_help_groups_the_course_only_options():
    text = run("convert", "--help").stdout
    options, course = text.split("Course input (these apply to .obj input only):")
    course, general = course.split("General:")
    for name in ("--skeleton", "--animations", "--up", "--seconds-per-key", "--playback",
                 "--interpolation", "--root-motion"):
        assert name in course and name not in options, name
    assert "--max-influences" in options and "--max-influences" not in course
    assert "-q, --quiet" in general and "-h, --help" in general
    assert "Course input" not in run("cylinder", "--help").stdout


def in_terminal(args: list[str]) -> str:
    """What a command prints in a pseudo-terminal (script(1)), stdout and stderr together."""
    r = subprocess.run(["script", "-qec", " ".join(args), "/dev/null"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout
    return r.stdout


@pytest.mark.skipif(not shutil.which("script"), reason="needs script(1) for a terminal")
@pytest.mark.parametrize(("command", "name", "label", "options"), [
    ("preview", "p.gif", "rendering", ["--fps", "2", "--size", "32x32"]),
    ("bake", "b.pc2", "baking", ["--fps", "12"]),
])
def test_progress_bar_on_a_terminal_only(glb, tmp_path, command, name, label, options):
    """In a pseudo-terminal the command shows its bar, unless -q; in a pipe never."""
    out = tmp_path / name
    cmd = [*SK, command, str(glb), "-o", str(out), *options]
    shown = in_terminal(cmd)
    assert label in shown and "100%" in shown
    # The bar is done before the file is reported, on a line of its own.
    assert shown.rstrip().splitlines()[-1] == f"wrote {out} ({out.stat().st_size:,} bytes)"
    assert label not in in_terminal([*cmd, "-q"])
    piped = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0
    assert piped.stderr.splitlines() == [f"wrote {out} ({out.stat().st_size:,} bytes)"]
