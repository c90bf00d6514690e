"""The test suite's own layout: test modules are named for what they test (no ``test_mut_*``
file named after a mutation campaign), shared helpers live in ``tests/helpers/``, and no
module imports a test module (``test_*``) or ``conftest`` (pytest loads it as a plugin; an
import makes a second copy of it).
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

TESTS = Path(__file__).resolve().parent
# The JavaScript replays and their node packages (tests/js) hold no Python of ours.
SKIPPED = {"js", "__pycache__"}


def _modules(folder: Path) -> list[Path]:
    out = []
    for top, dirs, files in os.walk(folder):
        dirs[:] = [d for d in dirs if d not in SKIPPED]
        out += [Path(top) / f for f in files if f.endswith(".py")]
    return sorted(out)


def _imported(path: Path) -> list[tuple[int, str]]:
    """(line, top-level module name) of every import in ``path``, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


def layout_faults(folder: Path) -> list[str]:
    """Every breach of the layout under ``folder`` (a tests/ folder), one line each."""
    faults = []
    for path in _modules(folder):
        rel = path.relative_to(folder).as_posix()
        if path.name.startswith("test_mut_"):
            faults.append(f"{rel}: named after the mutation campaign, not what it tests")
        if (path.parent == folder and not path.name.startswith("test_")
                and path.name != "conftest.py"):
            faults.append(f"{rel}: a helper beside the tests, not in helpers/")
        for line, name in _imported(path):
            if name.startswith("test_") or name == "conftest":
                faults.append(f"{rel}:{line}: imports the test module {name}")
    return faults


def test_the_suite_keeps_its_layout():
    assert layout_faults(TESTS) == []


def test_a_planted_breach_of_each_rule_is_found(tmp_path):
    (tmp_path / "helpers").mkdir()
    (tmp_path / "helpers" / "oracle.py").write_text("def f():\n    from test_a import x\n")
    (tmp_path / "conftest.py").write_text("import os\n")
    (tmp_path / "test_a.py").write_text("import helpers.oracle\nx = 1\n")
    (tmp_path / "test_b.py").write_text("import os\n\nimport test_a\nfrom conftest import X\n")
    (tmp_path / "test_mut_rig.py").write_text("from helpers.oracle import f\n")
    (tmp_path / "shared.py").write_text("")
    (tmp_path / "js").mkdir()
    (tmp_path / "js" / "tool.py").write_text("import test_a\n")  # not ours: not checked
    assert layout_faults(tmp_path) == [
        "helpers/oracle.py:2: imports the test module test_a",
        "shared.py: a helper beside the tests, not in helpers/",
        "test_b.py:3: imports the test module test_a",
        "test_b.py:4: imports the test module conftest",
        "test_mut_rig.py: named after the mutation campaign, not what it tests",
    ]
