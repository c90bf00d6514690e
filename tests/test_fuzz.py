"""The fuzz suite (tests/helpers/fuzz.py) as part of ``make test``: a few thousand seeded mutated
inputs through ``convert``, each ending in success or in exactly one ``Error:`` line with exit
status 2 and no file left, within 2 s of CPU and 1 GB of address space.

``make fuzz N=...`` runs longer campaigns of the same cases."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys

import pytest
from helpers import fuzz

CASES = int(os.environ.get("SKIN2GLTF_FUZZ_CASES", "2000"))


@pytest.fixture(scope="module")
def reports() -> list[dict]:
    return fuzz.campaign(CASES, seed=12, workers=2)


def test_every_mangled_input_succeeds_or_fails_with_our_one_error(reports):
    assert len(reports) == CASES
    bad = [r for r in reports if r.get("problems")]
    assert not bad, "\n".join(json.dumps(r) for r in bad[:20]) + "\n" + fuzz.summary(reports)


def test_the_mutations_reach_both_outcomes_and_every_seed(reports):
    """A fuzzer whose mutations were all refused at the first byte would test little."""
    converted = sum(1 for r in reports if r.get("exit") == 0)
    refused = sum(1 for r in reports if r.get("exit") == 2)
    assert converted > CASES // 20 and refused > CASES // 2, fuzz.summary(reports)
    seeds = {r.get("seed") for r in reports}
    assert {"cylinder/cyl.glb", "cylinder/cyl.gltf", "course-cylinder"} <= seeds
    messages = {r["error"].split(": ")[-1][:30] for r in reports if r.get("exit") == 2}
    assert len(messages) > 50  # many different checks are reached, not one


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def test_refused_cases_from_the_real_command_line(reports, tmp_path):
    """Through the installed entry point, as a user runs it: no traceback, exit 2, one line."""
    seeds = fuzz.make_seeds(tmp_path / "seeds")
    refused = [r["index"] for r in reports if r.get("exit") == 2][:8]
    for index in refused:
        seed_rig, files, out = fuzz.make_case(seeds, 12, index)
        folder = tmp_path / str(index)
        folder.mkdir()
        for name, data in files.items():
            (folder / name).write_bytes(data)
        before = sorted(os.listdir(folder))
        proc = subprocess.run(
            [sys.executable, "-c", "from skin2gltf.cli import main; main()", "convert",
             str(folder / seed_rig.main), "-o", str(folder / out)],
            capture_output=True, text=True, timeout=120, preexec_fn=_limit_memory,
            env=dict(os.environ, PYTHONPATH=str(fuzz.ROOT)))
        lines = proc.stderr.splitlines()
        assert proc.returncode == 2, (index, proc.stderr)
        assert len(lines) == 1 and lines[0].startswith("Error: "), (index, proc.stderr)
        assert sorted(os.listdir(folder)) == before, index


def test_the_fuzzer_sees_a_planted_bug(tmp_path, monkeypatch):
    """With the reader's JSON integer hook undone (a planted bug), a case of a 5000-digit
    integer is reported as a foreign exception, not passed."""
    from skin2gltf.io import gltf_json

    seeds = fuzz.make_seeds(tmp_path / "seeds", samples=False)
    gltf = next(s for s in seeds if s.main == "cyl.gltf")
    text = gltf.files["cyl.gltf"].replace(b'"count":58', b'"count":' + b"9" * 5000, 1)
    assert text != gltf.files["cyl.gltf"]
    one = [fuzz.Seed("planted", {**gltf.files, "cyl.gltf": text}, "cyl.gltf")]
    monkeypatch.setattr(fuzz, "make_case", lambda seeds, seed, index: (one[0], one[0].files,
                                                                       "out.glb"))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    assert fuzz.run_case(one, 0, 0, scratch)["problems"] == []
    monkeypatch.setattr(gltf_json, "_json_int", int)
    problems = fuzz.run_case(one, 0, 0, scratch)["problems"]
    assert problems and problems[0].startswith("exception ValueError: Exceeds the limit")
