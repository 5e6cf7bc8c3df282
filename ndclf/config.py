"""Experiment configs: YAML in, validated dataclasses out.

One YAML file per experiment (``configs/dubins.yaml`` …) holds every setting of the pipeline:

.. code-block:: yaml

    experiment: dubins          # name used for output folders
    system: dubins              # built-in name, pkg.module:function or file.py:function
    output_dir: outputs/dubins  # grids, reports, runs go below this folder
    checkpoint_dir: checkpoints/dubins  # fitted networks (small, shipped)
    subsystems:                 # one grid per subsystem of the system's decomposition
      - {name: x1_theta, shape: [101, 72]}   # bounds default to the system's state box
    solver: {...}               # ndclf.grid_solver.SolverSettings
    fit: {...}                  # ndclf.neural.FitSettings
    rl: {...}                   # ndclf.rl.RLSettings
    reach: {subsystems: true, full: true}  # reach-time grids `ndclf solve` writes (optional)

Validation is strict: unknown keys, wrong types and bad values raise :class:`ConfigError` naming the
offending field (``rl.sac.batch_size``) and what is allowed, before any work starts. Overrides use
dotted paths: ``--set rl.gamma=0.9``; the value is parsed as YAML (``0.9``, ``[1, 2]``, ``true``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence

import yaml

from ndclf.files import atomic_write, atomic_write_text
# the one settings parser, its error and to_dict (ndclf.validation), as the config loader's names
from ndclf.validation import (ConfigError, check_finite_fields, check_flag,  # noqa: F401
                              check_integer,
                              check_number, field_message, from_dict, to_dict, yaml11_number)

if TYPE_CHECKING:  # the sections' classes, for annotations (imported at run time by
    # ExperimentConfig.annotation_names, so that importing this module does not import torch)
    from ndclf.grid_solver.settings import SolverSettings
    from ndclf.neural.settings import FitSettings
    from ndclf.rl.settings import RLSettings
    from ndclf.study_settings import StudySettings


def _merge(into: dict, value: dict) -> dict:
    """``value``'s keys written into ``into`` (nested mappings merged key by key), in place."""
    for k, v in value.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v
    return into


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """Apply ``key.sub=value`` overrides (values parsed as YAML) to a nested dict, in place.

    A mapping given for a key that holds a mapping is merged into it key by key
    (``--set "rl={algo: ppo}"`` is ``--set rl.algo=ppo``; it does not reset the rest of ``rl``
    to the defaults)."""
    for item in overrides or ():
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like section.key=value")
        path, raw = item.split("=", 1)
        keys = path.strip().split(".")
        if not path.strip() or any(not k.strip() for k in keys):
            raise ConfigError(f"override {item!r}: empty key in {path.strip()!r} (write "
                              f"section.key=value, e.g. rl.gamma=0.9)")
        keys = [k.strip() for k in keys]
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {item!r}: value is not valid YAML ({exc})") from exc
        node = data
        for k in keys[:-1]:
            if k in node and node[k] is None:
                raise ConfigError(f"override {item!r}: section {k!r} is empty (null) in the "
                                  f"config; give it a mapping, or leave the key out")
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {item!r}: {k!r} is not a section")
            node = nxt
        if isinstance(value, dict) and isinstance(node.get(keys[-1]), dict):
            _merge(node[keys[-1]], json.loads(json.dumps(value)))
        else:
            node[keys[-1]] = value
    return data


# ---------------------------------------------------------------------------- the experiment config
@dataclass
class SubsystemGridConfig:
    """The grid for one subsystem of the system's declared decomposition.

    ``name`` is a declared subsystem name; ``lo``/``hi`` default to the system's state box on
    those states (periodic axes from the system); ``shape`` is nodes per axis; ``solver``
    overrides fields of the experiment's ``solver:`` section for this grid only (for example
    ``{target_weights: [...], target_offset: 1.27}``).
    """

    name: str
    shape: list[int]
    lo: Optional[list[float]] = None
    hi: Optional[list[float]] = None
    solver: Optional[dict] = None


