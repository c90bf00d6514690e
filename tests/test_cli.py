"""The command line as scripts see it: exit codes, one Error: line, no partial output."""

import click
import pytest
from click.testing import CliRunner

from skin2gltf import __version__
from skin2gltf.cli import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_every_command_has_help_text():
    assert run("--help").exit_code == 0
    for name, command in cli.commands.items():
        assert command.help and command.help.strip(), name
        r = run(name, "--help")
        assert r.exit_code == 0 and "Usage:" in r.output, name
        for p in command.params:
            if isinstance(p, click.Option) and p.name not in ("help",):
                assert p.help, f"{name} --{p.name} has no help"


def test_version():
    r = run("--version")
    assert r.exit_code == 0 and __version__ in r.output


def assert_fails(r, *needles):
    assert r.exit_code == 2, r.output
    err = r.stderr
    assert "Traceback" not in err
    assert r.exception is None or isinstance(r.exception, SystemExit)
    lines = err.splitlines()  # exactly one line, the Error: line
    assert lines and lines[0].startswith("Error: "), err
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize(
    "args,needles",
    [
        (["--radius", "-1"], ["--radius", "-1"]),
        (["--length", "nan"], ["--length"]),
        (["--segments", "2"], ["--segments", "2"]),
        (["--rings", "x"], ["--rings", "x"]),
        (["--angles", "0,abc"], ["--angles", "0,abc"]),
        (["--weights", "soft"], ["--weights", "soft"]),
        (["--playback", "bounce"], ["--playback", "bounce"]),
        (["--seconds-per-key", "0"], ["--seconds-per-key"]),
    ],
)
def test_cylinder_bad_options(tmp_path, args, needles):
    out = tmp_path / "c.glb"
    assert_fails(run("cylinder", "-o", out, *args), *needles)
    assert list(tmp_path.iterdir()) == []


def test_missing_output_folders_are_created_and_removed_again_on_failure(tmp_path):
    r = run("cylinder", "-o", tmp_path / "new" / "deeper" / "c.glb", "-q")
    assert r.exit_code == 0 and (tmp_path / "new" / "deeper" / "c.glb").is_file()
    assert_fails(run("cylinder", "-o", tmp_path / "nope" / "c.glb", "--radius", "-1"), "--radius")
    assert_fails(run("convert", tmp_path / "missing.obj", "-o", tmp_path / "a" / "b" / "c.glb"),
                 "missing.obj")
    assert_fails(run("cylinder", "-o", tmp_path / "c.fbx"), "c.fbx", ".glb")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new"]
    (tmp_path / "file").write_text("x")
    assert_fails(run("cylinder", "-o", tmp_path / "file" / "c.glb"), "file")


def test_missing_and_unreadable_inputs(tmp_path):
    out = tmp_path / "out.glb"
    assert_fails(run("convert", tmp_path / "missing.glb", "-o", out), "missing.glb")
    garbage = tmp_path / "garbage.glb"
    garbage.write_bytes(b"\x00\x01 not json")
    assert_fails(run("convert", garbage, "-o", out), "garbage.glb")
    assert_fails(run("bake", garbage, "-o", tmp_path / "x.npz"), "garbage.glb")
    assert_fails(run("inspect", garbage), "garbage.glb")
    text = tmp_path / "rig.txt"
    text.write_text("hello")
    assert_fails(run("convert", text, "-o", out), "rig.txt", "unknown input type")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["garbage.glb", "rig.txt"]


def test_course_options_are_refused_for_gltf(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    assert_fails(run("convert", glb, "-o", tmp_path / "d.glb", "--playback", "once"),
                 "--playback", ".obj")
    assert not (tmp_path / "d.glb").exists()


def test_bake_bad_options(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    for args, needle in [(["--fps", "0"], "--fps"), (["--start", "-1"], "--start"),
                         (["--start", "3", "--end", "2"], "--end"),
                         (["--clip", "walk"], "walk")]:
        assert_fails(run("bake", glb, "-o", tmp_path / "b.npz", *args), needle)
    assert_fails(run("bake", glb, "-o", tmp_path / "b.xyz"), "b.xyz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.glb"]


def test_inspect_reports_rules_broken(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb, "--weights", "rigid").exit_code == 0
    r = run("inspect", glb, "--json")
    assert r.exit_code == 0
    import json

    info = json.loads(r.stdout)
    assert [j["name"] for j in info["joints"]] == ["joint_0", "joint_1", "joint_2"]
    assert [j["parent"] for j in info["joints"]] == [-1, 0, 1]
    assert info["vertices"] == 458 and info["triangles"] == 816
    assert info["max_influences"] == 1
    assert info["clips"][0]["duration"] == 6.0 and info["clips"][0]["keys"] == 7
    assert info["problems"] == []
    text = run("inspect", glb)
    assert text.exit_code == 0 and "458 vertices" in text.stdout


def test_absurd_amounts_of_work_are_refused(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    assert_fails(run("bake", glb, "-o", tmp_path / "b.npz", "--fps", "1e9"), "--fps")
    assert_fails(run("quality", glb, "--fps", "1e9"), "--fps")
    assert_fails(run("preview", glb, "-o", tmp_path / "p.png", "--sheet", "200x200"), "--sheet")
    assert_fails(run("preview", glb, "-o", tmp_path / "p.gif", "--fps", "1e-9"), "--fps")
    assert_fails(run("preview", glb, "-o", tmp_path / "p.gif", "--fps", "5000"), "--fps")
    assert_fails(run("preview", glb, "-o", tmp_path / "p.mp4", "--size", "63x47"), "--size")
    assert_fails(run("cylinder", "-o", tmp_path / "d.glb", "--segments", "100000000"),
                 "--segments")
    assert_fails(run("cylinder", "-o", tmp_path / "d.glb", "--radius", "1e300"), "float32")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.glb"]


def test_monster_into_a_path_that_cannot_be_a_folder(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert_fails(run("monster", "-o", f / "sub"), "file.txt")


def test_singular_and_plural_option_messages(tmp_path):
    glb = tmp_path / "c.glb"
    assert run("cylinder", "-o", glb).exit_code == 0
    assert_fails(run("convert", glb, "-o", tmp_path / "d.glb", "--up", "z"),
                 "--up applies to .bvh and .obj input only")
    assert_fails(run("convert", glb, "-o", tmp_path / "d.glb", "--up", "z", "--playback", "once"),
                 "apply to .obj input only")
