"""Rig operations live with the rig: the modules that put a motion on a rig, make a body and
guess units import no format module (imports go one way: cli -> io -> core), not even inside
a function."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import skin2gltf

CORE = ("motion", "body", "humanoid", "retarget")


def imported(path: Path) -> set[str]:
    """Every module a file imports, relative ones made absolute (skin2gltf.<x>)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = "skin2gltf." if node.level else ""
            module = node.module or ""
            out.add(base + module if module else "skin2gltf")
            if not module:  # from . import x
                out |= {f"skin2gltf.{a.name}" for a in node.names}
    return out


@pytest.mark.parametrize("name", CORE)
def test_a_rig_operation_module_imports_no_format_module(name):
    path = Path(skin2gltf.__file__).parent / f"{name}.py"
    bad = sorted(m for m in imported(path) if m == "skin2gltf.io" or m.startswith("skin2gltf.io.")
                 or m in ("skin2gltf.cli", "skin2gltf.render"))
    assert bad == [], f"{name}.py imports {bad}"
