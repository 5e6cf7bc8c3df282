"""The registry of the kinds of W: :class:`PotentialKind`, :func:`register`, and the questions
every command asks a kind through it (its files, its grids, its loader, its controllers).

Kept free of heavy imports at module level (no torch): ``ndclf.rl.settings`` reads the kinds'
names and default combinations from here while a config loads. The loaders import the solver,
neural and control floors lazily.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Optional, Union

#: the ``--W`` names of ``ndclf control`` before they became the kinds' own (a CLI contract,
#: kept as accepted aliases): old name -> ``<kind>`` or ``<kind>-<combine>``
CONTROL_ALIASES = {"sum": "dclf-sum", "max": "dclf-max", "grid_sum": "dclf_grid-sum",
                   "grid_max": "dclf_grid-max", "full": "clvf"}
#: the controllers of :mod:`ndclf.control`: the CLF-QP, the greedy (bang-bang on ∇W·G) and the
#: one-step lookahead argmin_u W(F_Δ(x, u)) at the env's own period
CONTROLLERS = ("qp", "greedy", "lookahead")


class ShapingSourceError(FileNotFoundError):
    """The W that ``rl.shaping`` asks for is not on disk (names the missing file and the fix)."""


@dataclass(frozen=True)
class GridJob:
    """One grid ``ndclf solve CONFIG`` writes for a kind: ``<grid_dir>/<stem>.pt``.

    Attributes:
        stem: the file stem, also the name ``ndclf solve --only`` takes.
        solver: ``"clvf"`` (the CLVF march of :func:`ndclf.grid_solver.solve_clvf`),
            ``"reach"`` (minimum time to reach, :func:`ndclf.grid_solver.solve_reach_time`) or
            ``"sampled"`` (the sampled-data minimum time at the env's control period,
            :func:`ndclf.grid_solver.sampled.solve_sampled_time`, on the reach targets),
            both run by ``ndclf solve`` with the config's solver settings; or a callable
            ``(cfg, system, path) -> report row`` (a dict with at least ``name``, ``shape``,
            ``converged``, ``residual``, ``iterations``, ``wall_time``) that solves and saves the
            grid itself.
        subsystem: the ``subsystems:`` entry the grid is on (its name), or None for the
            ``full_grid:`` (``"clvf"`` / ``"reach"``; a callable ignores it).
    """

    stem: str
    solver: Union[str, Callable]
    subsystem: Optional[str] = None


def _no_files(cfg) -> dict:
    return {}


def _no_grids(cfg) -> list:
    return []


def _nothing_to_fix(cfg) -> str:
    return "nothing to make"


@dataclass(frozen=True)
class PotentialKind:
    """One kind of W: everything the package needs to know about it, in one entry.

    Attributes:
        name: the ``rl.shaping`` value (also ``rl.explore.potential`` and ``ndclf control --W``).
        combine: the combination of subsystem values it uses when ``rl.combine`` is None
            (``"sum"``, ``"max"``; None: nothing is combined, one full-state W).
        files: ``cfg -> {key: Path}``, every file W is read from, keyed ``checkpoint_dir/<file>``
            or ``grid_dir/<file>`` (the run fingerprint hashes them; a grid file by content).
        sections: the config sections W depends on besides ``rl`` (a study compares them before
            reusing a recorded run; ``()``: none, e.g. fitted networks already on disk).
        grids: ``cfg -> [GridJob]``, the grids ``ndclf solve CONFIG`` writes for this kind when
            the config asks for them (``[]`` when it does not, or the kind reads no grid).
        load: ``(cfg, combine) -> W`` (combine None: :attr:`combine`, or what the files
            record); W maps full states ``(B, n)`` to ``(B,)`` and has ``value_and_grad`` for
            the controllers. None only for ``"none"``.
        fix: ``cfg -> str``, what to run when a file is missing (quoted in the error).
        check: ``cfg -> None`` raising :class:`ShapingSourceError` naming the missing file and
            the fix (None: every file of :attr:`files` must exist).
        fit: it reads the fitted networks (``ndclf fit``; ``ndclf run`` fits them when missing).
        certified: W is clipped at the certified level of ``ndclf check`` (which it then needs).
        check_backend: the ``check.json`` backend whose certified level ``ndclf control``
            reports for this kind (``"network"``, ``"grid"``; None: none).
        controls: the ``ndclf control`` variants run by default, ``<kind>`` (the combination
            ``rl.combine`` or :attr:`combine` gives) or ``<kind>-<combine>``; ``()``: none.
        decay_rate: ``(cfg, W) -> float``, the decay rate γ (1/s) the CLF-QP asks for with this
            W (None: the kind is not offered to ``ndclf control``).
        reach_target: W is a time to reach the ``reach:`` section's targets (0 on them): the
            model-based lookahead of an external env (``ndclf control``) counts a predicted
            landing in those targets as a success.
    """

    name: str
    combine: Optional[str] = None
    files: Callable = _no_files
    sections: tuple[str, ...] = ()
    grids: Callable = _no_grids
    load: Optional[Callable] = None
    fix: Callable = _nothing_to_fix
    check: Optional[Callable] = None
    fit: bool = False
    certified: bool = False
    check_backend: Optional[str] = None
    controls: tuple[str, ...] = ()
    decay_rate: Optional[Callable] = None
    reach_target: bool = False


#: every registered kind, by name, in registration order (``"none"`` first)
KINDS: dict[str, PotentialKind] = {}


def register(kind: PotentialKind, *, replace: bool = False) -> PotentialKind:
    """Add ``kind`` to the registry (ValueError if its name is taken, unless ``replace``);
    returns it. Its name must be a plain word (letters, digits, ``_``): it names run folders."""
    if not kind.name or not kind.name.replace("_", "").isalnum() or not kind.name.isascii():
        raise ValueError(f"a kind's name must be letters, digits and '_', got {kind.name!r}")
    if kind.name in KINDS and not replace:
        raise ValueError(f"kind {kind.name!r} is already registered")
    if kind.name != "none" and kind.load is None:
        raise ValueError(f"kind {kind.name!r} needs a loader")
    KINDS[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove a kind (a test's toy kind); KeyError if it is not registered."""
    if name == "none":
        raise ValueError("the kind 'none' cannot be removed")
    del KINDS[name]


