"""The settings layer of every floor: one parser (mapping -> dataclass) and one family of checks.

Stdlib only at module level, so that settings modules import it and configs load fast.

* :func:`from_dict` builds a settings dataclass from a mapping (a YAML section), driven by the
  field annotations: lists become tuples for tuple fields, ``Optional`` admits null,
  ``Literal`` fields take one of their values, numbers YAML 1.1 read as strings (``1e5``) are
  numbers, nested dataclasses are built from nested mappings; unknown keys are refused. It then
  calls the dataclass's ``validate()``. Every error is a :class:`ConfigError` naming the field
  (``rl.sac.batch_size: ...``) and what is allowed. :func:`parse_settings` is the entry point
  for "None, an instance or a mapping" arguments.
* The ``check_*`` functions are what ``validate()`` methods call: each reads
  ``getattr(obj, name)`` and raises ``ValueError`` whose message starts with the field name
  (``"dt must be in (0.0, 1.0], got 5"``), so the parser can prefix the section path
  (:func:`field_message`).

One finiteness rule: a float setting is finite (no NaN, no ±inf) unless its field documents what
inf means and its check passes ``allow_inf=True``; :func:`check_finite_fields` applies the rule to
every float field of a dataclass at once (the env settings of a user's own system).

Choice tuples (``ALGOS``, ``SHAPING_MODES`` …) are ``typing.get_args`` of the ``Literal`` the field
is annotated with, so a choice is spelled once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import types
import typing
from dataclasses import asdict, fields
from typing import Any, Mapping, Optional, Sequence, Union


class ConfigError(ValueError):
    """A config value is missing, unknown, of the wrong type or out of range (the message names
    the field, e.g. ``rl.sac.batch_size``, and what is allowed)."""


# ---------------------------------------------------------------------------- the parser
def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin is Union or origin is types.UnionType:
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if tp is type(None):
        return "null"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (list, tuple, Sequence):
        args = typing.get_args(tp)
        return f"list of {_type_name(args[0])}" if args else "list"
    if origin is dict:
        return "mapping"
    return getattr(tp, "__name__", str(tp))


#: numbers YAML 1.1 (PyYAML) reads as strings: no dot before the exponent (``1e5``, ``3E-4``)
_YAML11_NUMBER = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)[eE][+-]?\d+$")


def yaml11_number(value: Any) -> Any:
    """``value`` as a float where it is a string YAML 1.1 failed to read as a number (``"1e5"``,
    which YAML 1.2 and JSON read as 100000.0), else unchanged."""
    if isinstance(value, str) and _YAML11_NUMBER.match(value.strip()):
        return float(value)
    return value


def _coerce(value: Any, tp, where: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert it (dicts -> dataclasses)."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1 and isinstance(value, Mapping):
            raise errors[0]  # Optional[<settings>] given a mapping: its own field-named error
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: got {value!r}; allowed values: "
                              + ", ".join(repr(a) for a in allowed))
        return value
    if origin in (list, Sequence) or tp is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        (arg,) = typing.get_args(tp) or (Any,)
        return [_coerce(v, arg, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} entries, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(tp):
        if dataclasses.is_dataclass(value) and isinstance(value, tp):
            return value
        return from_dict(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp in (int, float):
        value = yaml11_number(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    return value


@functools.lru_cache(maxsize=None)
def _cached_hints(cls) -> dict:
    names = getattr(cls, "annotation_names", None)
    return typing.get_type_hints(cls, localns=names() if names is not None else None)


def type_hints(cls) -> dict:
    """``typing.get_type_hints(cls)``, computed once per class (the string annotations of a
    settings dataclass are evaluated on every parse otherwise: most of a config load's time). A
    copy: callers may not change the cached one.

    A class whose annotations name classes its module imports only under ``TYPE_CHECKING``
    gives them with a static method ``annotation_names()`` (``{name: class}``), the namespace
    they are resolved in (``ndclf.config.ExperimentConfig``)."""
    return dict(_cached_hints(cls))


def from_dict(cls, data: Optional[dict], where: str = "config"):
    """Build the dataclass ``cls`` from a mapping, strictly.

    Unknown keys and wrong types raise :class:`ConfigError` naming ``where.key``. Missing keys take
    the dataclass defaults. After construction, a ``validate()`` method on ``cls`` (if any) is
    called; a ``ValueError`` it raises is re-raised as a ConfigError prefixed with ``where``.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {data!r}")
    hints = type_hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; "
                          f"allowed keys: {', '.join(names)}")
    kwargs = {}
    for name, f in names.items():
        if name in data:
            kwargs[name] = _coerce(data[name], hints[name], f"{where}.{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}.{name}: required key is missing")
    try:
        obj = cls(**kwargs)
        if hasattr(obj, "validate"):
            obj.validate()
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(field_message(where, exc, names)) from exc
    return obj


