"""An error carries the option it concerns as data; the command line names it by its own flag."""

from __future__ import annotations

import click
from click.testing import CliRunner

from skin2gltf import cli as cli_module
from skin2gltf.cli import cli, flag_for
from skin2gltf.errors import Skin2GltfError


def test_the_text_puts_place_flag_and_message_in_that_order() -> None:
    e = Skin2GltfError("0.5 is not a positive number", option="seconds_per_key", where="a.obj")
    assert str(e) == "a.obj: --seconds-per-key: 0.5 is not a positive number"
    assert e.text("--spk") == "a.obj: --spk: 0.5 is not a positive number"
    assert str(Skin2GltfError("plain")) == "plain"


def test_within_keeps_the_option_and_nests_the_places() -> None:
    e = Skin2GltfError("bad", option="fps", where="clip.bvh").within("side.json: 'fps'")
    assert (e.option, e.where, e.message) == ("fps", "side.json: 'fps': clip.bvh", "bad")
    assert str(e) == "side.json: 'fps': clip.bvh: --fps: bad"


def _command() -> click.Command:
    @click.command()
    @click.option("--scale", "--bvh-scale", "scale", type=float)
    @click.option("-o", "--output")
    def toy(scale: float, output: str) -> None:
        pass
    return toy


def test_the_flag_is_the_one_typed_else_the_long_one(monkeypatch) -> None:
    toy = _command()
    monkeypatch.setattr(cli_module, "_argv", ["--bvh-scale=2", "-o", "x"])
    assert flag_for("scale", toy) == "--bvh-scale"
    assert flag_for("output", toy) == "-o"
    monkeypatch.setattr(cli_module, "_argv", [])
    assert flag_for("scale", toy) == "--scale"
    assert flag_for("output", toy) == "--output"


def test_an_option_the_command_lacks_is_named_plainly(monkeypatch) -> None:
    monkeypatch.setattr(cli_module, "_argv", [])
    assert flag_for("seconds_per_key", _command()) == "seconds per key"
    assert flag_for(None, _command()) is None


def test_a_library_error_reaches_the_user_under_the_commands_flag(tmp_path) -> None:
    bvh = tmp_path / "a.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation "
                   "Zrotation\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\n"
                   "Frame Time: 0.1\n0 0 0\n")
    r = CliRunner().invoke(cli, ["convert", str(bvh), "-o", str(tmp_path / "a.glb"),
                                 "--scale", "-1"])
    assert r.exit_code == 2
    assert r.stderr == "Error: --scale: -1.0 is not a positive number\n"


def test_within_keeps_the_kind_of_error_and_its_attributes() -> None:
    class Special(Skin2GltfError):
        pass

    inner = Special("too big", option="fps")
    inner.detail = 7
    outer = inner.within("a.glb")
    assert isinstance(outer, Special) and outer.detail == 7
    assert str(outer) == "a.glb: --fps: too big" and outer.args == ("a.glb: --fps: too big",)
    assert str(inner) == "--fps: too big" and inner.where is None  # the inner one is unchanged