@dataclass
class ReachTargetConfig:
    """One entry of ``reach.targets``: the reach target of subsystem ``name``.

    The target is the largest LQR sublevel set around ``centre`` inside the box
    |zᵢ| ≤ ``half_widths[i]`` that the subsystem can hold
    (:func:`ndclf.grid_solver.reach.holdable_ellipsoid`); ``null`` half-widths leave a state free.
    ``centre`` (an equilibrium, default the system's built-in one or its goal) and ``control``
    (the control holding it, default the system's built-in one) are in the subsystem's state and
    control order. Every key but ``name`` falls back to the system's built-in target (drone,
    lunar_lander); a system without one needs ``half_widths`` and ``control``.
    """

    name: str
    half_widths: Optional[list[Optional[float]]] = None
    centre: Optional[list[float]] = None
    control: Optional[list[float]] = None

    def validate(self) -> None:
        """Raise ValueError naming the bad field and its allowed values."""
        import math
        if self.half_widths is not None:
            bad = [w for w in self.half_widths if w is not None and not (
                math.isfinite(w) and w > 0)]
            if bad or all(w is None for w in self.half_widths):
                raise ValueError(f"half_widths must be finite numbers > 0 or null, at least one "
                                 f"a number; got {self.half_widths!r}")
        for key in ("centre", "control"):
            val = getattr(self, key)
            if val is not None and not all(math.isfinite(v) for v in val):
                raise ValueError(f"{key} must be finite numbers, got {val!r}")


@dataclass
class ReachGridsConfig:
    """The ``reach:`` section: which minimum-time-to-reach grids ``ndclf solve`` writes.

    ``subsystems: true`` solves ``<grid_dir>/reach_<name>.pt`` for every entry of
    ``subsystems:`` (on that entry's grid, or on the entry of ``grids`` with its name), which
    ``rl.shaping: reach`` and ``ndclf control --W reach`` read; ``full: true`` solves
    ``<grid_dir>/reach_full.pt`` on the ``full_grid:`` (``rl.shaping: reach_full``,
    ``--W reach_full``). ``horizon`` is the longest time marched, s (``solve_reach_time``'s
    ``horizon``); both flags default to false (``ndclf solve`` then writes no reach grid).

    Targets: Dubins ‖p‖ ≤ ``rl.env.goal_radius`` on the full grid, its projection
    |xᵢ| ≤ goal_radius on a subsystem (a lower bound: the car cannot stop). Drone and Lunar
    Lander: per-subsystem sets that each subsystem can hold, built from the task's success
    (``ndclf.systems.drone.reach_targets``, ``ndclf.systems.lunar_lander.reach_targets``); the
    full target is their product. ``targets`` (a list of :class:`ReachTargetConfig`) replaces
    fields of those per subsystem, or defines them for a system without built-in ones.
    ``grids`` (entries as in ``subsystems:``: name, shape, lo, hi, solver) gives a subsystem a
    reach grid other than its CLVF grid. ``stay_in_box: true`` makes T the minimum time to reach
    without leaving the system's state box (where the RL envs terminate; reach-avoid,
    :func:`ndclf.grid_solver.reach.box_constraint`): it bites only on a reach grid whose box is
    larger than the state box (``grids`` lo/hi), nodes outside then never count as reached.
    """

    subsystems: bool = False
    full: bool = False
    horizon: float = 30.0
    stay_in_box: bool = False
    grids: list[SubsystemGridConfig] = field(default_factory=list)
    targets: list[ReachTargetConfig] = field(default_factory=list)
    #: also solve the sampled-data minimum time T_Δ (``reach_sampled_<name>.pt`` for the
    #: subsystems with ``subsystems: true``, ``reach_sampled_full.pt`` with ``full: true``) at the
    #: env's control period Δ = ``rl.env.dt`` (:mod:`ndclf.grid_solver.sampled`), same targets
    sampled: bool = False
    #: control samples per control axis of the sampled-data solve (>= 2: the box's vertices and
    #: evenly spaced interior values), plus the target's holding control
    control_samples: int = 11
    #: env steps a control is held in the sampled-data solve (1: the env's own task; k > 1
    #: solves the task of acting every k·Δ, an upper bound of T_Δ, for a Δ so short that one step
    #: stays inside its grid cell)
    hold_steps: int = 1
    #: a subsystem's grid for the sampled-data solve (entries as ``grids``; default its reach
    #: grid). Landing points off this grid count as leaving (T = horizon): T_Δ is then an upper
    #: bound, exact where optimal paths stay on the grid
    sampled_grids: list[SubsystemGridConfig] = field(default_factory=list)
    #: the sampled-data sweeps stop when no node moves by more than this, s
    sampled_tol: float = 1e-4

    def validate(self) -> None:
        """Raise ValueError naming the bad field and its allowed values."""
        for name in ("subsystems", "full", "stay_in_box", "sampled"):
            check_flag(self, name)
        check_number(self, "horizon", 0.0, lo_open=True)
        check_integer(self, "control_samples", 2)
        check_integer(self, "hold_steps", 1)
        check_number(self, "sampled_tol", 0.0, lo_open=True)
        for key in ("grids", "targets", "sampled_grids"):
            names = [e.name for e in getattr(self, key)]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"{key}: subsystem(s) {', '.join(dup)} listed more than once")

    @property
    def any(self) -> bool:
        """Whether any reach grid is asked for."""
        return self.subsystems or self.full

    def grid_for(self, spec: "SubsystemGridConfig") -> "SubsystemGridConfig":
        """The reach grid of a ``subsystems:`` entry: its ``grids`` entry, else ``spec``."""
        return next((g for g in self.grids if g.name == spec.name), spec)

    def sampled_grid_for(self, spec: "SubsystemGridConfig") -> "SubsystemGridConfig":
        """The sampled-data grid of a ``subsystems:`` entry: its ``sampled_grids`` entry, else its
        reach grid (:meth:`grid_for`)."""
        return next((g for g in self.sampled_grids if g.name == spec.name), self.grid_for(spec))


