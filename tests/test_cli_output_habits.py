"""Output-path habits of other tools, and --help as a new user reads it: ``-o FOLDER/`` writes
``FOLDER/<input name>.<default>``, ``-o -`` of convert and cylinder is GLB, a wrong suffix names
every allowed one, the help lists no blank rows, cut-off commands or options a command ignores,
and out-of-range option values are one Error: line, never a numpy warning."""

from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner

from skin2gltf.cli import cli

SMALL = ["--segments", "6", "--rings", "3"]


def run(*args, input=None):
    return CliRunner().invoke(cli, [str(a) for a in args], input=input)


@pytest.fixture(scope="module")
def glb(tmp_path_factory):
    p = tmp_path_factory.mktemp("habits") / "c.glb"
    assert run("cylinder", "-o", p, *SMALL, "-q").exit_code == 0
    return p


# --- -o FOLDER ---------------------------------------------------------------------------------

def test_a_folder_output_gets_the_input_name_and_the_default_extension(glb, tmp_path):
    r = run("cylinder", "-o", f"{tmp_path}/made/", *SMALL)  # missing, ending in /: created
    assert r.exit_code == 0, r.output
    assert (tmp_path / "made" / "cylinder.glb").read_bytes()[:4] == b"glTF"
    assert r.stderr == f"wrote {tmp_path}/made/cylinder.glb (" + \
        r.stderr.split("(", 1)[1]

    existing = tmp_path / "existing"
    existing.mkdir()
    for args, name in [(["convert", glb, "-o", existing], "c.glb"),
                       (["convert", glb, "-o", existing, "--format", "bvh"], "c.bvh"),
                       (["bake", glb, "-o", existing, "--fps", "2"], "c.npz"),
                       (["preview", glb, "-o", existing, "--size", "16x16"], "c.png")]:
        r = run(*args, "-q")
        assert r.exit_code == 0, r.output
        assert (existing / name).is_file(), (args, sorted(existing.iterdir()))

    r = run("convert", glb, "-o", f"{tmp_path}/split/", "--format", "gltf", "-q")
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "split" / "c.gltf").read_bytes())
    assert re.fullmatch(r"c\.[0-9a-f]{8}\.bin", doc["buffers"][0]["uri"])
    assert sorted(p.name for p in (tmp_path / "split").iterdir()) == sorted(
        ["c.gltf", doc["buffers"][0]["uri"]])


def test_a_folder_output_of_standard_input_asks_for_a_name(glb, tmp_path):
    r = run("convert", "-", "-o", f"{tmp_path}/", input=glb.read_bytes())
    assert r.exit_code == 2
    assert r.stderr == ("Error: Invalid value for '-o': a folder needs a file name for what is "
                        "read from standard input: give -o FOLDER/NAME.EXT\n")


# --- -o - and suffixes -------------------------------------------------------------------------

@pytest.mark.parametrize("args", [["cylinder", *SMALL], ["convert", "GLB"]])
def test_standard_output_defaults_to_glb(args, glb):
    r = run(*[glb if a == "GLB" else a for a in args], "-o", "-", "-q")
    assert r.exit_code == 0, r.stderr
    data = r.stdout_bytes
    assert data[:4] == b"glTF" and int.from_bytes(data[8:12], "little") == len(data)


def test_preview_on_standard_output_still_needs_a_format(glb):
    r = run("preview", glb, "-o", "-")
    assert r.stderr == "Error: -o: give --format (png, gif, mp4, html) for standard output (-o -)\n"


@pytest.mark.parametrize(("command", "allowed"), [
    (["cylinder"], ".glb or .gltf"),
    (["convert", "GLB"], ".glb, .gltf or .bvh"),
    (["bake", "GLB"], ".npz, .pc2, .mdd, .glb or .gltf"),
    (["preview", "GLB"], ".png, .gif, .mp4 or .html"),
])
def test_a_wrong_suffix_names_every_allowed_one(command, allowed, glb, tmp_path):
    out = tmp_path / "x.fbx"
    r = run(*[glb if a == "GLB" else a for a in command], "-o", out)
    assert r.exit_code == 2
    assert r.stderr == f"Error: -o: {out} must end in {allowed}\n"
    assert not out.exists()


