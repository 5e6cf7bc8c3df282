"""The floors of ``ndclf`` and the direction of its imports (docs/architecture.md).

Every module under ``ndclf/`` is parsed with :mod:`ast` (nothing is imported). Only module-level
imports count: those run when the module is imported, including class bodies and ``try`` /
``if`` blocks. Imports inside functions are deliberate lazy imports (heavy libraries, or a
command reaching down into any floor on first use) and are not checked; neither are imports
under ``if TYPE_CHECKING:`` (annotations only, never executed).

Floors, lowest first (a module may import its own floor and those below it, never one above):

0. ``ndclf`` (the root package), ``ndclf.validation`` (stdlib-only settings checks, used by
   the settings dataclasses of every floor), ``ndclf.files``, ``ndclf.figures`` (matplotlib
   figures as images) and ``ndclf.progress`` (progress bars and plain progress lines);
1. ``ndclf.systems``; 2. ``ndclf.grid_solver``; 3. ``ndclf.neural``; 4. ``ndclf.control``;
5. ``ndclf.rl``;
6. ``ndclf.config``: it is imported (lazily) only by ``study``, ``commands``, ``cli`` and
   ``bench``, and it builds the settings of every floor below it, so it sits above ``rl`` and
   below the entry points. Its module level imports nothing of ``ndclf``; its one lazy import
   that runs upward (``ndclf.study.settings``, the ``study:`` section) is inside a function;
7. ``ndclf.study``, ``ndclf.commands``, ``ndclf.cli``, ``ndclf.bench`` (entry points).

Known exceptions are listed by edge with the reason, so that any new violation fails.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "ndclf"

#: floor of each first component under ``ndclf`` ("" is the root package itself)
FLOORS = {
    "": 0, "validation": 0, "files": 0, "figures": 0, "progress": 0,
    "systems": 1,
    "grid_solver": 2,
    "neural": 3,
    "control": 4,
    "rl": 5,
    "config": 6,
    "study": 7, "commands": 7, "cli": 7, "bench": 7, "__main__": 7,
}

#: module-level imports that run up a floor, allowed for a stated reason: {(importer, imported):
#: reason}. Empty: the code had no such import when this test was written.
KNOWN_UPWARD: dict[tuple[str, str], str] = {}

#: module-level import cycles allowed for a stated reason: {frozenset(modules): reason}. Empty.
KNOWN_CYCLES: dict[frozenset, str] = {}


# ------------------------------------------------------------------------------------ parsing

def module_name(path: Path, root: Path) -> str:
    """Dotted name of ``path`` (a ``.py`` file under ``root``, the ``ndclf`` folder)."""
    parts = (root.name,) + path.relative_to(root).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def module_level_imports(tree: ast.Module, module: str, is_package: bool):
    """``(target, lineno)`` of every module-level import in ``tree``, targets as written
    (``from a.b import c`` gives ``a.b`` plus the candidate submodule ``a.b.c``)."""
    found = []

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue  # lazy imports: executed on call, not on import
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for stmt in child.orelse:  # the else branch does run
                    visit(ast.Module(body=[stmt], type_ignores=[]))
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    found.append(((alias.name,), child.lineno))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    package = module.split(".") if is_package else module.split(".")[:-1]
                    base = package[:len(package) - child.level + 1]
                    name = ".".join(base + ([child.module] if child.module else []))
                else:
                    name = child.module or ""
                found.append(((name,) + tuple(f"{name}.{a.name}" for a in child.names),
                              child.lineno))
            visit(child)

    visit(tree)
    return found


def import_graph(root: Path = PACKAGE_DIR) -> dict[str, dict[str, int]]:
    """``{module: {imported ndclf module: line}}`` of the module-level imports under ``root``.

    ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``.
    The implicit import of a module's parent packages is not an edge (Python handles it).
    """
    files = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, dict[str, int]] = {}
    prefix = root.name
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        edges: dict[str, int] = {}
        for names, line in module_level_imports(tree, module, path.name == "__init__.py"):
            base, candidates = names[0], names[1:]
            if base != prefix and not base.startswith(prefix + "."):
                continue
            targets = [c if c in files else base for c in candidates] or [base]
            for target in targets:
                edges.setdefault(target, line)
        edges.pop(module, None)
        graph[module] = edges
    return graph


# ------------------------------------------------------------------------------------ rules

def floor_of(module: str) -> int:
    """Floor of a dotted ``ndclf`` module name (KeyError for a package without a floor)."""
    parts = module.split(".")
    return FLOORS[parts[1] if len(parts) > 1 else ""]


def upward_imports(graph) -> list[tuple[str, str, int]]:
    """``(importer, imported, line)`` of every edge to a higher floor, known exceptions left out."""
    return [(a, b, line) for a, edges in sorted(graph.items()) for b, line in sorted(edges.items())
            if floor_of(b) > floor_of(a) and (a, b) not in KNOWN_UPWARD]


def cycles(graph, known=KNOWN_CYCLES) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), sorted, those in
    ``known`` left out."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                strong(w)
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(c for c in out if frozenset(c) not in known)


# ------------------------------------------------------------------------------------ tests

@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_graph_is_read(graph):
    """The parser sees the package: known module-level edges are there, lazy ones are not."""
    assert len(graph) > 50
    assert "ndclf.systems.task" in graph["ndclf.rl.envs"]
    assert "ndclf.grid_solver.value_grid" in graph["ndclf.neural.dclf"]
    assert "ndclf.study.stats" in graph["ndclf.study.plots"]      # from ndclf.study import stats
    assert "ndclf.rl.shaping" not in graph["ndclf.rl.gym_shaping"]    # lazy, inside make_shaped_env
    # annotations-only import under TYPE_CHECKING (value_grid.py imports clf_check.py)
    assert "ndclf.grid_solver.value_grid" not in graph["ndclf.grid_solver.clf_check"]


def test_every_package_has_a_floor(graph):
    missing = sorted({m for m in graph if m.split(".")[1:2] and m.split(".")[1] not in FLOORS})
    assert not missing, f"modules of a package without a floor in FLOORS: {missing}"


def test_imports_run_down_the_floors(graph):
    bad = upward_imports(graph)
    assert not bad, "module-level imports of a higher floor:\n" + "\n".join(
        f"  {a} (floor {floor_of(a)}) imports {b} (floor {floor_of(b)}), line {line}"
        for a, b, line in bad)


def test_no_import_cycles(graph):
    found = cycles(graph)
    assert not found, f"module-level import cycles: {found}"


def test_known_exceptions_still_exist(graph):
    """An allow-list entry whose edge or cycle has gone must be removed, not left to mask."""
    stale = [e for e in KNOWN_UPWARD if e[1] not in graph.get(e[0], {})]
    assert not stale, f"stale KNOWN_UPWARD entries: {stale}"
    found = {frozenset(c) for c in cycles(graph, known={})}
    stale_cycles = [sorted(c) for c in KNOWN_CYCLES if c not in found]
    assert not stale_cycles, f"stale KNOWN_CYCLES entries: {stale_cycles}"


# ------------------------------------------------------------------------ the test of the test

def test_rules_catch_an_injected_violation(graph):
    """A fake upward edge and a fake cycle in the parsed graph are reported."""
    g = {k: dict(v) for k, v in graph.items()}
    g["ndclf.systems.base"]["ndclf.rl.envs"] = 1
    assert ("ndclf.systems.base", "ndclf.rl.envs", 1) in upward_imports(g)
    g = {k: dict(v) for k, v in graph.items()}
    g["ndclf.grid_solver.grid"]["ndclf.grid_solver.value_grid"] = 1  # value_grid imports grid
    assert any({"ndclf.grid_solver.grid", "ndclf.grid_solver.value_grid"} <= set(c)
               for c in cycles(g))
    assert not upward_imports(graph) and not cycles(graph)


def test_parser_on_a_fake_package(tmp_path):
    """Module-level imports count (plain, ``from``, relative, in a class body); lazy and
    TYPE_CHECKING ones do not."""
    root = tmp_path / "ndclf"
    for folder in ("systems", "rl", "grid_solver"):
        (root / folder).mkdir(parents=True)
        (root / folder / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "rl" / "envs.py").write_text("X = 1\n")
    (root / "grid_solver" / "grid.py").write_text("from . import other\n")
    (root / "grid_solver" / "other.py").write_text("import ndclf.grid_solver.grid\n")
    (root / "systems" / "base.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from ndclf.rl import envs\n"
        "def f():\n    import ndclf.rl.envs\n"
        "class C:\n    from ndclf.rl.envs import X\n")
    g = import_graph(root)
    assert g["ndclf.systems.base"] == {"ndclf.rl.envs": 7}
    assert upward_imports(g) == [("ndclf.systems.base", "ndclf.rl.envs", 7)]
    assert g["ndclf.grid_solver.grid"] == {"ndclf.grid_solver.other": 1}
    assert cycles(g) == [["ndclf.grid_solver.grid", "ndclf.grid_solver.other"]]