def field_message(where: str, exc: Exception, names) -> str:
    """``"<where>.<field>: <message>"`` when the message of ``exc`` starts with one of the field
    ``names`` (the settings checks write ``"gamma must be …"``), else ``"<where>: <message>"``."""
    msg = str(exc)
    head = msg.split(" ", 1)[0]
    if head.endswith(":") and head[:-1] in names:  # "device: 'gpu0' is not a torch device"
        return f"{where}.{head[:-1]}: {msg.split(' ', 1)[1] if ' ' in msg else ''}"
    if head.rstrip(":") in names:
        return f"{where}.{head.rstrip(':')}: {msg}"
    return f"{where}: {msg}"


def parse_settings(cls, value: Union[None, Mapping[str, Any], Any], where: str):
    """A validated ``cls`` from ``None`` (its defaults), an instance (validated as it is: code
    that builds one skipped the parser) or a mapping of its fields (:func:`from_dict`).

    Raises:
        ConfigError: an unknown key, a wrong type or a bad value, naming ``where.field``;
            a value of any other type, naming ``where`` and the accepted forms.
    """
    if isinstance(value, cls):
        try:
            value.validate()
        except ValueError as exc:
            raise ConfigError(field_message(where, exc, [f.name for f in fields(cls)])) from None
        return value
    if value is None or isinstance(value, Mapping):
        return from_dict(cls, dict(value or {}), where)
    raise ConfigError(f"{where}: expected a {cls.__name__}, a mapping of its fields or None, "
                      f"got {type(value).__name__}")



def to_dict(obj) -> Any:
    """Dataclasses (nested) -> plain dicts/lists, for YAML/JSON records of resolved configs."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


# ---------------------------------------------------------------------------- the checks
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


def check_pair(obj, name: str, lo: float = -math.inf, hi: float = math.inf) -> None:
    """An ordered pair ``(a, b)`` of finite real numbers with ``lo <= a <= b <= hi`` (a range such
    as a start distance; a list is accepted as well as a tuple)."""
    v = getattr(obj, name)
    if (not isinstance(v, (tuple, list)) or len(v) != 2 or not all(
            isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e)
            for e in v)):
        raise ValueError(f"{name} must be a pair (lo, hi) of finite numbers, got {v!r}")
    if not lo <= v[0] <= v[1] <= hi:
        raise ValueError(f"{name} must satisfy {lo} <= lo <= hi <= {hi}, got {v!r}")


def check_vector(obj, name: str, allow_none=False, what: str = "one per state") -> None:
    """A non-empty list (or tuple) of finite real numbers (``what`` says what each entry is, for
    the message); lengths are checked where the system is known."""
    v = getattr(obj, name)
    if v is None and allow_none:
        return
    if not isinstance(v, (tuple, list)) or not v or not all(
            isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e)
            for e in v):
        raise ValueError(f"{name} must be a list of finite numbers ({what})"
                         f"{' or null' if allow_none else ''}, got {v!r}")


def check_device(obj, name: str) -> None:
    """A torch device string this machine has: ``"cpu"``, ``"cuda"`` / ``"cuda:<index>"`` (with
    a usable CUDA device of that index) or ``"mps"`` (where available). Imports torch on call.

    Raises:
        ValueError: ``"<name>: '<value>' …; allowed: …"`` (the parser turns it into
            ``<section>.<name>: …``).
    """
    v = getattr(obj, name)
    allowed = "allowed: 'cpu', 'cuda', 'cuda:<index>', 'mps'"
    if not isinstance(v, str) or not v:
        raise ValueError(f"{name}: {v!r} is not a torch device string; {allowed}")
    import torch
    try:
        dev = torch.device(v)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"{name}: {v!r} is not a torch device; {allowed}") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{name}: {v!r} but this torch build has no usable CUDA device "
                             f"(torch {torch.__version__}); use 'cpu'")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"{name}: {v!r} but only {torch.cuda.device_count()} CUDA "
                             f"device(s) are visible")
    elif dev.type == "mps":
        if not (hasattr(torch.backends, "mps") and torch.backends.mps.is_available()):
            raise ValueError(f"{name}: {v!r} but MPS is not available; use 'cpu'")
    elif dev.type != "cpu":
        raise ValueError(f"{name}: {v!r}; {allowed}")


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
