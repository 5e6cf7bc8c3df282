"""The floors of ``ndclf`` and the direction of its imports (docs/architecture.md).

Every module under ``ndclf/`` is parsed with :mod:`ast` (nothing is imported) and every import
of an ``ndclf`` module counts, wherever it is written: at module level (including class bodies
and ``try`` / ``if`` blocks), inside a function (a lazy import: it runs on the first call, and
then it is as much a dependency as any other), under ``if TYPE_CHECKING:`` (annotations only,
but still a tie a reader and a type checker follow), and ``importlib.import_module`` with a
literal name (an f-string counts by its literal head: ``f"ndclf.commands.{name}"`` is an import
of ``ndclf.commands``). Lazy imports of heavy libraries (torchrl, lightning, matplotlib, ray) are
not ``ndclf`` imports and do not matter here; a lazy ``ndclf`` import is fine as long as it runs
down the floors.

Floors, lowest first (a module may import its own floor and those below it, never one above):

0. ``ndclf`` (the root package), ``ndclf.validation`` (stdlib-only settings checks, used by
   the settings dataclasses of every floor), ``ndclf.files``, ``ndclf.figures`` (matplotlib
   figures as images), ``ndclf.progress`` (progress bars and plain progress lines),
   ``ndclf.provenance`` (what code and machine made a record) and ``ndclf.resources``
   (available memory);
1. ``ndclf.systems``; 2. ``ndclf.grid_solver``; 3. ``ndclf.neural``; 4. ``ndclf.control``;
5. ``ndclf.potentials`` (the registry of the kinds of W);
6. ``ndclf.rl``;
7. ``ndclf.config``, which builds the settings of every floor below it, and
   ``ndclf.study_settings``, the settings of the config's ``study:`` section (it imports only
   floor 0, so config parses the whole file without reaching up into the study package;
   ``ndclf.study.settings`` re-exports them on floor 8);
8. ``ndclf.study`` (variants × seeds over ``rl``);
9. ``ndclf.commands``, ``ndclf.cli``, ``ndclf.bench``, ``ndclf.__main__`` (entry points).

A floor is named by a dotted path under ``ndclf``; the longest one that prefixes a module wins
(a ``"study.settings": 7`` entry would put that module on 7 and the rest of ``study`` on 8). Importing a module first runs its
parent packages' ``__init__``, so a module set below its package's floor also needs the
module-level imports of those packages to stay on its floor.

No import cycle is allowed, counting every kind of import above. Known exceptions are listed by
edge with the reason, so that any new violation fails.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import NamedTuple

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "ndclf"

#: floor of each dotted path under ``ndclf`` ("" is the root package itself); the longest path
#: that prefixes a module gives its floor
FLOORS = {
    "": 0, "validation": 0, "files": 0, "figures": 0, "progress": 0, "provenance": 0,
    "resources": 0,
    "systems": 1,
    "grid_solver": 2,
    "neural": 3,
    "control": 4,
    "potentials": 5,
    "rl": 6,
    "config": 7, "study_settings": 7,
    "study": 8,
    "commands": 9, "cli": 9, "bench": 9, "__main__": 9,
}

#: imports (of any kind) that run up a floor, allowed for a stated reason:
#: {(importer, imported): reason}. Empty: the study runner's import of commands.train went with the
#: prepared run (ndclf.rl.run, issue 24 item 2).
KNOWN_UPWARD: dict[tuple[str, str], str] = {}

#: import cycles (of any kind of import) allowed for a stated reason: {frozenset(modules): reason}
KNOWN_CYCLES: dict[frozenset, str] = {}

#: how an import is written: at module level (runs on import), under ``if TYPE_CHECKING:``
#: (never runs), or inside a function (runs on the first call)
KINDS = ("module", "type_checking", "local")


class Edge(NamedTuple):
    """Where ``importer`` imports a module: the first line, and how (one of :data:`KINDS`;
    where it is imported more than once, the earliest kind in :data:`KINDS`)."""
    line: int
    kind: str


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


def _dynamic_import(call: ast.Call):
    """The module named by ``importlib.import_module(...)`` / ``import_module(...)`` /
    ``__import__(...)`` with a literal name (an f-string: its literal head up to the last
    dot), else None."""
    func = call.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    if name not in ("import_module", "__import__") or not call.args:
        return None
    arg = call.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        head = str(arg.values[0].value)
        return head[:head.rfind(".")] if "." in head else head
    return None


def all_imports(tree: ast.Module, module: str, is_package: bool):
    """``(targets, lineno, kind)`` of every import in ``tree``, in source order, targets as
    written (``from a.b import c`` gives ``a.b`` plus the candidate submodule ``a.b.c``);
    ``kind`` is one of :data:`KINDS`."""
    found = []

    def visit(node, kind):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                visit(child, "local" if kind == "module" else kind)
                continue
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                visit(child.test, kind)
                for stmt in child.body:
                    visit(ast.Module(body=[stmt], type_ignores=[]),
                          "type_checking" if kind == "module" else kind)
                for stmt in child.orelse:  # the else branch does run
                    visit(ast.Module(body=[stmt], type_ignores=[]), kind)
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    found.append(((alias.name,), child.lineno, kind))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    package = module.split(".") if is_package else module.split(".")[:-1]
                    base = package[:len(package) - child.level + 1]
                    name = ".".join(base + ([child.module] if child.module else []))
                else:
                    name = child.module or ""
                found.append(((name,) + tuple(f"{name}.{a.name}" for a in child.names),
                              child.lineno, kind))
            elif isinstance(child, ast.Call):
                name = _dynamic_import(child)
                if name is not None:
                    found.append(((name,), child.lineno, kind))
            visit(child, kind)

    # a statement wrapped in a Module above is visited as the module's own child
    visit(tree, "module")
    return found


def import_graph(root: Path = PACKAGE_DIR) -> dict[str, dict[str, Edge]]:
    """``{module: {imported ndclf module: Edge}}`` of every import under ``root``.

    ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``.
    The implicit import of a module's parent packages is not an edge (Python handles it; see
    :func:`upward_imports` for the one rule it takes part in).
    """
    files = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, dict[str, Edge]] = {}
    prefix = root.name
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        edges: dict[str, Edge] = {}
        for names, line, kind in all_imports(tree, module, path.name == "__init__.py"):
            base, candidates = names[0], names[1:]
            if base != prefix and not base.startswith(prefix + "."):
                continue
            targets = [c if c in files else base for c in candidates] or [base]
            for target in targets:
                old = edges.get(target)
                if old is None or KINDS.index(kind) < KINDS.index(old.kind):
                    edges[target] = Edge(line, kind)
        edges.pop(module, None)
        graph[module] = edges
    return graph


# ------------------------------------------------------------------------------------ rules

def floor_of(module: str) -> int:
    """Floor of a dotted ``ndclf`` module name: the longest path of :data:`FLOORS` that
    prefixes it (KeyError for a module of a package without a floor)."""
    parts = module.split(".")[1:]
    for k in range(len(parts), 0, -1):
        key = ".".join(parts[:k])
        if key in FLOORS:
            return FLOORS[key]
    if not parts:
        return FLOORS[""]
    raise KeyError(module)


def parents(module: str) -> list[str]:
    """The packages Python imports before ``module``, outermost first (``ndclf.a.b`` ->
    ``["ndclf", "ndclf.a"]``)."""
    parts = module.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def upward_imports(graph, known=KNOWN_UPWARD) -> list[tuple[str, str, int, str]]:
    """``(importer, imported, line, how)`` of every import of a higher floor, those in ``known``
    left out. ``how`` is the edge's kind, or ``"via <package>"``: a module-level import of a
    parent package of ``importer`` (it runs whenever ``importer`` is imported)."""
    bad = []
    for a, edges in sorted(graph.items()):
        for b, edge in sorted(edges.items()):
            if floor_of(b) > floor_of(a) and (a, b) not in known:
                bad.append((a, b, edge.line, edge.kind))
        for package in parents(a):
            for b, edge in sorted(graph.get(package, {}).items()):
                if edge.kind == "module" and floor_of(b) > floor_of(a) and (a, b) not in known:
                    bad.append((a, b, edge.line, f"via {package}"))
    return bad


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
    """The parser sees the package and every kind of import."""
    assert len(graph) > 50
    assert graph["ndclf.rl.envs"]["ndclf.systems.task"].kind == "module"
    assert graph["ndclf.neural.dclf"]["ndclf.grid_solver.value_grid"].kind == "module"
    assert "ndclf.study.stats" in graph["ndclf.study.plots"]      # from ndclf.study import stats
    # lazy, inside make_shaped_env
    assert graph["ndclf.rl.gym_shaping"]["ndclf.rl.shaping"].kind == "local"
    # importlib.import_module(f"ndclf.commands.{name}")
    assert graph["ndclf.cli"]["ndclf.commands"].kind == "local"
    # the CLF check takes any solved grid; it does not import ValueGrid, even for annotations
    assert "ndclf.grid_solver.value_grid" not in graph["ndclf.grid_solver.clf_check"]
    kinds = {e.kind for edges in graph.values() for e in edges.values()}
    assert kinds == {"module", "local", "type_checking"}, kinds
    # the only TYPE_CHECKING imports of ndclf: the config's section classes, for its annotations
    # (ExperimentConfig.annotation_names imports them at run time; they run down the floors)
    typed = {(a, b) for a, edges in graph.items() for b, e in edges.items()
             if e.kind == "type_checking"}
    assert typed == {("ndclf.config", m) for m in (
        "ndclf.grid_solver.settings", "ndclf.neural.settings", "ndclf.rl.settings",
        "ndclf.study_settings")}, typed


def test_every_package_has_a_floor(graph):
    missing = []
    for m in graph:
        try:
            floor_of(m)
        except KeyError:
            missing.append(m)
    assert not missing, f"modules of a package without a floor in FLOORS: {sorted(missing)}"


def test_imports_run_down_the_floors(graph):
    bad = upward_imports(graph)
    assert not bad, "imports of a higher floor:\n" + "\n".join(
        f"  {a} (floor {floor_of(a)}) imports {b} (floor {floor_of(b)}), line {line} ({how})"
        for a, b, line, how in bad)


def test_no_import_cycles(graph):
    found = cycles(graph)
    assert not found, f"import cycles: {found}"


def test_known_exceptions_still_exist(graph):
    """An allow-list entry whose edge or cycle has gone must be removed, not left to mask."""
    assert all(isinstance(r, str) and r for r in KNOWN_UPWARD.values())
    assert all(isinstance(r, str) and r for r in KNOWN_CYCLES.values())
    found = {(a, b) for a, b, _, _ in upward_imports(graph, known={})}
    stale = [e for e in KNOWN_UPWARD if e not in found]
    assert not stale, f"stale KNOWN_UPWARD entries: {stale}"
    found_cycles = {frozenset(c) for c in cycles(graph, known={})}
    stale_cycles = [sorted(c) for c in KNOWN_CYCLES if c not in found_cycles]
    assert not stale_cycles, f"stale KNOWN_CYCLES entries: {stale_cycles}"


# ------------------------------------------------------------------------ the test of the test

def test_rules_catch_an_injected_violation(graph, monkeypatch):
    """A fake upward edge of each kind and a fake cycle through a lazy import, in the parsed
    graph, are reported."""
    for kind in KINDS:
        g = {k: dict(v) for k, v in graph.items()}
        g["ndclf.systems.base"]["ndclf.rl.envs"] = Edge(1, kind)
        assert ("ndclf.systems.base", "ndclf.rl.envs", 1, kind) in upward_imports(g)
    g = {k: dict(v) for k, v in graph.items()}
    g["ndclf.grid_solver.grid"]["ndclf.grid_solver.value_grid"] = Edge(1, "local")
    assert any({"ndclf.grid_solver.grid", "ndclf.grid_solver.value_grid"} <= set(c)
               for c in cycles(g))
    # a module set below its package: an import the package adds runs on its behalf
    monkeypatch.setitem(FLOORS, "study.settings", 7)
    g = {k: dict(v) for k, v in graph.items()}
    g["ndclf.study"]["ndclf.study.runner"] = Edge(1, "module")
    assert ("ndclf.study.settings", "ndclf.study.runner", 1, "via ndclf.study") \
        in upward_imports(g)
    assert ("ndclf.study.settings", "ndclf.study.runner", 1, "via ndclf.study") \
        not in upward_imports(graph)
    assert not cycles(graph)


def test_parser_on_a_fake_package(tmp_path):
    """Every kind of import counts: plain, ``from``, relative, in a class body, inside a
    function, under TYPE_CHECKING, ``importlib.import_module``."""
    root = tmp_path / "ndclf"
    for folder in ("systems", "rl", "grid_solver", "commands"):
        (root / folder).mkdir(parents=True)
        (root / folder / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "rl" / "envs.py").write_text("X = 1\n")
    (root / "rl" / "sac.py").write_text("Y = 1\n")
    (root / "rl" / "ppo.py").write_text("Z = 1\n")
    (root / "commands" / "train.py").write_text("")
    (root / "grid_solver" / "grid.py").write_text("from . import other\n")
    (root / "grid_solver" / "other.py").write_text(
        "def f():\n    import ndclf.grid_solver.grid\n")
    (root / "systems" / "base.py").write_text(
        "import importlib\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from ndclf.rl import sac\n"
        "def f():\n    import ndclf.rl.envs\n"
        "class C:\n    from ndclf.rl.ppo import Z\n"
        "def g(name):\n    return importlib.import_module(f'ndclf.commands.{name}')\n")
    g = import_graph(root)
    assert g["ndclf.systems.base"] == {
        "ndclf.rl.sac": Edge(4, "type_checking"), "ndclf.rl.envs": Edge(6, "local"),
        "ndclf.rl.ppo": Edge(8, "module"), "ndclf.commands": Edge(10, "local")}
    assert sorted(upward_imports(g, known={})) == [
        ("ndclf.systems.base", "ndclf.commands", 10, "local"),
        ("ndclf.systems.base", "ndclf.rl.envs", 6, "local"),
        ("ndclf.systems.base", "ndclf.rl.ppo", 8, "module"),
        ("ndclf.systems.base", "ndclf.rl.sac", 4, "type_checking")]
    assert g["ndclf.grid_solver.grid"] == {"ndclf.grid_solver.other": Edge(1, "module")}
    assert cycles(g) == [["ndclf.grid_solver.grid", "ndclf.grid_solver.other"]]


def test_floor_of_takes_the_longest_path():
    assert floor_of("ndclf") == 0 and floor_of("ndclf.validation") == 0
    assert floor_of("ndclf.study_settings") == 7 and floor_of("ndclf.study.settings") == 8
    assert floor_of("ndclf.study") == 8
    assert floor_of("ndclf.study.runner") == 8 and floor_of("ndclf.commands.train") == 9
    assert floor_of("ndclf.potentials.registry") == 5 < floor_of("ndclf.rl.settings") == 6
    with pytest.raises(KeyError):
        floor_of("ndclf.nowhere.module")


def test_the_training_loop_has_one_owner(graph):
    """``ndclf.rl.train`` owns the training loop: no module of ``rl`` imports it, so the pieces
    it calls (``rl/loop.py``'s leaves, the agents, records, checkpoint …) never call back into
    it and a run's config does not go back and forth between train.py and loop.py."""
    importers = sorted(a for a, edges in graph.items()
                       if a.startswith("ndclf.rl") and "ndclf.rl.train" in edges)
    assert not importers, importers
