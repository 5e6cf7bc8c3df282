"""Every name a module of ``ndclf`` lists in ``__all__`` resolves: ``from <module> import *`` and
``getattr(module, name)`` work (``ndclf.rl`` exports lazily, through its ``__getattr__``; a name
whose module no longer defines it fails here, as ``ShapingSourceError`` did when it left
``rl/train.py``)."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "ndclf"


def _modules_with_all() -> list[str]:
    """Dotted names of the modules whose source assigns ``__all__`` at module level."""
    out = []
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if any(isinstance(node, (ast.Assign, ast.AnnAssign)) and any(
                isinstance(t, ast.Name) and t.id == "__all__"
                for t in (node.targets if isinstance(node, ast.Assign) else [node.target]))
               for node in tree.body):
            parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
            out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


MODULES = _modules_with_all()


def test_the_packages_are_found():
    assert {"ndclf.rl", "ndclf.potentials", "ndclf.neural", "ndclf.control",
            "ndclf.grid_solver", "ndclf.systems", "ndclf.study"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_every_name_in_all_resolves(name):
    module = importlib.import_module(name)
    missing = []
    for attr in module.__all__:
        try:
            getattr(module, attr)
        except AttributeError as exc:
            missing.append(f"{attr} ({exc})")
    assert not missing, f"{name}.__all__ names what it does not have: {missing}"
    assert len(set(module.__all__)) == len(module.__all__), f"{name}.__all__ repeats a name"
