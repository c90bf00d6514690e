"""The package keeps the plan of docs/architecture.md: imports one way, no circle, short functions.

Read from the source with :mod:`ast` (nothing is imported), so a violation is reported by name
and place: the modules of an import circle, a core module that imports a format module, a
function over the length limit.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "skin2gltf"
MAX_FUNCTION_LINES = 80
#: Modules above the core: the command line and what drives it, the format modules, the
#: renderer, its pyrender loader (offscreen) and its processes (render_process), and the five
#: that put evaluation and formats together for a command (the bake into a cache writer, the
#: preview pipeline, the page, the inspect report with the validator's rules, the compressed
#: delivery file checked against the input).
#: The core below them (rig, math, evaluation, deformers, playback, generators) imports none.
UPPER = ("skin2gltf.cli", "skin2gltf.batch", "skin2gltf.workers", "skin2gltf.io",
         "skin2gltf.render", "skin2gltf.bake", "skin2gltf.preview", "skin2gltf.report",
         "skin2gltf.page", "skin2gltf.deliver", "skin2gltf.offscreen",
         "skin2gltf.render_process")


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imported(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The modules (and possible submodules) an import statement names, absolute."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    return [target] + [f"{target}.{a.name}" for a in node.names]


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module → the package's modules it imports anywhere (function-level imports included:
    a lazy import does not make a circle go away)."""
    files = {_module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for m, p in files.items():
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            for name in _imported(node, m, p.name == "__init__.py"):
                if name in files and name != m:
                    graph[m].add(name)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def long_functions(root: Path = PACKAGE, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``file:line name (N lines)`` of every function longer than ``limit`` lines, docstring
    and decorators excluded."""
    out = []
    for p in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                body = node.body
                first = body[0]
                if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                        and isinstance(first.value.value, str) and len(body) > 1):
                    first = body[1]
                lines = node.end_lineno - first.lineno + 2  # the def line and the body
                if lines > limit:
                    out.append(f"{p.relative_to(root.parent)}:{node.lineno} {node.name} "
                               f"({lines} lines)")
    return out


def _is_upper(module: str) -> bool:
    return any(module == u or module.startswith(u + ".") for u in UPPER)


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``core -> upper`` for every core module that imports a module above the core."""
    return sorted(f"{m} -> {t}" for m in graph if not _is_upper(m) and m != "skin2gltf"
                  for t in graph[m] if _is_upper(t))


def test_no_module_takes_part_in_an_import_circle() -> None:
    assert cycles(import_graph()) == []


def test_the_core_imports_no_format_module_nor_the_command_line() -> None:
    assert upward_imports(import_graph()) == []


def test_no_function_is_longer_than_the_limit() -> None:
    assert long_functions() == []


# The checks themselves, on a package made for them: each must see what it is there to see.

def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "skin2gltf"
    for name, text in {"__init__.py": "", **files}.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def test_a_circle_through_a_function_level_import_is_found(tmp_path: Path) -> None:
    root = _package(tmp_path, {"a.py": "from . import b\n",
                               "b.py": "def f():\n    from .c import g\n",
                               "c.py": "from .a import x\n", "d.py": "from . import a\n"})
    assert cycles(import_graph(root)) == [["skin2gltf.a", "skin2gltf.b", "skin2gltf.c"]]


def test_relative_imports_from_a_subpackage_resolve(tmp_path: Path) -> None:
    root = _package(tmp_path, {"io/__init__.py": "", "io/x.py": "from ..core import f\n",
                               "core.py": "from .io.x import y\n"})
    graph = import_graph(root)
    assert graph["skin2gltf.io.x"] == {"skin2gltf.core"}
    assert upward_imports(graph) == ["skin2gltf.core -> skin2gltf.io.x"]
    assert cycles(graph) == [["skin2gltf.core", "skin2gltf.io.x"]]


@pytest.mark.parametrize("body_lines, found", [(79, False), (80, True)])
def test_the_length_counts_the_def_and_body_not_the_docstring(tmp_path: Path, body_lines: int,
                                                              found: bool) -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(body_lines))
    doc = '    """A docstring\n' + "    of many lines.\n" * 30 + '    """\n'
    root = _package(tmp_path, {"m.py": "def f():\n" + doc + body})
    assert bool(long_functions(root)) is found
