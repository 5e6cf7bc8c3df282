"""Checks shared by the settings dataclasses of every layer (no dependencies beyond the stdlib).

Each check reads ``getattr(obj, name)`` and raises ``ValueError`` naming the field and what is
allowed; the config loader prefixes the section path (``rl.sac.batch_size``). One finiteness
rule: a float setting is finite (no NaN, no ±inf) unless its field documents what inf means
and its check passes ``allow_inf=True``; :func:`check_finite_fields` applies the rule to every
float field of a dataclass at once (the env settings of a config).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, fields
from typing import Any


class ConfigError(ValueError):
    """A config value is missing, unknown, of the wrong type or out of range (the message names
    the field, e.g. ``rl.sac.batch_size``, and what is allowed)."""


def field_message(where: str, exc: Exception, names) -> str:
    """``"<where>.<field>: <message>"`` when the message of ``exc`` starts with one of the field
    ``names`` (the settings checks write ``"gamma must be …"``), else ``"<where>: <message>"``."""
    msg = str(exc)
    head = msg.split(" ", 1)[0].rstrip(":")
    if head in names:
        return f"{where}.{head}: {msg}"
    return f"{where}: {msg}"


def to_dict(obj) -> Any:
    """Dataclasses (nested) -> plain dicts/lists, for YAML/JSON records of resolved configs."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def check_number(obj, name: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open=False,
                 hi_open=False, allow_none=False, finite=True, allow_inf=False) -> None:
    """A real number (not bool, not NaN) in the interval given by lo, hi, and finite: ±inf is
    refused unless ``allow_inf`` (only for a field whose docstring says what inf means).
    ``finite=False`` is the old spelling of ``allow_inf=True``."""
    v = getattr(obj, name)
    if v is None and allow_none:
        return
    finite = finite and not allow_inf
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or (
            finite and not math.isfinite(v)):
        raise ValueError(f"{name} must be a {'finite ' if finite else ''}number, got {v!r}")
    if (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
        left = "(" if lo_open else "["
        right = ")" if hi_open or hi == math.inf else "]"
        raise ValueError(f"{name} must be in {left}{lo}, {hi}{right}, got {v!r}")


def check_integer(obj, name: str, lo: int, allow_none=False) -> None:
    """An integer (not bool) >= lo."""
    v = getattr(obj, name)
    if v is None and allow_none:
        return
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")


def check_choice(obj, name: str, allowed) -> None:
    """One of ``allowed``."""
    v = getattr(obj, name)
    if v not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {v!r}")


def check_flag(obj, name: str) -> None:
    """A bool."""
    if not isinstance(getattr(obj, name), bool):
        raise ValueError(f"{name} must be true or false, got {getattr(obj, name)!r}")


def check_widths(obj, name: str) -> None:
    """A non-empty list of hidden-layer widths >= 1."""
    v = getattr(obj, name)
    if not isinstance(v, (list, tuple)) or not v or any(
            isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in v):
        raise ValueError(f"{name} must be a non-empty list of layer widths >= 1, got {v!r}")


def replace_validated(obj, label: str, **overrides):
    """A validated copy of the dataclass ``obj`` with some fields changed.

    Raises ValueError for names that are not fields (``unknown <label> setting(s) …; allowed: …``).
    """
    names = [f.name for f in fields(obj)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ValueError(f"unknown {label} setting(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(names)}")
    values = asdict(obj)
    values.update(overrides)
    return type(obj)(**values).validate()


def check_finite_fields(obj, where: str = "", allow_inf=()) -> None:
    """Every float of the dataclass ``obj`` is finite: its float fields and the floats inside
    list/tuple fields (``start_lo: [-2, -2, 0, 0]``); ``allow_inf`` names fields exempted.

    Raises:
        ValueError: ``"<where><field> must be finite, got inf"`` for the first one that is not.
    """
    for f in fields(obj):
        if f.name in allow_inf:
            continue
        v = getattr(obj, f.name)
        items = v if isinstance(v, (list, tuple)) else [v]
        for i, x in enumerate(items):
            if isinstance(x, float) and not math.isfinite(x):
                at = f"{f.name}[{i}]" if isinstance(v, (list, tuple)) else f.name
                raise ValueError(f"{where}{at} must be finite, got {x!r}")
