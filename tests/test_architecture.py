"""The package's shape: no import circles between unified's modules."""

from __future__ import annotations

import ast
import sys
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


def test_nothing_below_the_consumers_imports_them():
    """The never-arrows: replay, report and sweeps sit on top. Nothing in the algorithms, networks, envs, the loop,
    the episodes or the loggers imports them; nothing imports the CLI; only unified.fast imports unified.fast's
    stand-ins (the loop calls its entry point, unified/fast/__init__.py)."""
    graph = import_graph()
    consumers = ("unified.replay", "unified.report", "unified.sweeps")
    below = (
        "unified.algorithms",
        "unified.networks",
        "unified.envs",
        "unified.loop",
        "unified.episodes",
        "unified.loggers",
        "unified.metrics",
        "unified.common",
        "unified.config",
        "unified.datasets",
        "unified.fast",
    )

    def within(name, prefixes):
        return any(name == p or name.startswith(p + ".") for p in prefixes)

    wrong = sorted(
        (a, b)
        for a, deps in graph.items()
        for b in deps
        if (within(a, below) and within(b, consumers))
        or b == "unified.cli"
        or (b.startswith("unified.fast.") and not a.startswith("unified.fast"))
    )
    assert wrong == []


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _is_dict_of(node) -> bool:
    """`obj.__dict__` or `vars(obj)`."""
    return (isinstance(node, ast.Attribute) and node.attr == "__dict__") or (
        isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "vars"
    )


def _private_name_read(call: ast.Call):
    """The private name a `getattr(obj, "_x")`, `hasattr(obj, "_x")` or `obj.__dict__.get("_x")` reads, else None."""
    func, args = call.func, call.args
    if isinstance(func, ast.Name) and func.id in ("getattr", "hasattr") and len(args) > 1:
        arg = args[1]
    elif isinstance(func, ast.Attribute) and func.attr == "get" and _is_dict_of(func.value) and args:
        arg = args[0]
    else:
        return None
    return arg.value if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and private(arg.value) else None


def foreign_privates() -> dict[str, set[str]]:
    """Private names of other libraries that unified's source uses: `obj._name` where unified never defines `_name`
    itself (a def, a class, `self._name = ...`, a class attribute, `__dict__["_name"]`), and `from lib._private import
    x` / `from lib import _x`. name -> the files using it."""
    defined, uses, own_uses = set(), {}, {}  # own_uses: self._x / cls._x
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = str(path.relative_to(PACKAGE.parent))
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defined.add(node.name)
                if isinstance(node, ast.ClassDef):
                    for stmt in node.body:
                        for target in getattr(stmt, "targets", [getattr(stmt, "target", None)]):
                            if isinstance(target, ast.Name):
                                defined.add(target.id)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                    for part in ast.walk(target):  # `self._a, self._b = ...` too
                        if (
                            isinstance(part, ast.Attribute)
                            and isinstance(part.value, ast.Name)
                            and part.value.id in ("self", "cls")
                        ):
                            defined.add(part.attr)
            elif (
                isinstance(node, ast.Subscript)
                and isinstance(node.slice, ast.Constant)
                and isinstance(node.slice.value, str)
            ):
                if isinstance(node.value, ast.Attribute) and node.value.attr == "__dict__":
                    defined.add(node.slice.value)
            if isinstance(node, ast.Attribute) and private(node.attr):
                on_self = isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")
                (own_uses if on_self else uses).setdefault(node.attr, set()).add(rel)
            elif isinstance(node, ast.Call) and (
                name := _private_name_read(node)
            ):  # getattr(obj, "_name"), vars(obj).get(...)
                uses.setdefault(name, set()).add(rel)
            elif (
                isinstance(node, ast.Compare)
                and isinstance(node.left, ast.Constant)
                and isinstance(node.left.value, str)
                and private(node.left.value)
                and isinstance(node.ops[0], ast.In)
                and _is_dict_of(node.comparators[0])
            ):
                uses.setdefault(node.left.value, set()).add(rel)  # "_name" in obj.__dict__
            elif (
                isinstance(node, ast.ImportFrom)
                and node.module
                and not node.module.startswith("unified")
                and not node.level
            ):
                parts = node.module.split(".")
                private_module = next((".".join(parts[: i + 1]) for i, p in enumerate(parts) if private(p)), None)
                if private_module:
                    uses.setdefault(private_module, set()).add(rel)
                for alias in node.names:
                    if private(alias.name):
                        uses.setdefault(alias.name, set()).add(rel)
    # a name unified defines is its own when read on self (a2c's `self._step`), another library's elsewhere
    # (`env._step`) when the list holds it
    found = {name: files | own_uses.get(name, set()) for name, files in uses.items() if name not in defined}
    found.update({name: own_uses[name] for name in own_uses if name not in defined and name not in found})
    found.update({name: files for name, files in uses.items() if name in defined and name in LISTED})
    return found


from unified.fast.internals import INTERNALS  # noqa: E402

LISTED = {entry.name for entry in INTERNALS}


def test_every_private_of_another_library_is_listed_with_where_it_is_used():
    """unified.fast.internals holds every private attribute and module of another library that the code uses, and the
    files that use it; an entry nothing uses any more is stale. (Patched public methods are listed too, by hand.)"""
    found = foreign_privates()
    listed: dict[str, set[str]] = {}  # a name two libraries share (optuna's and torchrl's `_storage`) has two entries
    for entry in INTERNALS:
        if private(entry.name.split(".")[-1]) or "._" in entry.name:
            listed.setdefault(entry.name, set()).update(entry.used_in)
    unlisted = {name: sorted(files) for name, files in found.items() if name not in listed}
    assert unlisted == {}, "a private of another library, not in unified/fast/internals.py"
    stale = sorted(name for name in listed if name not in found)
    assert stale == []
    wrong_files = {name: (sorted(found[name]), sorted(listed[name])) for name in listed if found[name] != listed[name]}
    assert wrong_files == {}


def test_the_scan_sees_a_new_private_use(tmp_path, monkeypatch):
    """The check above can fail: a file that reads `collector._fresh_internal` is reported."""
    pkg = tmp_path / "unified"
    pkg.mkdir()
    (pkg / "a.py").write_text(
        "class A:\n    def f(self, c):\n        self._mine = 1\n        return c._fresh_internal, self._mine\n"
        "from torchrl._utils import x\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    assert foreign_privates() == {"_fresh_internal": {"unified/a.py"}, "torchrl._utils": {"unified/a.py"}}