def kind_names() -> tuple[str, ...]:
    """The ``rl.shaping`` values, ``"none"`` first."""
    return tuple(KINDS)


def kind_of(shaping: str) -> PotentialKind:
    """The registry entry of ``shaping`` (ValueError naming the allowed kinds)."""
    try:
        return KINDS[shaping]
    except (KeyError, TypeError):
        allowed = ", ".join(repr(k) for k in KINDS)
        raise ValueError(f"rl.shaping must be one of {allowed}; got {shaping!r}") from None


def default_combine(shaping: str) -> Optional[str]:
    """The combination kind ``shaping`` uses when ``rl.combine`` is None (None: nothing is
    combined). ValueError naming the kinds for an unknown one."""
    return kind_of(shaping).combine


class KindTable(Mapping):
    """A read-only view ``{kind name: getattr(entry, attr)}`` of the registry, always current
    (``DEFAULT_COMBINE``, ``W_SECTIONS``: the tables that used to be written out by hand)."""

    def __init__(self, attr: str):
        self._attr = attr

    def __getitem__(self, name: str):
        return getattr(KINDS[name], self._attr)

    def __iter__(self) -> Iterator[str]:
        return iter(list(KINDS))

    def __len__(self) -> int:
        return len(KINDS)

    def __repr__(self) -> str:
        return f"KindTable({self._attr!r}, {dict(self)!r})"


class KindNames(Sequence):
    """The registered kinds' names, ``"none"`` first, always current (``rl.settings.SHAPINGS``):
    a sequence that compares equal to the tuple of the same names."""

    def __getitem__(self, i):
        return tuple(KINDS)[i]

    def __len__(self) -> int:
        return len(KINDS)

    def __contains__(self, name) -> bool:
        return name in KINDS

    def __eq__(self, other) -> bool:
        return isinstance(other, (tuple, list, Sequence)) and tuple(self) == tuple(other)

    __hash__ = None

    def __repr__(self) -> str:
        return repr(tuple(KINDS))


#: every kind's name, ``"none"`` first (live)
NAMES = KindNames()
#: ``{kind: default combination}``
DEFAULT_COMBINE = KindTable("combine")
#: ``{kind: the config sections W depends on}``
W_SECTIONS = KindTable("sections")


# ---------------------------------------------------------------------------- files
def w_files(cfg, shaping: str) -> dict[str, Path]:
    """``{key: path}`` of the files W of ``shaping`` is read from (:attr:`PotentialKind.files`;
    ``{}`` for ``"none"``)."""
    return dict(kind_of(shaping).files(cfg))


def shaping_source(cfg) -> Optional[Path]:
    """The first file W is read from for ``cfg.rl.shaping`` (None for ``"none"``)."""
    files = w_files(cfg, cfg.rl.shaping)
    return next(iter(files.values()), None)


def check_kind_sources(cfg, shaping: str) -> None:
    """Raise :class:`ShapingSourceError` if the files W of ``shaping`` reads are missing (the
    message names them and the fix)."""
    kind = kind_of(shaping)
    if kind.load is None:
        return
    if kind.check is not None:
        kind.check(cfg)
        return
    missing = [str(p) for p in kind.files(cfg).values() if not Path(p).is_file()]
    if missing:
        raise ShapingSourceError(f"rl.shaping={shaping!r} needs {', '.join(missing)}, which "
                                 f"does not exist: {kind.fix(cfg)}, or set rl.shaping=none")


