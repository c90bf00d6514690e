"""The glTF modules import one way: no circle among them, and no import of the project's own
modules inside a function (the usual way a circle is hidden)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

IO = Path(__file__).resolve().parents[1] / "skin2gltf" / "io"
#: The glTF reader and writer, lowest first.
MODULES = ["gltf_json", "gltf_document", "gltf_draco", "gltf_primitive", "gltf_write",
           "gltf_rules", "gltf_read"]


def project_imports(name: str) -> tuple[set[str], list[str]]:
    """The modules of ``skin2gltf.io`` that module ``name`` imports, and a description of each
    import of a project module made inside a function."""
    tree = ast.parse((IO / f"{name}.py").read_text())
    imported: set[str] = set()
    nested: list[str] = []
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom) or not node.level:
            continue
        if node.level == 1:
            found = {node.module} if node.module else {a.name for a in node.names}
            imported |= found
        if id(node) not in top and not _under_type_checking(tree, node):
            nested.append(f"{name}:{node.lineno}: from {'.' * node.level}{node.module or ''}")
    return imported, nested


def _under_type_checking(tree: ast.Module, node: ast.AST) -> bool:
    return any(isinstance(n, ast.If) and isinstance(n.test, ast.Name)
               and n.test.id == "TYPE_CHECKING" and node in list(ast.walk(n))
               for n in tree.body)


def test_the_gltf_modules_import_each_other_without_a_circle():
    graph = {m: project_imports(m)[0] & set(MODULES) for m in MODULES}
    done: list[str] = []
    while len(done) < len(graph):
        ready = [m for m in graph if m not in done and graph[m] <= set(done)]
        assert ready, f"an import circle among {sorted(set(graph) - set(done))}"
        done += ready


@pytest.mark.parametrize("name", MODULES)
def test_no_gltf_module_imports_the_project_inside_a_function(name):
    assert project_imports(name)[1] == []
