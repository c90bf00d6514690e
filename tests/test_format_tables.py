"""The command line reads its formats from the tables of :mod:`skin2gltf.io.formats` (and its
deformers from :data:`skin2gltf.deformers.METHODS`): a row added there is a format the commands
accept, list and use, with nothing else changed."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from skin2gltf import deformers
from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io import formats
from skin2gltf.io.stdio import output_suffix


def run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture()
def glb(tmp_path: Path) -> Path:
    out = tmp_path / "c.glb"
    assert run("cylinder", "-o", out, "--segments", "6", "--rings", "3").exit_code == 0
    return out


def _fake_writer(rig, path: Path, one_file: bool = False, **options) -> list[Path]:
    Path(path).write_text(f"a {type(rig).__name__}, options {sorted(options)}\n")
    return [Path(path)]


FAKE = formats.Format("Fake", (".fake",), _fake_writer, frozenset({"clip"}), "a test format")


def test_a_rig_writer_added_to_the_table_is_offered_checked_and_used(tmp_path, glb, monkeypatch):
    monkeypatch.setitem(formats.RIG_WRITERS, ".fake", FAKE)
    r = run("convert", glb, "-o", tmp_path / "out.fake")
    assert r.exit_code == 0, r.output
    # The row's function wrote it, given exactly the options the row takes.
    assert (tmp_path / "out.fake").read_text() == "a Rig, options ['clip']\n"
    r = run("convert", glb, "-o", tmp_path / "named", "--format", "fake")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "named").read_text() == "a Rig, options ['clip']\n"
    assert "--format glb|gltf|bvh|fake" in run("convert", "--help").output
    r = run("convert", glb, "-o", tmp_path / "out.txt")
    assert r.stderr == (f"Error: -o: {tmp_path / 'out.txt'} must end in .glb, .gltf, .bvh or "
                        ".fake\n")
    r = run("convert", glb, "-o", "-", "--format", "txt")
    assert r.stderr == ("Error: Invalid value for '--format': 'txt' is not one of 'glb', "
                        "'gltf', 'bvh', 'fake'.\n")


@pytest.mark.parametrize(("command", "table"), [
    ("convert", "RIG_WRITERS"), ("bake", "CACHE_WRITERS"), ("preview", "PREVIEW_WRITERS")])
def test_an_unknown_output_extension_lists_exactly_the_tables(tmp_path, glb, command, table):
    exts = list(getattr(formats, table))
    r = run(command, glb, "-o", tmp_path / "out.xyz")
    assert r.exit_code == 2
    listed = f"{', '.join(exts[:-1])} or {exts[-1]}"
    assert r.stderr == f"Error: -o: {tmp_path / 'out.xyz'} must end in {listed}\n"
    metavar = "|".join(e.lstrip(".") for e in exts)
    assert f"--format {metavar} " in run(command, "--help").output


def test_cylinder_offers_the_glTF_rows_only(tmp_path, monkeypatch):
    gltf_like = FAKE._replace(extensions=(".gltfx",), function=formats.RIG_WRITERS[".glb"].function)
    monkeypatch.setitem(formats.RIG_WRITERS, ".gltfx", gltf_like)
    monkeypatch.setitem(formats.RIG_WRITERS, ".fake", FAKE)
    r = run("cylinder", "-o", tmp_path / "c.fake")
    assert r.stderr == f"Error: -o: {tmp_path / 'c.fake'} must end in .glb, .gltf or .gltfx\n"


def test_the_method_choices_are_the_deformers_table(glb, monkeypatch):
    monkeypatch.setattr(deformers, "METHODS", ("lbs", "dqs", "cor", "new"))
    for command in ("bake", "quality"):
        assert "--method [lbs|dqs|cor|new]" in run(command, "--help").output
    r = run("quality", glb, "--method", "old")
    assert r.stderr == ("Error: Invalid value for '--method': 'old' is not one of 'lbs', "
                        "'dqs', 'cor', 'new'.\n")


def test_a_reader_added_to_the_table_reads_its_files_everywhere(tmp_path, monkeypatch):
    def read_fake(path, auto_weights, limits, allow_outside, **options):
        return cylinder(segments=6, rings=3)

    monkeypatch.setitem(formats.READERS, ".fake",
                        formats.Format("Fake", (".fake",), read_fake, frozenset(), "a test"))
    (tmp_path / "a.fake").write_text("anything\n")
    r = run("inspect", tmp_path / "a.fake", "--json")
    assert r.exit_code == 0, r.output
    (tmp_path / "a.txt").write_text("anything\n")
    r = run("inspect", tmp_path / "a.txt")
    assert r.stderr == (f"Error: {tmp_path / 'a.txt'}: unknown input type .txt; expected .obj, "
                        ".gltf, .glb, .bvh, .fake\n")
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    (src / "b.fake").write_text("anything\n")
    r = run("batch", src, dst)
    assert r.exit_code == 0, r.output
    assert (dst / "b.glb").read_bytes()[:4] == b"glTF"


def test_output_errors_carry_their_option_and_name_the_flag_typed(tmp_path, glb):
    with pytest.raises(Skin2GltfError) as e:
        output_suffix("x.foo", None, (".glb",))
    assert (e.value.option, e.value.message) == ("output", "x.foo must end in .glb")
    with pytest.raises(Skin2GltfError) as e:
        output_suffix("-", "png", (".glb",))
    assert (e.value.option, e.value.message) == ("format", "'png' is not one of glb")
    out = tmp_path / "x.foo"
    assert run("convert", glb, "--output", out).stderr == (
        f"Error: --output: {out} must end in .glb, .gltf or .bvh\n")
    assert run("convert", glb, "-o", out).stderr == (
        f"Error: -o: {out} must end in .glb, .gltf or .bvh\n")


def test_a_preview_writer_refuses_bad_input_with_the_tools_own_error(tmp_path):
    import numpy as np

    frame = np.zeros((2, 2, 3), np.uint8)
    with pytest.raises(Skin2GltfError) as e:
        formats.PREVIEW_WRITERS[".gif"].function(tmp_path / "a.gif", [frame], 0.0)
    assert (e.value.option, e.value.message) == ("fps", "0.0 is not a positive number")
    with pytest.raises(Skin2GltfError):
        formats.PREVIEW_WRITERS[".png"].function(tmp_path / "a.png", [frame[..., :2]], 1.0)
    assert list(tmp_path.iterdir()) == []