def reach_systems() -> tuple[str, ...]:
    """The built-in systems whose definition has reach targets (``reach_targets``: the goal sets
    of the reach grids, ``ndclf.commands.solve``), in :data:`ndclf.systems.SYSTEM_NAMES` order."""
    from ndclf.systems import SYSTEM_NAMES, get_definition
    return tuple(n for n in SYSTEM_NAMES if get_definition(n).reach_targets is not None)


def _section_types():
    # Imported here so that `ndclf.config` stays importable (for its helpers) while a layer's
    # settings module is being edited; the classes are the layers' own dataclasses.
    from ndclf.grid_solver.settings import SolverSettings
    from ndclf.neural.settings import FitSettings
    from ndclf.rl.settings import RLSettings
    return SolverSettings, FitSettings, RLSettings


@dataclass
class ExperimentConfig:
    """A whole experiment: system, subsystem grids, solver, fit and RL settings."""

    experiment: str
    system: str
    subsystems: list[SubsystemGridConfig] = field(default_factory=list)
    output_dir: Optional[str] = None
    checkpoint_dir: Optional[str] = None
    # the layers' sections: set by the loader (their defaults when the key is absent); None
    # only in a config built by hand without them
    solver: Optional[SolverSettings] = None
    fit: Optional[FitSettings] = None
    rl: Optional[RLSettings] = None
    full_grid: Optional[SubsystemGridConfig] = None
    study: Optional[StudySettings] = None  # the `study:` section, None when absent
    reach: ReachGridsConfig = field(default_factory=ReachGridsConfig)  # reach grids to solve

    @staticmethod
    def annotation_names() -> dict:
        """The classes the section annotations name, imported only for type checking at module
        level (``ndclf.grid_solver`` and ``ndclf.neural`` import torch): the namespace
        :func:`ndclf.validation.type_hints` resolves this class's annotations in."""
        SolverSettings, FitSettings, RLSettings = _section_types()
        from ndclf.study_settings import StudySettings
        return {"SolverSettings": SolverSettings, "FitSettings": FitSettings,
                "RLSettings": RLSettings, "StudySettings": StudySettings}

    @property
    def output_path(self) -> Path:
        """Folder for grids, reports and runs (default ``outputs/<experiment>``)."""
        return Path(self.output_dir or os.path.join("outputs", self.experiment))

    @property
    def system_name(self) -> str:
        """The system's own name (``"dubins"``; for a spec such as ``my_robot.py:make_system``
        the ``name`` its model declares)."""
        cached = self.__dict__.get("_system_name")
        if cached is None:
            from ndclf.systems import get_system
            cached = self.__dict__["_system_name"] = get_system(self.system).name
        return cached

    @property
    def env_settings(self):
        """The system's env settings (an instance of its definition's ``env_settings``
        dataclass), parsed from ``rl.env`` once, when the config was loaded; None for a system
        without an RL env. ``rl.env`` itself stays the section as typed (what records hold)."""
        if "_env_settings" not in self.__dict__:  # a config not built by the loader
            from ndclf.systems import get_definition
            _resolve_env_settings(self, get_definition(self.system), "config")
        return self.__dict__["_env_settings"]

    @property
    def checkpoint_path(self) -> Path:
        """Folder of the fitted networks (default ``checkpoints/<system name>``)."""
        return Path(self.checkpoint_dir or os.path.join("checkpoints", self.system_name))

    def solver_for(self, grid: SubsystemGridConfig):
        """The solver settings of one grid: the ``solver:`` section with the grid's overrides."""
        return self.solver.replace(**grid.solver) if grid.solver else self.solver

    @property
    def grid_dir(self) -> Path:
        """Folder of the solved subsystem grids (``<output_dir>/grids``)."""
        return self.output_path / "grids"


