"""``batch`` names a rig's error by what the user gave: the flag typed (``--bvh-scale`` or
``--scale``) for an option of the run, the sidecar's key for an option a sidecar set."""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from skin2gltf import cli as cli_module
from skin2gltf.cli import OLD_NAME_OF, cli, flag_for

BVH = ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
       " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n")


@pytest.fixture()
def src(tmp_path: Path) -> Path:
    folder = tmp_path / "src"
    folder.mkdir()
    (folder / "a.bvh").write_text(BVH)
    return folder


def batch(src: Path, *args: str):
    return CliRunner().invoke(cli, ["batch", str(src), str(src.parent / "dst"), *args])


@pytest.mark.parametrize("flag", ["--bvh-scale", "--scale"])
def test_a_rigs_error_names_the_flag_the_user_typed(src, flag):
    r = batch(src, flag, "-1")
    assert r.exit_code == 1
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("Error:")]
    assert errors == [f"Error: {src / 'a.bvh'}: {flag}: -1.0 is not a positive number"]


def test_a_rigs_error_about_a_sidecar_option_names_the_sidecars_key(src):
    (src / "a.skin2gltf.json").write_text('{"scale": -2}')
    r = batch(src, "--scale", "3")
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("Error:")]
    assert errors == [f"Error: {src / 'a.skin2gltf.json'}: 'scale': -2.0 is not a positive "
                      "number"]


def test_an_old_name_counts_as_the_options_flag(monkeypatch):
    @click.command()
    @click.option("--scale", type=float)
    @click.option("--old-scale", "old", type=float)
    def toy(scale: float, old: float) -> None:
        pass

    setattr(toy.params[1], OLD_NAME_OF, "scale")  # as batch marks --bvh-scale
    monkeypatch.setattr(cli_module, "_argv", ["--old-scale", "2"])
    assert flag_for("scale", toy) == "--old-scale"
    monkeypatch.setattr(cli_module, "_argv", ["--scale", "2"])
    assert flag_for("scale", toy) == "--scale"
    monkeypatch.setattr(cli_module, "_argv", [])
    assert flag_for("scale", toy) == "--scale"
    assert flag_for("old", toy) == "--old-scale"


def test_an_option_is_found_by_its_flag_when_its_parameter_has_another_name(monkeypatch):
    @click.command()
    @click.option("--method", "methods")
    def toy(methods: str) -> None:
        pass

    monkeypatch.setattr(cli_module, "_argv", [])
    assert flag_for("method", toy) == "--method"
    assert flag_for("methods", toy) == "--method"
    assert flag_for("shard", toy) == "shard"
