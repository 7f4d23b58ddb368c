"""The package has no import cycles: neither between modules nor between top-level subpackages.

Every import counts, those inside function and method bodies too (a lazy import is still an arrow of the
architecture), except those under ``if TYPE_CHECKING:`` (types only) and under
``if __name__ == "__main__":`` (a module that runs another entry point as an alias). Relative imports are
resolved against the importing module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import r900ssl

ROOT = Path(r900ssl.__file__).resolve().parent
PACKAGE = "r900ssl"
# Top-level modules that hold shared facts and helpers: every package may import them.
LEAVES = {"r900ssl.cli", "r900ssl.resolvers", "r900ssl.errors", "r900ssl.registry", "r900ssl.spec", "r900ssl.io",
          "r900ssl.options"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _is_main_guard(test: ast.expr) -> bool:
    return (
        isinstance(test, ast.Compare)
        and isinstance(test.left, ast.Name)
        and test.left.id == "__name__"
        and any(isinstance(c, ast.Constant) and c.value == "__main__" for c in test.comparators)
    )


def _import_nodes(body: list[ast.stmt]):
    """Every import statement of a module, function bodies included, but for the two exempt blocks."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            if not (_is_type_checking(node.test) or _is_main_guard(node.test)):
                yield from _import_nodes(node.body)
            yield from _import_nodes(node.orelse)
        else:
            for field in ("body", "orelse", "finalbody", "handlers"):
                block = getattr(node, field, None)
                if isinstance(block, list):
                    yield from _import_nodes([n for n in block if isinstance(n, ast.AST)])


def imported_modules(name: str, is_package: bool, tree: ast.Module, known: set[str]) -> set[str]:
    """Modules of the package that ``name`` imports at import time (``from a import b`` names ``a.b``
    when that is a module, else ``a``)."""
    out: set[str] = set()
    for node in _import_nodes(tree.body):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            targets = []
            for alias in node.names:
                sub = f"{prefix}.{alias.name}"
                targets.append(sub if sub in known else prefix)
        for target in targets:
            # ``import a.b.c`` also imports a and a.b; the deepest module of the package is the edge.
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def module_graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in ROOT.rglob("*.py")}
    known = set(files)
    graph = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        graph[name] = imported_modules(name, path.name == "__init__.py", tree, known)
    return graph


def top_level(name: str) -> str:
    return ".".join(name.split(".")[:2])


def package_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """``r900ssl.X -> r900ssl.Y`` for top-level subpackages and modules; the package root is left out
    (its ``__init__`` only names the version)."""
    out: dict[str, set[str]] = {}
    for src, dsts in graph.items():
        if src == PACKAGE:
            continue
        a = top_level(src)
        out.setdefault(a, set())
        for dst in dsts:
            b = top_level(dst)
            if b != a and dst != PACKAGE:
                out[a].add(b)
    return out


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1 = on the current path, 2 = finished
    for start in sorted(graph):
        if state.get(start):
            continue
        path = [start]
        stack = [iter(sorted(graph.get(start, ())))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


def test_find_cycle_on_small_graphs():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"x": {"y"}, "y": {"y"}}) == ["y", "y"]
    assert find_cycle({"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": set()}) is None


def test_imports_are_counted_everywhere_but_type_checking_and_main_blocks():
    src = (
        "from typing import TYPE_CHECKING\n"
        "from . import sibling\n"
        "from ..other import thing\n"
        "import r900ssl.deep.mod\n"
        "if TYPE_CHECKING:\n    import r900ssl.typed\n"
        "try:\n    import r900ssl.optional\nexcept ImportError:\n    pass\n"
        "def f():\n    import r900ssl.lazy\n"
        "if __name__ == '__main__':\n    import r900ssl.alias\n"
    )
    known = {
        "r900ssl",
        "r900ssl.pkg",
        "r900ssl.pkg.sibling",
        "r900ssl.pkg.mod",
        "r900ssl.other",
        "r900ssl.deep",
        "r900ssl.deep.mod",
        "r900ssl.typed",
        "r900ssl.optional",
        "r900ssl.lazy",
        "r900ssl.alias",
    }
    edges = imported_modules("r900ssl.pkg.mod", False, ast.parse(src), known)
    assert edges == {"r900ssl.pkg.sibling", "r900ssl.other", "r900ssl.deep.mod", "r900ssl.optional", "r900ssl.lazy"}


def test_no_module_import_cycle():
    cycle = find_cycle(module_graph())
    assert cycle is None, "module import cycle: " + " -> ".join(cycle)


def test_no_package_import_cycle():
    cycle = find_cycle(package_graph(module_graph()))
    assert cycle is None, "package import cycle: " + " -> ".join(cycle)


def test_leaf_modules_import_no_other_package():
    graph = package_graph(module_graph())
    for leaf in sorted(LEAVES & set(graph)):
        others = graph[leaf] - LEAVES
        assert not others, f"{leaf} should be a leaf but imports {sorted(others)}"