def _check_solver_overrides(cfg: ExperimentConfig, grid: SubsystemGridConfig, where: str) -> None:
    try:
        cfg.solver_for(grid)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _build_experiment(data: dict, where: str, base_dir=None) -> ExperimentConfig:
    SolverSettings, FitSettings, RLSettings = _section_types()
    data = dict(data)
    # a run folder's config.yaml records its fingerprint (ndclf.rl.fingerprint) beside the
    # config; loading that file as a config reads the config and leaves the record aside
    fingerprint = data.pop("fingerprint", None)
    if fingerprint is not None and not isinstance(fingerprint, dict):
        raise ConfigError(f"{where}.fingerprint: the record of a run folder's config.yaml "
                          f"is a mapping, got {fingerprint!r}")
    sections = {}
    for key, cls in (("solver", SolverSettings), ("fit", FitSettings), ("rl", RLSettings)):
        if key in data and data[key] is None:
            raise ConfigError(f"{where}.{key}: is empty (null); give a mapping of settings, or "
                              f"leave the key out to use the defaults")
        sections[key] = from_dict(cls, data.pop(key, None), f"{where}.{key}")
    if data.get("study") is not None:  # variants × seeds for `ndclf study` (ndclf.study_settings)
        from ndclf.study_settings import StudySettings
        sections["study"] = from_dict(StudySettings, data.pop("study"), f"{where}.study")
    else:
        data.pop("study", None)
    from ndclf.systems import get_definition, resolve_spec  # validates the system spec
    if isinstance(data.get("system"), str):
        data["system"] = resolve_spec(data["system"], base_dir)
    cfg = from_dict(ExperimentConfig, data, where)
    for key, value in sections.items():
        setattr(cfg, key, value)
    _check_experiment_name(cfg.experiment, f"{where}.experiment")
    try:
        definition = get_definition(cfg.system)
    except KeyError as exc:
        raise ConfigError(f"{where}.system: {exc.args[0]}") from exc
    except Exception as exc:  # noqa: BLE001 - the user's file raised while being imported
        raise ConfigError(f"{where}.system: {cfg.system!r} failed to load: "
                          f"{type(exc).__name__}: {exc}") from exc
    system = definition.system
    cfg.__dict__["_system_name"] = system.name
    if base_dir is not None:  # the config's folder: an own system's helper modules may be there
        cfg.__dict__["_base_dir"] = str(Path(base_dir))
    from ndclf.systems import SYSTEM_NAMES
    if cfg.system not in SYSTEM_NAMES:  # a user's own model: checked once, here, for every command
        check_own_system(system, f"{where}.system ({cfg.system})")
    _resolve_env_settings(cfg, definition, where)
    known = {s.name for s in system.decomposition}
    for i, sub in enumerate(cfg.subsystems):
        if sub.name not in known:
            raise ConfigError(f"{where}.subsystems[{i}].name: {sub.name!r} is not a subsystem of "
                              f"{cfg.system}; allowed: {', '.join(sorted(known))}")
        _check_grid(cfg, sub, system, f"{where}.subsystems[{i}]")
    if cfg.full_grid is not None:
        _check_solver_overrides(cfg, cfg.full_grid, f"{where}.full_grid.solver")
        n = system.state_dim
        for key in ("shape", "lo", "hi"):
            val = getattr(cfg.full_grid, key)
            if val is not None and len(val) != n:
                raise ConfigError(f"{where}.full_grid.{key}: needs {n} entries (one per state of "
                                  f"{cfg.system}), got {len(val)}")
        _check_box(cfg.full_grid, system, list(range(n)), f"{where}.full_grid")
    _check_reach(cfg, definition, where)
    return cfg


