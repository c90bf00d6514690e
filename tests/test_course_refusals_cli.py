"""Every rejection of the course readers, seen from the shell: exit 2, one `Error:` line
naming file and line, and no output file (the cases are helpers.course.BAD,
which test_course_io reads directly)."""

from pathlib import Path

import pytest
from click.testing import CliRunner
from helpers.course import BAD, SK3, SKEL2, TRI

from skin2gltf.cli import cli

GOOD = {".skeleton": SKEL2, ".animations": "0 0 0 0 0 0 1\n" * 2, ".obj": TRI + SK3 + "f 1 2 3\n"}


@pytest.mark.parametrize(("name", "text", "line", "message"), [c[2:] for c in BAD],
                         ids=[c[0] for c in BAD])
@pytest.mark.parametrize("command", ["convert", "bake", "inspect"])
def test_bad_course_files_from_the_command_line(tmp_path: Path, command, name, text, line,
                                               message):
    bad = tmp_path / name
    stem = bad.stem
    for ext, good in GOOD.items():
        (tmp_path / f"{stem}{ext}").write_text(good)
    if isinstance(text, bytes):
        bad.write_bytes(text)
    else:
        bad.write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    args = [command, str(tmp_path / f"{stem}.obj")]
    if command != "inspect":
        args += ["-o", str(tmp_path / ("out.glb" if command == "convert" else "out.npz"))]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2, r.output
    errors = r.stderr.splitlines()  # exactly one line, the Error: line
    assert errors == [f"Error: {bad}:{line}: {message}"], r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