def check_shaping_source(cfg) -> None:
    """Raise :class:`ShapingSourceError` if the files ``rl.shaping`` needs are missing."""
    check_kind_sources(cfg, cfg.rl.shaping)


def load_kind(cfg, shaping: str, combine: Optional[str] = None):
    """W of kind ``shaping`` (None for ``"none"``), combined by ``combine`` where it applies
    (None: the kind's default or what its files record), its files checked first; a smooth
    maximum takes ``rl.combine_temperature``."""
    check_kind_sources(cfg, shaping)
    kind = kind_of(shaping)
    if kind.load is None:
        return None
    W = kind.load(cfg, combine)
    if getattr(W, "combine", None) == "smoothmax":
        W.temperature = float(cfg.rl.combine_temperature)
    return W


def load_potential(cfg):
    """W for ``cfg.rl.shaping`` (None for ``"none"``), combined by ``rl.combine`` where it
    applies (None: the kind's default); the files are checked first."""
    return load_kind(cfg, cfg.rl.shaping, cfg.rl.combine)


def potential_mismatch(W, system) -> Optional[str]:
    """Why ``W`` does not fit ``system`` (a ``ControlAffineSystem``), or None: the system name W
    records (``metadata["system"]`` or ``system_name``) differs, or its state dimension
    (``state_dim``, or a grid's ``ndim``) does. The message names both sides and the fix."""
    meta = getattr(W, "metadata", None) or {}
    name = meta.get("system") if isinstance(meta, dict) else None
    if name is None:
        name = getattr(W, "system_name", None) or None
    if name and name != system.name:
        return (f"W was made for system {name!r}, but the config's system is {system.name!r}; "
                f"point checkpoint_dir at {system.name}'s networks")
    dim = getattr(W, "state_dim", None)
    if dim is None and hasattr(W, "grid"):
        dim = W.grid.ndim
    if dim is not None and int(dim) != system.state_dim:
        return (f"W takes {int(dim)}-dimensional states, but system {system.name!r} has "
                f"{system.state_dim}")
    return None


# ---------------------------------------------------------------------------- the check report
def certified_level(cfg, backend: str, combine: str) -> Optional[float]:
    """The certified level c that ``ndclf check`` recorded in ``<checkpoint_path>/check.json``
    for ``backend`` (``"network"`` or ``"grid"``) and ``combine`` (inf where it recorded null:
    every sampled state certified); None where the file or the entry is missing or unreadable.
    The one reader of that level."""
    path = Path(cfg.checkpoint_path) / "check.json"
    try:
        level = json.loads(path.read_text())["results"][backend][combine]["certified"]["level"]
    except (OSError, KeyError, TypeError, json.JSONDecodeError):
        return None
    return math.inf if level is None else float(level)


# ---------------------------------------------------------------------------- controllers
def control_variants() -> tuple[str, ...]:
    """The ``ndclf control`` variants run by default: every kind's :attr:`~PotentialKind.controls`,
    in registry order."""
    return tuple(v for k in KINDS.values() for v in k.controls)


def control_names() -> tuple[str, ...]:
    """Every name ``ndclf control --W`` accepts: each offered kind, ``<kind>-<combine>`` for the
    combinations, and the old aliases (:data:`CONTROL_ALIASES`)."""
    from ndclf.neural.dclf import COMBINATIONS
    out = []
    for k in KINDS.values():
        if k.decay_rate is None:
            continue
        out.append(k.name)
        if k.combine is not None:
            out += [f"{k.name}-{c}" for c in COMBINATIONS]
    out += [a for a in CONTROL_ALIASES if a not in out]
    return tuple(dict.fromkeys(out))


def control_variant(name: str, rl_combine: Optional[str] = None) -> tuple[str, Optional[str]]:
    """``(kind, combine)`` of an ``ndclf control --W`` name: ``<kind>`` combines by
    ``rl_combine`` or the kind's default (as ``rl.shaping: <kind>`` would), ``<kind>-<combine>``
    by ``combine``; an old alias (``sum``, ``grid_max``, ``full`` …) maps as
    :data:`CONTROL_ALIASES` says. ValueError naming the allowed names otherwise."""
    canonical = CONTROL_ALIASES.get(name, name)
    kind_name, _, combine = canonical.partition("-")
    kind = KINDS.get(kind_name)
    if kind is None or kind.decay_rate is None or (combine and kind.combine is None) \
            or name not in control_names():
        raise ValueError(f"--W: unknown variant {name!r}; allowed: {', '.join(control_names())}")
    if kind.combine is None:
        return kind.name, None
    return kind.name, (combine or rl_combine or kind.combine)


def canonical_variant(name: str) -> str:
    """The kind's own name of an ``ndclf control`` variant (an old alias mapped, others as
    given): two rows of the same W are the same measurement whichever name ran them."""
    return CONTROL_ALIASES.get(name, name)


#: no shaping: W is absent (reads nothing, needs nothing)
NONE = register(PotentialKind("none"))
