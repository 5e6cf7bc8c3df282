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


from ndclf.potentials.grids import grid_file, grid_loader, reach_decay_rate, subsystem_grid_kind
from ndclf.potentials.registry import GridJob, PotentialKind, register


def _fix(cfg, flag: str) -> str:
    reach = getattr(cfg, "reach", None)
    if reach is not None and reach.sampled and getattr(reach, flag, False):
        return "run `ndclf solve CONFIG`"
    return f"run `ndclf solve CONFIG` with `reach: {{{flag}: true, sampled: true}}` in the config"


REACH_SAMPLED = register(subsystem_grid_kind(
    "reach_sampled", "reach_sampled_", "sampled",
    asked=lambda c: c.reach.sampled and c.reach.subsystems, fix=lambda c: _fix(c, "subsystems")))


def _full_jobs(cfg) -> list[GridJob]:
    if not (cfg.reach.sampled and cfg.reach.full) or cfg.full_grid is None:
        return []
    return [GridJob("reach_sampled_full", "sampled", None)]


REACH_SAMPLED_FULL = register(PotentialKind(
    "reach_sampled_full", combine=None, files=grid_file("reach_sampled_full"),
    sections=("reach", "full_grid"), grids=_full_jobs, load=grid_loader("reach_sampled_full"),
    fix=lambda c: ("" if getattr(c, "full_grid", None) is not None else
                   "add a `full_grid:` section and ") + _fix(c, "full"),
    controls=("reach_sampled_full",), decay_rate=reach_decay_rate, reach_target=True))
