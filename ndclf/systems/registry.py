"""Find a system by name: a built-in name, an import path or a Python file.

A system spec (the ``system:`` of a config) is one of:

* a built-in name, ``"dubins" | "lunar_lander" | "drone"`` (:data:`SYSTEM_NAMES`);
* an import path ``"package.module:function"`` (the module must be importable);
* a file path ``"path/to/file.py:function"``, relative to ``base_dir`` (the config's folder) when
  not absolute; the file is imported as a module of its own, once per absolute path.

The function takes no arguments and returns a :class:`~ndclf.systems.ControlAffineSystem` or a
:class:`~ndclf.systems.definition.SystemDefinition` (the model plus its RL task).
:func:`get_definition` returns the definition, :func:`get_system` the model alone.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from pathlib import Path
from typing import Callable, Optional, Union

from ndclf.systems.definition import SystemDefinition, as_definition

_BUILT_IN: dict[str, str] = {
    "dubins": "ndclf.systems.dubins:make_system",
    "lunar_lander": "ndclf.systems.lunar_lander:make_system",
    "drone": "ndclf.systems.drone:make_system",
}

SYSTEM_NAMES: tuple[str, ...] = tuple(_BUILT_IN)
"""The built-in names :func:`get_system` knows, in the paper's order."""

PathLike = Union[str, os.PathLike]


class SystemSpecError(KeyError):
    """A system spec that names no system (unknown name, missing file, bad function)."""

    def __str__(self) -> str:  # KeyError would print the repr of the message
        return str(self.args[0]) if self.args else ""


def is_file_spec(spec: str) -> bool:
    """True for ``"….py:function"`` specs."""
    return isinstance(spec, str) and ":" in spec and spec.rsplit(":", 1)[0].endswith(".py")


def resolve_spec(spec: str, base_dir: Optional[PathLike] = None) -> str:
    """``spec`` with a relative file path made absolute against ``base_dir`` (default: the
    current folder); other specs unchanged."""
    if not is_file_spec(spec):
        return spec
    path, func = spec.rsplit(":", 1)
    full = Path(path).expanduser()
    if not full.is_absolute():
        full = Path(base_dir or ".") / full
    return f"{full.resolve()}:{func}"


def _load_file_module(path: Path):
    key = "ndclf_user_system_" + path.stem + "_" + hashlib.sha1(str(path).encode()).hexdigest()[:10]
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, path)
    if spec is None or spec.loader is None:
        raise SystemSpecError(f"system file {str(path)!r} cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[key]
        raise
    return module


def _factory(spec: str, base_dir: Optional[PathLike]) -> Callable[[], object]:
    if not isinstance(spec, str) or not spec:
        raise SystemSpecError(f"system must be a non-empty string, got {spec!r}")
    if spec in _BUILT_IN:
        spec = _BUILT_IN[spec]
    elif ":" not in spec:
        raise SystemSpecError(
            f"unknown system {spec!r}; known systems: {', '.join(SYSTEM_NAMES)}, or "
            f"'package.module:function' or 'file.py:function' (a file beside the config)")
    target, func = spec.rsplit(":", 1)
    if not func.isidentifier():
        raise SystemSpecError(f"system {spec!r}: {func!r} after ':' is not a function name")
    if is_file_spec(spec):
        path = Path(resolve_spec(spec, base_dir).rsplit(":", 1)[0])
        if not path.is_file():
            raise SystemSpecError(f"system {spec!r}: file {str(path)!r} does not exist "
                                  f"(relative paths are read from the config's folder)")
        module = _load_file_module(path)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise SystemSpecError(f"system {spec!r}: cannot import module {target!r} ({exc})") \
                from exc
    fn = getattr(module, func, None)
    if not callable(fn):
        raise SystemSpecError(f"system {spec!r}: module {target!r} has no function {func!r}")
    return fn


def get_definition(spec: str, base_dir: Optional[PathLike] = None) -> SystemDefinition:
    """The :class:`SystemDefinition` of a system spec (module docstring), freshly built.

    Raises:
        SystemSpecError (a KeyError): unknown name, missing file or module, no such function, or
            a function that returns neither a model nor a definition (the message names which).
    """
    fn = _factory(spec, base_dir)
    try:
        return as_definition(fn(), where=f"system {spec!r}")
    except TypeError as exc:
        raise SystemSpecError(str(exc)) from exc


def get_system(name: str, base_dir: Optional[PathLike] = None):
    """A fresh instance of the system ``name`` (a built-in name or a spec, see the module
    docstring) with its default (documented) parameters.

    Raises:
        KeyError: ``name`` names no system (the message lists the built-in names and the forms).
    """
    return get_definition(name, base_dir).system
