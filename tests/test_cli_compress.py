"""``convert --compress`` on the command line: its report on stderr, its refusals, .gltf output
(with a .bin, or embedded) that the validator passes."""

from __future__ import annotations

import json
import re

import pytest
from helpers.command import run
from helpers.oracles import assert_valid

from skin2gltf import __version__

SUMMARY = re.compile(
    r"^compressed: bytes geometry [\d,]+ -> [\d,]+, keys [\d,]+ -> [\d,]+, images [\d,]+ -> "
    r"[\d,]+, JSON [\d,]+ -> [\d,]+; worst vertex error \S+ x diagonal against the input, "
    r"within 0.0001; positions \d+( to \d+)? bits, weights (8|16) bits$", re.M)


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory):
    path = tmp_path_factory.mktemp("cyl") / "cylinder.glb"
    assert run("cylinder", "-o", path).exit_code == 0
    return path


def test_one_summary_line_and_per_clip_lines_with_v(cylinder, tmp_path):
    quiet = run("convert", cylinder, "-o", tmp_path / "a.glb", "--compress")
    assert quiet.exit_code == 0, quiet.output
    assert SUMMARY.search(quiet.output) and "clip" not in quiet.output
    loud = run("convert", cylinder, "-o", tmp_path / "b.glb", "--compress", "-v")
    assert re.search(r"^  clip 'bend': worst vertex error \S+ m = \S+ x diagonal against the "
                     r"input \(measured at \d+ times\)$", loud.output, re.M)
    assert re.search(r"^  time: keys \S+ s, geometry \S+ s, check \S+ s, encode \S+ s$",
                     loud.output, re.M)
    assert run("convert", cylinder, "-o", tmp_path / "c.glb", "--compress", "-q").output == ""


@pytest.mark.parametrize("args, message", [
    (["--tolerance", "1e-3"], "Error: --tolerance: applies with --compress only"),
    (["--compress", "--simplify", "1e-4"],
     "Error: --simplify: --compress simplifies the keys itself, within --tolerance"),
    (["--compress", "--tolerance", "0"], "Error: --tolerance: 0.0 is not a positive tolerance"),
])
def test_refusals_are_one_line(cylinder, tmp_path, args, message):
    out = tmp_path / "x.glb"
    result = run("convert", cylinder, "-o", out, *args)
    assert result.exit_code == 2 and result.output.strip() == message
    assert not out.exists()


@pytest.mark.parametrize("args, message", [
    (["--fps", "30"], "--clip and --fps apply to .bvh output only"),
    (["--clip", "bend"], "--clip and --fps apply to .bvh output only"),
    (["--tolerance", "nan"], "--tolerance: nan is not a positive tolerance"),
])
def test_options_compress_cannot_take_are_refused_before_the_input_is_read(tmp_path, args,
                                                                           message):
    """The input is not glTF: a refusal that names the option came before reading it."""
    out, bad = tmp_path / "x.glb", tmp_path / "bad.glb"
    bad.write_bytes(b"not a GLB")
    result = run("convert", bad, "-o", out, "--compress", *args)
    assert result.exit_code == 2 and result.output.strip().endswith(message), result.output
    assert not out.exists()


def test_a_tolerance_no_encoding_meets_is_refused_and_nothing_written(cylinder, tmp_path):
    """At 1e-6 the keys fit their half, but the encoded file does not: it is not written."""
    out = tmp_path / "x.glb"
    result = run("convert", cylinder, "-o", out, "--compress", "--tolerance", "1e-6")
    assert result.exit_code == 2
    assert re.fullmatch(r"Error: --tolerance: clip 'bend' stays \S+ of the diagonal off the "
                        r"input at the finest encoding tried, over 1e-06: raise it",
                        result.output.strip()), result.output
    assert not out.exists()


def test_bvh_output_is_refused_before_any_work(cylinder, tmp_path):
    result = run("convert", cylinder, "-o", tmp_path / "x.bvh", "--compress")
    assert result.exit_code == 2
    assert result.output.strip() == (f"Error: {tmp_path / 'x.bvh'}: --compress applies to .glb "
                                     "and .gltf output only")


@pytest.mark.parametrize("embed", [False, True])
def test_gltf_output_with_its_buffer_beside_or_inside(cylinder, tmp_path, embed):
    out = tmp_path / "c.gltf"
    result = run("convert", cylinder, "-o", out, "--compress", *(["--embed"] if embed else []))
    assert result.exit_code == 0, result.output
    bins = list(tmp_path.glob("c.*.bin"))
    assert len(bins) == (0 if embed else 1)
    assert_valid(out)


def test_weights_a_byte_holds_exactly_are_bytes(tmp_path):
    """Rigid weights (0 and 1) round to themselves: bytes, and nothing to measure."""
    src = tmp_path / "rigid.glb"
    assert run("cylinder", "-o", src, "--weights", "rigid").exit_code == 0
    result = run("convert", src, "-o", tmp_path / "out.glb", "--compress")
    assert result.exit_code == 0, result.output
    assert "weights 8 bits" in result.output


def test_keys_already_over_their_share_name_the_tolerance(cylinder, tmp_path):
    result = run("convert", cylinder, "-o", tmp_path / "x.glb", "--compress", "--resample",
                 "7.3", "--tolerance", "1e-6")
    assert result.exit_code == 2, result.output
    (last,) = result.output.strip().splitlines()  # the resampling is not said: one line
    assert last.startswith("Error: --tolerance: clip 'bend' is already ")
    assert last.endswith("(the keys take half of the tolerance)")


def test_the_generator_and_extension_lists_lead_the_json(cylinder, tmp_path):
    out = tmp_path / "c.gltf"
    assert run("convert", cylinder, "-o", out, "--compress", "--embed").exit_code == 0
    doc = json.loads(out.read_text())
    assert list(doc)[:3] == ["asset", "extensionsUsed", "extensionsRequired"]
    assert doc["asset"] == {"version": "2.0", "generator": f"skin2gltf {__version__}"}
