"""The package's shape: no import circles between unified's modules."""

from __future__ import annotations

import ast
from pathlib import Path

import unified

PACKAGE = Path(unified.__file__).parent


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, modules: set[str]) -> set[str]:
    """The unified modules `path` imports anywhere (module level and inside functions): `from unified.a
    import b` is unified.a.b when that is a module, else unified.a; relative imports are resolved."""
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return {name for name in found if name in modules and name != here}


def import_graph() -> dict[str, set[str]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    modules = {module_name(p) for p in paths}
    return {module_name(p): imports_of(p, modules) for p in paths}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return out


def test_the_walk_sees_imports_inside_functions_and_relative_ones(tmp_path):
    pkg = tmp_path / "unified"
    pkg.mkdir()
    (pkg / "a.py").write_text("def f():\n    from unified import b\n")
    (pkg / "b.py").write_text("from .a import f\n")
    modules = {"unified.a", "unified.b"}
    global PACKAGE
    saved, PACKAGE = PACKAGE, pkg
    try:
        graph = {"unified.a": imports_of(pkg / "a.py", modules), "unified.b": imports_of(pkg / "b.py", modules)}
    finally:
        PACKAGE = saved
    assert graph == {"unified.a": {"unified.b"}, "unified.b": {"unified.a"}}
    assert cycles(graph) == [["unified.a", "unified.b"]]


def test_no_module_imports_one_that_imports_it_back():
    graph = import_graph()
    assert len(graph) > 40 and graph["unified.loop.experiment"]  # the walk found the package and its imports
    assert cycles(graph) == []