def check_own_system(system, where: str = "system", samples: int = 128) -> None:
    """A user's model checked before any command uses it: the goal finite and inside the state
    box; f(x) of shape ``(N, n)`` and G(x) of shape ``(N, n, m)``, both finite, on ``samples``
    states uniform in the box (seeded); the declared decomposition self-contained
    (:func:`~ndclf.systems.decomposition.check_decomposition`, whose message names the coupling).

    Raises:
        ConfigError: naming what is wrong (``where`` prefixes it).
    """
    import torch

    from ndclf.systems.base import ControlAffineSystem
    from ndclf.systems.decomposition import check_decomposition

    goal = system.goal.double()
    if not bool(torch.isfinite(goal).all()):
        raise ConfigError(f"{where}: goal must be finite, got {goal.tolist()}")
    lo, hi = system.state_lo, system.state_hi
    if lo is not None and hi is not None:
        out = [i for i in range(system.state_dim)
               if not (float(lo[i]) <= float(goal[i]) <= float(hi[i]))]
        if out:
            i = out[0]
            raise ConfigError(f"{where}: goal {goal.tolist()} lies outside the state box on "
                              f"state {i} ({float(goal[i])} not in [{float(lo[i])}, "
                              f"{float(hi[i])}]); allowed: a goal inside state_lo..state_hi")
    if not isinstance(system, ControlAffineSystem):
        return
    x = system.sample_states(samples, generator=torch.Generator().manual_seed(0))
    for label, fn in (("drift f(x)", system.drift), ("control_matrix G(x)",
                                                     system.control_matrix)):
        try:
            with torch.no_grad():
                val = fn(x)
        except (ValueError, TypeError, RuntimeError, IndexError) as exc:
            raise ConfigError(f"{where}: {label} fails on states of shape {tuple(x.shape)}: "
                              f"{exc}") from None
        bad = ~torch.isfinite(val.double()).reshape(samples, -1).all(dim=-1)
        if bool(bad.any()):
            k = int(bad.nonzero()[0])
            raise ConfigError(f"{where}: {label} is not finite (NaN or inf) at state "
                              f"{[round(v, 6) for v in x[k].tolist()]} of the state box")
    if system.decomposition:
        try:
            check_decomposition(system, system.decomposition)
        except ValueError as exc:
            raise ConfigError(f"{where}: the declared decomposition is refused: {exc}") from None


def _check_reach(cfg: ExperimentConfig, definition, where: str) -> None:
    """``reach:`` flags, grids and targets against what the config can solve (the system
    definition's reach targets or ``reach.targets`` for every subsystem, the grids)."""
    system = definition.system
    reach = cfg.reach
    known = [s.name for s in cfg.subsystems]
    for key in ("grids", "targets", "sampled_grids"):
        for i, entry in enumerate(getattr(reach, key)):
            if entry.name not in known:
                raise ConfigError(f"{where}.reach.{key}[{i}].name: {entry.name!r} is not in "
                                  f"`subsystems:`; allowed: {', '.join(known) or '(none)'}")
    builtin = {}
    if reach.targets and definition.reach_targets is not None:
        builtin = definition.reach_targets(cfg.env_settings)
    for i, t in enumerate(reach.targets):
        if callable(builtin.get(t.name)):
            raise ConfigError(f"{where}.reach.targets[{i}]: the {system.name!r} task's reach "
                              f"target of {t.name!r} is a fixed set (a function in its "
                              f"definition's reach_targets, not a holdable box), so it cannot be "
                              f"changed here; allowed: leave `targets` out")
    for i, t in enumerate(reach.targets):
        spec = system.subsystem_spec(t.name)
        for key, n, what in (("half_widths", len(spec.states), "state"),
                             ("centre", len(spec.states), "state"),
                             ("control", len(spec.controls) if spec.controls else None, "control")):
            val = getattr(t, key)
            if val is not None and n is not None and len(val) != n:
                raise ConfigError(f"{where}.reach.targets[{i}].{key}: needs {n} entries (one per "
                                  f"{what} of {t.name}), got {len(val)}")
    for section in ("grids", "sampled_grids"):
        for i, g in enumerate(getattr(reach, section)):
            _check_grid(cfg, g, system, f"{where}.reach.{section}[{i}]")
    if reach.sampled and not reach.any:
        raise ConfigError(f"{where}.reach.sampled: true solves the sampled-data times of the "
                          f"reach grids the section asks for, and it asks for none: set "
                          f"reach.subsystems and/or reach.full to true; allowed: false")
    if reach.any and definition.reach_targets is None:
        have = {t.name for t in reach.targets if t.half_widths is not None
                and t.control is not None}
        missing = [n for n in known if n not in have]
        if missing or not known:
            flag = "subsystems" if reach.subsystems else "full"
            raise ConfigError(f"{where}.reach.{flag}: reach targets are built in for the "
                              f"{', '.join(reach_systems())} task(s) only, not {system.name!r}: "
                              f"give `reach.targets` entries with half_widths and control for "
                              f"{', '.join(missing) or 'every subsystem'}; allowed: false")
    if reach.subsystems and not cfg.subsystems:
        raise ConfigError(f"{where}.reach.subsystems: true needs a `subsystems:` list (the reach "
                          f"grids use its grids); allowed: false")
    if reach.full and cfg.full_grid is None:
        raise ConfigError(f"{where}.reach.full: true needs a `full_grid:` section (the reach grid "
                          f"uses its grid); allowed: false")