# --- --help -------------------------------------------------------------------------------------

COMMANDS = sorted(cli.commands)


def test_the_command_list_is_not_cut_off():
    text = run("--help").output
    assert "..." not in text.split("Commands:")[1]
    for name in COMMANDS:
        first = cli.commands[name].help.split(". ")[0].split(".\n")[0]
        assert " ".join(first.split()) in " ".join(text.split()), name


@pytest.mark.parametrize("name", COMMANDS)
def test_help_has_no_blank_argument_rows(name):
    text = run(name, "--help").output
    for line in text.splitlines():
        assert not re.fullmatch(r"\s+[A-Z]+", line), (name, line)


def test_rotation_order_shows_choices_and_default_in_one_case():
    text = " ".join(run("convert", "--help").output.split())
    assert "--rotation-order [XYZ|XZY|YXZ|YZX|ZXY|ZYX]" in text and "[default: ZXY]" in text
    r = run("convert", "--help")
    assert "xyz" not in r.output
    assert run("convert", "--rotation-order", "zxy", "--help").exit_code == 0


def test_inspect_offers_no_motion_options():
    names = {o for p in cli.commands["inspect"].params for o in p.opts}
    assert not names & {"--motion", "--joint-map", "-o", "--output", "--fps", "--clip"}
    assert {"--scale", "--body"} <= names  # they apply to a BVH input
    text = run("inspect", "--help").output
    assert "--motion" not in text and "--joint-map" not in text


@pytest.mark.parametrize(("name", "says"), [
    ("cylinder", "gets cylinder.glb. '-' writes GLB to standard output"),
    ("convert", "gets the input's name with .glb. '-' writes GLB to standard output"),
    ("bake", "gets the input's name with .npz."),
    ("preview", "gets the input's name with .png."),
])
def test_help_says_what_a_folder_and_dash_get(name, says):
    assert says in " ".join(run(name, "--help").output.split())


# --- option values that would overflow ----------------------------------------------------------

@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("value", ["1e308", "0", "-1", "nan", "inf", "1e7"])
@pytest.mark.parametrize("command", [["cylinder", *SMALL], ["convert", "MONSTER"]])
def test_seconds_per_key_out_of_range_is_one_line(command, value, tmp_path):
    from helpers.paths import ROOT

    args = [ROOT / "fixtures" / "monster.obj" if a == "MONSTER" else a for a in command]
    r = run(*args, "-o", tmp_path / "x.glb", "--seconds-per-key", value)
    assert r.exit_code == 2
    assert r.stderr.startswith("Error: Invalid value for '--seconds-per-key': ")
    assert r.stderr.endswith("is not a time between keys: give seconds above 0 and at most "
                             "1e+06\n")
    assert not (tmp_path / "x.glb").exists()


EXTREMES = ["1e308", "-1e308", "1e-308", "0", "-1"]
SWEEP = [  # every float option of the commands, at extreme values
    ["cylinder", *SMALL, "-o", "OUT.glb", "--radius"],
    ["cylinder", *SMALL, "-o", "OUT.glb", "--length"],
    ["cylinder", *SMALL, "-o", "OUT.glb", "--seconds-per-key"],
    ["convert", "GLB", "-o", "OUT.glb", "--resample"],
    ["convert", "GLB", "-o", "OUT.glb", "--simplify"],
    ["convert", "GLB", "-o", "OUT.bvh", "--fps"],
    ["bake", "GLB", "-o", "OUT.npz", "--fps"],
    ["bake", "GLB", "-o", "OUT.npz", "--start"],
    ["bake", "GLB", "-o", "OUT.npz", "--end"],
    ["quality", "GLB", "--fps"],
    ["preview", "GLB", "-o", "OUT.png", "--size", "8x8", "--time"],
]


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("args", SWEEP, ids=lambda a: f"{a[0]}{a[-1]}")
def test_no_numpy_warning_reaches_the_user(args, glb, tmp_path):
    for value in EXTREMES:
        full = [glb if a == "GLB" else tmp_path / a[4:] if a.startswith("OUT.") else a
                for a in args]
        r = run(*full, value, "-q")
        assert r.exit_code in (0, 2), (value, r.exception, r.stderr)
        assert "Warning" not in r.stderr, (value, r.stderr)
