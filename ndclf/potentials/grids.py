"""The kinds of W read from one full-state grid in ``<grid_dir>``: ``clvf`` (the full-dimensional
CLVF ``full.pt``) and ``reach_full`` (the full system's minimum time to reach, ``reach_full.pt``),
and ``reach`` (the combination, by default maxᵢ, of the subsystems' minimum times to reach
``reach_<name>.pt``: a lower bound of the full time, i.e. the potential −T).

These read only their grids: the subsystems and their states come from the config's
``subsystems:`` list and the system's decomposition, not from the fitted networks.
"""

from __future__ import annotations

import json
from pathlib import Path

from ndclf.potentials.registry import GridJob, PotentialKind, ShapingSourceError, register


def grid_file(stem: str):
    """``files`` of a kind read from one full-state grid ``<grid_dir>/<stem>.pt``."""
    def files(cfg) -> dict[str, Path]:
        return {f"grid_dir/{stem}.pt": Path(cfg.grid_dir) / f"{stem}.pt"}
    return files


def grid_loader(stem: str):
    """``load`` of a kind read from one full-state grid ``<grid_dir>/<stem>.pt``."""
    def load(cfg, combine):
        from ndclf.grid_solver.value_grid import ValueGrid
        return ValueGrid.load(Path(cfg.grid_dir) / f"{stem}.pt")
    return load


def reach_fix(cfg, flag: str) -> str:
    """How to make the reach-time grids: ``ndclf solve`` writes those the config's ``reach:``
    section asks for (``flag``: ``"subsystems"`` or ``"full"``)."""
    reach = getattr(cfg, "reach", None)
    if reach is not None and getattr(reach, flag, False):
        return "run `ndclf solve CONFIG`"
    return (f"run `ndclf solve CONFIG` with `reach: {{{flag}: true}}` in the config (or "
            f"`ndclf control CONFIG --solve-reach`)")


def reach_decay_rate(cfg, W=None) -> float:
    """The decay rate the CLF-QP asks for with a reach-time W, 1/s: the smallest γᵢ of the
    fitted CLVFs (``dclf.json``) where they are fitted, else of the config's solver settings
    of the subsystem grids (the γ they would be solved and fitted with)."""
    meta = Path(cfg.checkpoint_path) / "dclf.json"
    if meta.is_file():
        return min(float(e["gamma"]) for e in json.loads(meta.read_text())["subsystems"])
    gammas = [float(cfg.solver_for(s).gamma) for s in cfg.subsystems] or [cfg.solver.gamma]
    return min(gammas)


# ---------------------------------------------------------------------------- clvf
def _full_jobs(cfg) -> list[GridJob]:
    return [GridJob("full", "clvf", None)] if cfg.full_grid is not None else []


CLVF = register(PotentialKind(
    "clvf", combine=None, files=grid_file("full"), sections=("solver", "full_grid"),
    grids=_full_jobs, load=grid_loader("full"),
    fix=lambda c: "add a `full_grid:` section and run `ndclf solve CONFIG`",
    controls=("clvf",), decay_rate=lambda cfg, W: float(W.gamma)))


# ---------------------------------------------------------------------------- reach
def subsystem_grid_files(cfg, prefix: str) -> dict[str, Path]:
    """``{"grid_dir/<prefix><name>.pt": path}`` for every ``subsystems:`` entry: the files of a
    kind that combines one grid per subsystem (``reach_``, ``reach_sampled_``)."""
    gd = Path(cfg.grid_dir)
    return {f"grid_dir/{prefix}{s.name}.pt": gd / f"{prefix}{s.name}.pt" for s in cfg.subsystems}


def check_subsystem_grids(cfg, kind: str, prefix: str, fix: str) -> None:
    """Raise :class:`ShapingSourceError` naming the missing ``<prefix><name>.pt`` grids of
    ``kind`` (or the missing ``subsystems:`` list) and ``fix``."""
    if not cfg.subsystems:
        raise ShapingSourceError(f"rl.shaping={kind!r} needs a `subsystems:` list (one grid per "
                                 f"subsystem), or set rl.shaping=none")
    missing = [str(p) for p in subsystem_grid_files(cfg, prefix).values() if not p.is_file()]
    if missing:
        raise ShapingSourceError(f"rl.shaping={kind!r} needs the solved subsystem grids; "
                                 f"missing: {', '.join(missing)} ({fix})")


def load_subsystem_grids(cfg, prefix: str, combine: str):
    """The :class:`~ndclf.neural.dclf.GridDCLF` of the ``<prefix><name>.pt`` grids on the
    subsystems' full-state indices (from the system's decomposition), combined by ``combine``."""
    from ndclf.grid_solver.value_grid import ValueGrid
    from ndclf.neural.dclf import GridDCLF
    from ndclf.systems import get_system

    system = get_system(cfg.system)
    grids = [ValueGrid.load(p) for p in subsystem_grid_files(cfg, prefix).values()]
    return GridDCLF(grids, [list(system.subsystem_spec(s.name).states) for s in cfg.subsystems],
                    system.state_dim, combine=combine, names=[s.name for s in cfg.subsystems])


def subsystem_grid_kind(name: str, prefix: str, solver: str, asked, fix) -> PotentialKind:
    """A kind that combines one grid per ``subsystems:`` entry, ``<grid_dir>/<prefix><sub>.pt``
    (by default by the max): its files, its ``ndclf solve`` jobs (``solver``, written when
    ``asked(cfg)``), its check and loader. ``fix(cfg)``: what to run when a grid is missing."""
    def files(cfg) -> dict[str, Path]:
        return subsystem_grid_files(cfg, prefix)

    def jobs(cfg) -> list[GridJob]:
        if not asked(cfg):
            return []
        return [GridJob(f"{prefix}{s.name}", solver, s.name) for s in cfg.subsystems]

    def check(cfg) -> None:
        check_subsystem_grids(cfg, name, prefix, fix(cfg))

    def load(cfg, combine):
        return load_subsystem_grids(cfg, prefix, combine or kind.combine)

    kind = PotentialKind(name, combine="max", files=files, sections=("reach", "subsystems"),
                         grids=jobs, load=load, fix=fix, check=check, controls=(name,),
                         decay_rate=reach_decay_rate, reach_target=True)
    return kind


REACH = register(subsystem_grid_kind("reach", "reach_", "reach",
                                     asked=lambda c: c.reach.subsystems,
                                     fix=lambda c: reach_fix(c, "subsystems")))


# ---------------------------------------------------------------------------- reach_full
def _reach_full_jobs(cfg) -> list[GridJob]:
    if not cfg.reach.full or cfg.full_grid is None:
        return []
    return [GridJob("reach_full", "reach", None)]


REACH_FULL = register(PotentialKind(
    "reach_full", combine=None, files=grid_file("reach_full"), sections=("reach", "full_grid"),
    grids=_reach_full_jobs, load=grid_loader("reach_full"),
    fix=lambda c: ("" if getattr(c, "full_grid", None) is not None else
                   "add a `full_grid:` section and ") + reach_fix(c, "full"),
    controls=("reach_full",), decay_rate=reach_decay_rate, reach_target=True))