def _check_grid(cfg: ExperimentConfig, grid: SubsystemGridConfig, system, where: str) -> None:
    """A subsystem's grid entry (``subsystems:``, ``reach.grids``): one ``shape``/``lo``/``hi``
    entry per state of the subsystem, its solver overrides valid, its box (:func:`_check_box`)."""
    states = list(system.subsystem_spec(grid.name).states)
    for key in ("shape", "lo", "hi"):
        val = getattr(grid, key)
        if val is not None and len(val) != len(states):
            raise ConfigError(f"{where}.{key}: needs {len(states)} entries (one per state of "
                              f"{grid.name}), got {len(val)}")
    _check_solver_overrides(cfg, grid, f"{where}.solver")
    _check_box(grid, system, states, where)


def _check_box(grid: SubsystemGridConfig, system, states: list, where: str) -> None:
    """Grid shape >= 3 per axis and lo < hi (given or the system's box on ``states``)."""
    if any(n < 3 for n in grid.shape):
        raise ConfigError(f"{where}.shape: every entry must be >= 3, got {grid.shape}")
    lo = grid.lo if grid.lo is not None else (
        None if system.state_lo is None else [float(system.state_lo[i]) for i in states])
    hi = grid.hi if grid.hi is not None else (
        None if system.state_hi is None else [float(system.state_hi[i]) for i in states])
    if lo is None or hi is None:
        if grid.lo is None or grid.hi is None:
            raise ConfigError(f"{where}: lo and hi are required (system {system.name!r} has no "
                              f"state box)")
        return
    bad = [k for k, (a, b) in enumerate(zip(lo, hi)) if not a < b]
    if bad:
        k = bad[0]
        key = "lo" if grid.lo is not None else "hi"
        raise ConfigError(f"{where}.{key}: lo must be < hi on every axis; axis {k} has "
                          f"lo = {lo[k]}, hi = {hi[k]}")


_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-+")


def _check_experiment_name(name: str, where: str) -> None:
    """A plain folder name: letters, digits, ``_ . - +``; not ``.``/``..``, no separators."""
    if not name or name in (".", "..") or not set(name) <= _NAME_CHARS or name.startswith("."):
        raise ConfigError(f"{where}: {name!r} must be a plain folder name (letters, digits, "
                          f"'_', '-', '.', '+'; no '/' and not starting with '.'): it names the "
                          f"run and output folders")


def _env_numbers(cls, env: dict) -> dict:
    """``rl.env`` with YAML 1.1's number strings (``"1e5"``) read as numbers for the number
    fields of ``cls`` (the settings dataclass the section is checked against)."""
    from ndclf.validation import type_hints
    hints = type_hints(cls)
    out = {}
    for key, value in dict(env or {}).items():
        tp = hints.get(key)
        args = set(typing.get_args(tp)) | {tp}
        if args & {int, float}:
            value = yaml11_number(value)
            if int in args and float not in args and isinstance(value, float) \
                    and value.is_integer():
                value = int(value)
        out[key] = value
    return out


