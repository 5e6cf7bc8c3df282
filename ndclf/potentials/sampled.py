"""The sampled-data minimum time T_Δ as a kind of W (issue 37): the value of the task the agent
faces at the env's own control period Δ (:mod:`ndclf.grid_solver.sampled`).

* ``reach_sampled``: the combination (by default maxᵢ) of the subsystems' T_Δ,ᵢ,
  ``<grid_dir>/reach_sampled_<name>.pt``, on the ``reach:`` section's targets. For subsystems
  that share no states or controls and can each stay in their own target under a held control
  (the drone), maxᵢ T_Δ,ᵢ is the full T_Δ; otherwise it is a lower bound (Dubins).
* ``reach_sampled_full``: T_Δ on the ``full_grid:``, ``<grid_dir>/reach_sampled_full.pt``.

``ndclf solve CONFIG`` writes the grids when the config says ``reach: {sampled: true}`` (with
``subsystems`` and/or ``full``). Their controller is the one-step lookahead (``ndclf control
--controller lookahead``); the greedy and the QP read the grid's gradient as for any W.
"""

from __future__ import annotations

from pathlib import Path

from ndclf.potentials.grids import (check_subsystem_grids, load_subsystem_grids, reach_decay_rate,
                                    subsystem_grid_files)
from ndclf.potentials.registry import GridJob, PotentialKind, register


def _fix(cfg, flag: str) -> str:
    reach = getattr(cfg, "reach", None)
    if reach is not None and reach.sampled and getattr(reach, flag, False):
        return "run `ndclf solve CONFIG`"
    return f"run `ndclf solve CONFIG` with `reach: {{{flag}: true, sampled: true}}` in the config"


def _sub_files(cfg) -> dict[str, Path]:
    return subsystem_grid_files(cfg, "reach_sampled_")


def _sub_jobs(cfg) -> list[GridJob]:
    if not (cfg.reach.sampled and cfg.reach.subsystems):
        return []
    return [GridJob(f"reach_sampled_{s.name}", "sampled", s.name) for s in cfg.subsystems]


def _check_sub(cfg) -> None:
    check_subsystem_grids(cfg, "reach_sampled", "reach_sampled_", _fix(cfg, "subsystems"))


def _load_sub(cfg, combine):
    return load_subsystem_grids(cfg, "reach_sampled_", combine or REACH_SAMPLED.combine)


REACH_SAMPLED = register(PotentialKind(
    "reach_sampled", combine="max", files=_sub_files, sections=("reach", "subsystems"),
    grids=_sub_jobs, load=_load_sub, fix=lambda c: _fix(c, "subsystems"), check=_check_sub,
    controls=("reach_sampled",), decay_rate=reach_decay_rate))


def _full_files(cfg) -> dict[str, Path]:
    return {"grid_dir/reach_sampled_full.pt": Path(cfg.grid_dir) / "reach_sampled_full.pt"}


def _full_jobs(cfg) -> list[GridJob]:
    if not (cfg.reach.sampled and cfg.reach.full) or cfg.full_grid is None:
        return []
    return [GridJob("reach_sampled_full", "sampled", None)]


def _load_full(cfg, combine):
    from ndclf.grid_solver.value_grid import ValueGrid
    return ValueGrid.load(Path(cfg.grid_dir) / "reach_sampled_full.pt")


REACH_SAMPLED_FULL = register(PotentialKind(
    "reach_sampled_full", combine=None, files=_full_files,
    sections=("reach", "full_grid"), grids=_full_jobs, load=_load_full,
    fix=lambda c: ("" if getattr(c, "full_grid", None) is not None else
                   "add a `full_grid:` section and ") + _fix(c, "full"),
    controls=("reach_sampled_full",), decay_rate=reach_decay_rate))
