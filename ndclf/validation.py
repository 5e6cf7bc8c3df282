"""Checks shared by the settings dataclasses of every layer (no dependencies beyond the stdlib).

Each check reads ``getattr(obj, name)`` and raises ``ValueError`` naming the field and what is
allowed; the config loader prefixes the section path (``rl.sac.batch_size``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, fields


def check_number(obj, name: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open=False,
                 hi_open=False, allow_none=False, finite=False) -> None:
    """A real number (not bool, not NaN; finite if asked) in the interval given by lo, hi."""
    v = getattr(obj, name)
    if v is None and allow_none:
        return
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