def _resolve_env_settings(cfg: ExperimentConfig, definition, where: str) -> None:
    """Parse ``rl.env`` into the system's env settings dataclass, once (``cfg.env_settings``;
    None for a system without an RL env, whose ``rl.env`` is then not read: ``ndclf train``
    says so, solve/fit/check do not need one). ``rl.env`` keeps the section as typed, with
    YAML 1.1's number strings (``"1e5"``) as the numbers they are."""
    cls = definition.env_settings
    if cls is None:
        cfg.__dict__["_env_settings"] = None
        return
    cfg.rl.env.update(_env_numbers(cls, cfg.rl.env))
    resolved = from_dict(cls, cfg.rl.env, f"{where}.rl.env")  # ConfigError naming the field
    try:
        check_finite_fields(resolved)  # the finiteness rule, for a user's own settings too
    except ValueError as exc:
        raise ConfigError(field_message(f"{where}.rl.env", exc,
                                        [f.name for f in dataclasses.fields(cls)])) from exc
    _check_start_box(resolved, definition.system, f"{where}.rl.env")
    cfg.__dict__["_env_settings"] = resolved


def _check_start_box(settings, system, where: str) -> None:
    """``start_lo`` / ``start_hi`` of env settings that have them (an own model's
    :class:`~ndclf.systems.task.GoalTaskSettings`) inside the system's state box, where the
    episodes live (a start outside it leaves the box at once: success 0, silently)."""
    lo_box, hi_box = system.state_lo, system.state_hi
    if lo_box is None or hi_box is None:
        return
    for key in ("start_lo", "start_hi"):
        val = getattr(settings, key, None)
        if val is None or len(val) != system.state_dim:
            continue  # None: the default box; a wrong length is the task's own error
        for i, v in enumerate(val):
            lo, hi = float(lo_box[i]), float(hi_box[i])
            if not lo <= float(v) <= hi:
                names = getattr(system, "state_names", None)
                label = f"state {i}" + (f" ({names[i]})" if names else "")
                raise ConfigError(f"{where}.{key}: entry {i} is {v}, outside the state box on "
                                  f"{label}: [{lo}, {hi}]; allowed: starts inside "
                                  f"state_lo..state_hi")


# ------------------------------------------------------------------- built-in names, shipped files
# What ships inside the package, so that a built-in name works from any folder. The wheel holds
# the repository's configs/*.yaml, checkpoints/<system>/ (the fitted networks, KB each) and the
# small solved grids a built-in job reads (grids/<experiment>/: the Dubins car's full minimum
# time to reach, 1.4 MB) under ndclf/data/; in a clone, ndclf/data/configs and
# ndclf/data/checkpoints are links to the repository's own folders (one copy of each file).
# resolve_config turns a built-in name into a config path (an edited local copy wins);
# seed_artifacts copies a shipped config's networks and grids into the current folder where they
# are missing, so every write goes to the current folder and none into the installed package.
SHIPPED_DATA = Path(__file__).resolve().parent / "data"
SHIPPED_CONFIGS = SHIPPED_DATA / "configs"
SHIPPED_CHECKPOINTS = SHIPPED_DATA / "checkpoints"
SHIPPED_GRIDS = SHIPPED_DATA / "grids"


def builtin_names() -> tuple[str, ...]:
    """The names of the shipped configs (``dubins``, ``drone``, ``lunar_lander``), sorted."""
    return tuple(sorted(p.stem for p in SHIPPED_CONFIGS.glob("*.yaml")))


def shipped_config(name: str) -> Optional[Path]:
    """The package's config of built-in ``name`` (None if there is none)."""
    path = SHIPPED_CONFIGS / f"{name}.yaml"
    return path if path.is_file() else None


def _bare_name(text: str) -> Optional[str]:
    """``name`` for ``name``, ``name.yaml`` and ``configs/name.yaml``; None for anything else."""
    p = Path(text)
    parts = p.parts
    if len(parts) == 2 and parts[0] == "configs" and p.suffix == ".yaml":
        return p.stem
    if len(parts) == 1 and p.suffix in ("", ".yaml"):
        return p.stem
    return None


def resolve_config(path) -> Path:
    """The config file ``path`` names: itself when it exists; for a built-in name (``dubins``,
    ``dubins.yaml`` or ``configs/dubins.yaml``) that is not a file here, ``./configs/<name>.yaml``
    or ``./<name>.yaml`` when one exists, else the package's shipped config. Otherwise ``path``
    unchanged (the loader then says it does not exist)."""
    p = Path(path)
    if p.is_file():
        return p
    name = _bare_name(str(path))
    if name is None:
        return p
    for local in (Path("configs") / f"{name}.yaml", Path(f"{name}.yaml")):
        if local.is_file():
            return local
    return shipped_config(name) or p


def is_shipped(path) -> bool:
    """Whether ``path`` is one of the package's own configs."""
    try:
        return Path(path).resolve().parent == SHIPPED_CONFIGS.resolve()
    except OSError:
        return False


def _copy_missing(src: Path, dst: Path) -> list[str]:
    """Copy every file of folder ``src`` that ``dst`` lacks (atomically, each); returns their
    names. Nothing when ``src`` is missing or is ``dst`` itself."""
    if not src.is_dir() or (dst.exists() and dst.resolve() == src.resolve()):
        return []
    copied = []
    for f in sorted(src.iterdir()):
        target = dst / f.name
        if f.is_file() and not target.exists():
            dst.mkdir(parents=True, exist_ok=True)
            atomic_write(target, lambda tmp, f=f: shutil.copyfile(f, tmp))
            copied.append(f.name)
    return copied


def seed_artifacts(experiment: str, system: str, checkpoint_dir, grid_dir) -> None:
    """Copy the shipped fitted networks of ``system`` into ``checkpoint_dir`` when that folder
    has no ``dclf.json``, and the shipped grids of ``experiment`` into ``grid_dir`` (each file
    that is missing there); says on stderr what it copied. Relative folders are the current
    folder's."""
    ckpt = Path(checkpoint_dir)
    if not (ckpt / "dclf.json").is_file():
        copied = _copy_missing(SHIPPED_CHECKPOINTS / system, ckpt)
        if copied:
            print(f"ndclf: copied the shipped fitted networks of {system} to {ckpt}{os.sep}",
                  file=sys.stderr)
    copied = _copy_missing(SHIPPED_GRIDS / experiment, Path(grid_dir))
    if copied:
        print(f"ndclf: copied the shipped grid(s) {', '.join(copied)} of {experiment} to "
              f"{grid_dir}{os.sep}", file=sys.stderr)


def load_config(path: str | os.PathLike, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Read, override and validate an experiment YAML file.

    ``path`` may be a built-in name (``dubins``, ``dubins.yaml``, ``configs/dubins.yaml``) from
    any folder: the current folder's ``configs/<name>.yaml`` or ``<name>.yaml`` when it exists,
    else the config shipped inside the package (:func:`resolve_config`); a shipped
    config's fitted networks and grids are then copied into the current folder's
    ``checkpoint_dir`` and ``grid_dir`` where missing (:func:`seed_artifacts`), so
    that every write goes to the current folder.

    Raises:
        ConfigError: unreadable file, bad YAML, unknown key, wrong type or bad value.
    """
    given = Path(path)
    path = resolve_config(given)
    if path.is_dir():
        raise ConfigError(f"config {str(path)!r} is a folder, not a YAML file; give a file such "
                          f"as {str(path / 'dubins.yaml')!r}")
    from_package = path != given and is_shipped(path)
    if not path.is_file():
        names = ", ".join(builtin_names())
        raise ConfigError(f"config file {str(path)!r} does not exist"
                          + (f" (built-in names: {names})" if names else ""))
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping")
    apply_overrides(data, overrides)
    where = path.stem
    try:
        cfg = _build_experiment(data, where, base_dir=path.resolve().parent)
    except ConfigError as exc:
        # a file named like a section (a results folder's study.yaml): "study.study.seeds"
        # would read as a field path; name the file instead
        msg = str(exc)
        if where in {f.name for f in dataclasses.fields(ExperimentConfig)} \
                and msg.startswith(where + "."):
            raise ConfigError(f"{path.name}: {msg[len(where) + 1:]}") from exc
        raise
    if from_package:
        seed_artifacts(cfg.experiment, cfg.system_name, cfg.checkpoint_path,
                               cfg.grid_dir)
    return cfg


def config_from_dict(data: dict, overrides: Sequence[str] = (), where: str = "config",
                     base_dir=None) -> ExperimentConfig:
    """Validate an experiment config given as a dict (tests, embedded defaults); a file-path
    ``system`` is read relative to ``base_dir`` (default: the current folder)."""
    data = json.loads(json.dumps(data))  # deep copy of plain data
    apply_overrides(data, overrides)
    return _build_experiment(data, where, base_dir=base_dir)


def save_resolved(cfg: ExperimentConfig, path: str | os.PathLike) -> None:
    """Write the fully resolved config as YAML, atomically (beside a run's outputs)."""
    atomic_write_text(path, yaml.safe_dump(to_dict(cfg), sort_keys=False))
