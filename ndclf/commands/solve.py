"""``ndclf solve CONFIG``: solve the grid CLVF of every subsystem a config names.

Writes ``<output_dir>/grids/<subsystem>.pt`` (a :class:`~ndclf.grid_solver.ValueGrid`) per
subsystem, ``<output_dir>/grids/full.pt`` when the config has a ``full_grid``, the minimum-time-
to-reach grids the config's ``reach:`` section asks for (``reach_<subsystem>.pt`` with
``reach: {subsystems: true}``, ``reach_full.pt`` with ``reach: {full: true}``; read by
``rl.shaping: reach | reach_full`` and ``ndclf control --W reach | reach_full``), and
``<output_dir>/solve_report.json`` (one row per grid: converged, residual, iterations, CLF-check
fraction (None for a reach grid, which is no CLF), wall time), and prints the rows as a table.
Before marching it prints each grid's cost: its points, the memory of the arrays the march
holds at once (:func:`grid_cost`) and an estimated time from a short timing of a coarse copy of
the grid; it refuses, with the figures, a grid whose memory exceeds what this machine has
available (``--force`` runs it anyway). ``--only NAME`` picks grids by file stem (``x1_theta``, ``full``, ``reach_x1_theta``,
``reach_full``); ``--reach-only`` keeps the reach grids alone (the CLVF grids of a system whose
networks are shipped need not be solved again). A reach row also records its target (for a
holdable ellipsoid: centre, matrix, extents, the LQR weight and the holding rate, < 0).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from functools import partial
from pathlib import Path
from typing import Optional


CHECK_TOL = 1e-2


def add_arguments(parser) -> None:
    """Arguments of ``ndclf solve``."""
    parser.add_argument("config", help="experiment YAML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value (e.g. solver.gamma=0.5)")
    parser.add_argument("--only", action="append", default=None, metavar="NAME",
                        help="solve only this subsystem (repeatable; 'full' for the full grid)")
    parser.add_argument("--reach-only", action="store_true",
                        help="solve only the reach-time grids the `reach:` section asks for (not "
                             "the CLVF grids, e.g. when their networks are already fitted)")
    parser.add_argument("--force", action="store_true",
                        help="solve a grid whose estimated memory exceeds what the machine has "
                             "available (refused otherwise)")
    parser.add_argument("--check-tol", type=float, default=CHECK_TOL,
                        help="tolerance of the CLF check min_u ∇V·f + γV <= tol (V/s, default "
                             f"{CHECK_TOL})")


def grid_for(system, spec, periodic=None):
    """The :class:`Grid` of a ``SubsystemGridConfig``: its bounds or the system's state box."""
    from ndclf.config import ConfigError
    from ndclf.grid_solver import Grid

    lo = spec.lo if spec.lo is not None else (
        None if system.state_lo is None else system.state_lo.tolist())
    hi = spec.hi if spec.hi is not None else (
        None if system.state_hi is None else system.state_hi.tolist())
    if lo is None or hi is None:
        raise ConfigError(f"grid {spec.name!r}: lo/hi are not given and system {system.name!r} has "
                          f"no state box")
    try:
        return Grid(lo=lo, hi=hi, shape=spec.shape,
                    periodic=list(system.periodic) if periodic is None else periodic)
    except ValueError as exc:
        raise ConfigError(f"grid {spec.name!r}: {exc}") from exc


#: arrays of the grid's size the march holds at once, per grid axis and fixed: V, its
#: Runge-Kutta stages and update, the Hamiltonian; per axis the left and right derivatives, the
#: dissipation and the dynamics field (a rough count, rounded up)
ARRAYS_FIXED, ARRAYS_PER_AXIS = 8, 4
#: the coarse grid of the timing probe has at most this many points
PROBE_POINTS = 4096
#: steps of the timing probe's longer march (its short one marches a fifth of them)
PROBE_STEPS = 25


def grid_cost(grid, settings) -> dict:
    """The size of one grid's march: ``points`` (nodes), ``itemsize`` (bytes per value, from
    ``settings.dtype``: float32 on grids of 4 or more axes under ``"auto"``), ``arrays``
    (:data:`ARRAYS_FIXED` + :data:`ARRAYS_PER_AXIS` per axis) and ``bytes`` = points × arrays ×
    itemsize, an estimate of the memory the march holds at once."""
    import math
    points = math.prod(int(n) for n in grid.shape)
    dtype = settings.dtype if settings.dtype != "auto" else (
        "float32" if len(grid.shape) >= 4 else "float64")
    itemsize = 4 if dtype == "float32" else 8
    arrays = ARRAYS_FIXED + ARRAYS_PER_AXIS * len(grid.shape)
    return {"points": points, "itemsize": itemsize, "arrays": arrays,
            "bytes": points * arrays * itemsize}


def probe_time(system, grid, settings) -> Optional[dict]:
    """A short timing: the CLVF march on a coarse copy of ``grid`` (at most
    :data:`PROBE_POINTS` points, the same box) for :data:`PROBE_STEPS` / 5 and
    :data:`PROBE_STEPS` steps (the difference leaves out the set-up), scaled to the grid:
    ``step_s`` (seconds per step: the probe's seconds per point-step × points), ``max_steps`` (the most steps the
    settings allow: ``max_iterations``, and ``max_time`` over the grid's time step, the probe's
    dt scaled by the finest spacing ratio) and ``upper_s`` = step_s × max_steps (a march that
    converges stops earlier). None when the probe fails (the solve then reports why)."""
    import math
    import time
    from ndclf.grid_solver import Grid, solve_clvf
    d = len(grid.shape)
    per_axis = max(5, int(PROBE_POINTS ** (1.0 / d)))
    shape = [min(int(n), per_axis) for n in grid.shape]
    coarse = Grid(lo=list(grid.lo), hi=list(grid.hi), shape=shape, periodic=list(grid.periodic))
    runs = []
    try:  # two marches, short and longer: their difference is the cost of the steps alone
        for n in (PROBE_STEPS // 5, PROBE_STEPS):
            quick = settings.replace(max_iterations=max(n, 1), max_wall_time=None,
                                     progress=False, compile=False, warm_start="none",
                                     scis=False, tol=1e-12)
            t = time.perf_counter()
            vg = solve_clvf(system, coarse, settings=quick)
            runs.append((time.perf_counter() - t, int(vg.iterations)))
    except Exception:  # noqa: BLE001 - the real solve reports the model's error
        return None
    (t1, n1), (t2, n2) = runs
    per_step = (t2 - t1) / (n2 - n1) if n2 > n1 and t2 > t1 else t2 / max(n2, 1)
    per_point_step = per_step / math.prod(shape)
    points = math.prod(int(n) for n in grid.shape)
    step_s = per_point_step * points
    ratio = min((hc - lc) / (nc - 1) / ((h - lo) / (n - 1)) for lo, h, n, lc, hc, nc in
                zip(grid.lo, grid.hi, grid.shape, coarse.lo, coarse.hi, coarse.shape))
    dt = float(vg.extras.get("dt") or 0.0) / max(ratio, 1.0)
    max_steps = settings.max_iterations
    if dt > 0:
        max_steps = min(max_steps, math.ceil(settings.max_time / dt))
    return {"step_s": step_s, "max_steps": int(max_steps), "upper_s": step_s * max_steps}


def cost_line(name: str, cost: dict, timing: Optional[dict]) -> str:
    """One grid's cost as printed before the march."""
    from ndclf.resources import bytes_text
    text = (f"{name}: {cost['points']:,} points, ~{bytes_text(cost['bytes'])} "
            f"({cost['arrays']} arrays x {cost['itemsize']} B)")
    if timing is not None:
        text += (f", ~{timing['step_s']:.3g} s per step, at most {timing['max_steps']:,} steps: "
                 f"<= {timing['upper_s']:.3g} s (a converging march stops earlier)")
    return text


def check_costs(jobs_costs: list, force: bool, device: str = "cpu") -> None:
    """Refuse grids whose memory exceeds what the machine has (ConfigError with the figures),
    unless ``force``. ``jobs_costs``: ``[(name, grid_cost dict), …]``."""
    from ndclf.config import ConfigError
    from ndclf.resources import available_memory, bytes_text
    have = available_memory(device)
    if have is None or force:
        return
    big = [(name, c) for name, c in jobs_costs if c["bytes"] > have]
    if big:
        name, c = big[0]
        raise ConfigError(
            f"grid {name!r}: {c['points']:,} points need ~{bytes_text(c['bytes'])} "
            f"({c['arrays']} arrays x {c['itemsize']} B per point), more than the "
            f"{bytes_text(have)} this machine has available on {device}; use a coarser shape "
            f"or pass --force")


def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=2)
    os.replace(tmp, path)


def solve_one(system, grid, settings, path: Path, check_tol: float = CHECK_TOL) -> dict:
    """Solve, save to ``path`` and check one grid; returns its report row. TensorBoard: the
    residual per step and the solved value slice in ``<path's folder>/../solve_logs/<name>/``
    (:mod:`ndclf.grid_solver.tensorboard`)."""
    from ndclf.grid_solver import solve_clvf
    from ndclf.grid_solver.clf_check import clf_check_fraction
    from ndclf.grid_solver.tensorboard import SolveLog

    log = SolveLog(Path(path).parent.parent / "solve_logs" / Path(path).stem)
    try:
        result = solve_clvf(system, grid, settings=settings, on_residual=log.residual)
    finally:
        log.close()
    log.finish(result, system)
    result.save(path)
    check = clf_check_fraction(result, system, tol=check_tol)
    return {"name": path.stem, "system": system.name, "shape": list(grid.shape),
            "converged": result.converged, "residual": result.residual,
            "iterations": result.iterations, "marched_time": result.extras.get("marched_time"),
            "clf_check_fraction": check["fraction"], "clf_check_worst": check["worst"],
            "clf_check_tol": check_tol, "scis_level": result.scis_level,
            "diverged_fraction": result.extras.get("diverged_fraction"),
            "wall_time": result.wall_time, "path": str(path)}


class LazyTarget:
    """A reach target built on first use (a holdable ellipsoid takes seconds to size, and
    ``ndclf solve --only`` may not need it): ``target(z)`` builds it, ``describe()`` its
    report entry (``to_dict()`` of the built target, if it has one)."""

    def __init__(self, build, where: str, control=None):
        self._build, self.where, self._target = build, where, None
        self.control = None if control is None else [float(v) for v in control]  # holds it

    def get(self):
        """The built target (a callable ``(batch, k) -> (batch,)``)."""
        if self._target is None:
            from ndclf.config import ConfigError
            try:
                self._target = self._build()
            except ValueError as exc:
                raise ConfigError(f"{self.where}: {exc}") from exc
        return self._target

    def __call__(self, z):
        return self.get()(z)

    def describe(self) -> dict | None:
        """The target's ``to_dict()`` (None for a plain function)."""
        target = self.get()
        return target.to_dict() if hasattr(target, "to_dict") else None


def builtin_reach_targets(cfg, system) -> dict | None:
    """The system definition's own per-subsystem targets (its ``reach_targets`` hook on the
    config's env settings: ``{name: {"half_widths", "centre", "control"}}`` specs of holdable
    sets, or functions of fixed sets), or None for a system without them."""
    from ndclf.systems import get_definition

    hook = get_definition(cfg.system).reach_targets
    return None if hook is None else hook(cfg.env_settings)


def subsystem_reach_targets(cfg, system) -> dict:
    """``{name: target}`` for every ``subsystems:`` entry (targets ≤ 0 on the goal set).

    A function in the system's built-in targets (:func:`builtin_reach_targets`; the Dubins car:
    the projection maxᵢ|xᵢ| − goal_radius of the goal ball on the subsystem's position) is the
    target itself. Otherwise the holdable ellipsoid
    (:func:`ndclf.grid_solver.reach.holdable_ellipsoid`) of the built-in spec with the fields
    of ``reach.targets`` replaced, as a :class:`LazyTarget`; the centre defaults to the
    system's goal.
    """
    from ndclf.grid_solver.reach import holdable_ellipsoid

    builtin = builtin_reach_targets(cfg, system) or {}
    given = {t.name: (i, t) for i, t in enumerate(cfg.reach.targets)}
    out = {}
    for spec in cfg.subsystems:
        if callable(builtin.get(spec.name)):
            out[spec.name] = builtin[spec.name]
            continue
        sub = system.subsystem(spec.name)
        fields = dict(builtin.get(spec.name, {}))
        fields.setdefault("centre", sub.goal.tolist())
        where = "reach.targets"
        if spec.name in given:
            i, entry = given[spec.name]
            where = f"reach.targets[{i}]"
            fields.update({k: getattr(entry, k) for k in ("half_widths", "centre", "control")
                           if getattr(entry, k) is not None})
        if "half_widths" not in fields or "control" not in fields:
            from ndclf.config import ConfigError
            raise ConfigError(f"reach.targets: {spec.name!r} needs half_widths and control "
                              f"({system.name!r} has no built-in reach target)")
        out[spec.name] = LazyTarget(partial(holdable_ellipsoid, sub, **fields),
                                    f"{where} ({spec.name})", control=fields["control"])
    return out


def reach_jobs(cfg, system, *, subsystems: bool, full: bool) -> list[tuple]:
    """The reach-time grids of a config: ``(name, system, grid spec, target)`` per grid.

    Targets (≤ 0 on the goal set) from :func:`subsystem_reach_targets`; on the full grid, the
    system definition's ``full_reach_target`` (the Dubins car: ‖p‖ − goal_radius), else the
    product of the subsystem targets (:func:`ndclf.grid_solver.reach.product_target`). A
    subsystem's grid is its ``reach.grids`` entry, else its ``subsystems:`` entry.
    ``subsystems``/``full`` pick the subsystem grids and the ``full_grid``; raises ValueError
    for a system without reach targets.
    """
    from ndclf.config import reach_systems
    from ndclf.systems import get_definition

    definition = get_definition(cfg.system)
    if definition.reach_targets is None and not cfg.reach.targets:
        raise ValueError(f"reach targets are built in for the {', '.join(reach_systems())} "
                         f"task(s) only, not {system.name!r} (give `reach.targets` in the config)")
    targets = subsystem_reach_targets(cfg, system)
    jobs = []
    if subsystems:
        for spec in cfg.subsystems:
            jobs.append((f"reach_{spec.name}", system.subsystem(spec.name),
                         cfg.reach.grid_for(spec), targets[spec.name]))
    if full and cfg.full_grid is not None:
        jobs.append(("reach_full", system, cfg.full_grid, full_reach_target(cfg, system, targets)))
    return jobs


def full_reach_target(cfg, system, targets: Optional[dict] = None):
    """The full state's reach target, ``(N, n) -> (N,)`` (≤ 0 on it): the system definition's
    ``full_reach_target`` where it has one, else the product of the subsystems' targets
    (``targets``: :func:`subsystem_reach_targets`, computed here when None)."""
    from ndclf.grid_solver.reach import product_target
    from ndclf.systems import get_definition

    definition = get_definition(cfg.system)
    if definition.full_reach_target is not None:
        return definition.full_reach_target(cfg.env_settings)
    targets = subsystem_reach_targets(cfg, system) if targets is None else targets
    names = [spec.name for spec in cfg.subsystems]
    return product_target([targets[n] for n in names],
                          [system.subsystem_spec(n).states for n in names])


def control_period(cfg) -> float:
    """Δ, the env's control period in s: ``rl.env.dt``, else the system definition's own
    (Lunar Lander: Gymnasium's 50 Hz)."""
    import math

    from ndclf.systems import get_definition

    dt = getattr(cfg.env_settings, "dt", None)
    dt = dt if dt is not None else get_definition(cfg.system).env_dt
    if dt is None or not (math.isfinite(float(dt)) and float(dt) > 0):
        raise ValueError(f"{cfg.system}: no control period (rl.env.dt) for the sampled-data "
                         f"solve")
    return float(dt)


def sampled_jobs(cfg, system) -> list[tuple]:
    """The sampled-data minimum-time grids of a config (``reach.sampled: true``):
    ``(name, system, grid spec, target)`` per grid, ``reach_sampled_<subsystem>`` on each
    subsystem's :meth:`~ndclf.config.ReachGridsConfig.sampled_grid_for` grid (with
    ``reach.subsystems``) and ``reach_sampled_full`` on the ``full_grid`` (with ``reach.full``),
    the targets of :func:`reach_jobs`."""
    jobs = []
    for name, sys_, spec, target in reach_jobs(cfg, system, subsystems=cfg.reach.subsystems,
                                               full=cfg.reach.full):
        sub_name = name[len("reach_"):]
        if sub_name != "full":
            spec = cfg.reach.sampled_grid_for(next(s for s in cfg.subsystems
                                                   if s.name == sub_name))
        jobs.append((f"reach_sampled_{sub_name}", sys_, spec, target))
    return jobs


def sampled_controls(system, target, per_axis: int, applied=None):
    """The control samples of a sampled-data solve: ``per_axis`` values per axis, vertices
    included, and on each axis the value of the target's holding control (``target.control``,
    where the target has one), so the set can hold the target exactly; then mapped through
    ``applied`` (the system definition's engine mapping,
    :attr:`~ndclf.systems.definition.SystemDefinition.applied_control`; None: as they are) with
    duplicates dropped, so that only controls the env applies are used. ``(K, m)`` float64."""
    from ndclf.grid_solver.sampled import add_axis_values, control_samples
    from ndclf.systems.definition import realisable

    base = control_samples(system.control_lo, system.control_hi, per_axis)
    hold = getattr(target, "control", None)
    return realisable(base if hold is None else add_axis_values(base, hold), applied)


def solve_sampled_one(system, spec, target, path: Path, *, dt: float, horizon: float,
                      per_axis: int, hold_steps: int = 1, tol: float = 1e-4,
                      applied=None) -> dict:
    """Solve and save one sampled-data minimum-time grid
    (:func:`~ndclf.grid_solver.sampled.solve_sampled_time`) with the env's step map
    (:func:`~ndclf.systems.integration.held_step`, ``hold_steps`` steps of ``dt`` per control),
    staying in the system's state box and on the grid, over the controls of
    :func:`sampled_controls` (``applied``: the env's engine mapping); its report row."""
    import torch

    from ndclf.grid_solver.sampled import box_membership, solve_sampled_time
    from ndclf.systems.integration import held_step

    grid = grid_for(system, spec)
    box = box_membership(system)
    glo = torch.tensor(grid.lo, dtype=torch.float64)
    ghi = torch.tensor(grid.hi, dtype=torch.float64)
    periodic = torch.tensor(grid.periodic)

    def in_box(x):
        on_grid = ((x >= glo.to(x)) & (x <= ghi.to(x))) | periodic.to(x.device)
        return box(x) & on_grid.all(-1)

    def step(x, u):
        for _ in range(hold_steps):
            x = held_step(system, x, u, dt)
        return x

    controls = sampled_controls(system, target, per_axis, applied)
    vg = solve_sampled_time(step, grid, target=target, dt=dt * hold_steps, controls=controls,
                            horizon=horizon, in_box=in_box, tol=tol, name=system.name,
                            progress=True)
    # the control set stays out of the file (the report row holds it): it follows from these
    # settings, and a new metadata key would change the content hash of every grid re-solved
    # since records were written (their fingerprints would read "content changed")
    vg.extras.update({"env_dt": dt, "hold_steps": hold_steps, "per_axis": per_axis})
    vg.save(path)
    describe = getattr(target, "describe", None)
    return {"name": path.stem, "system": system.name, "shape": list(grid.shape),
            "kind": "sampled_time", "converged": vg.converged, "residual": vg.residual,
            "iterations": vg.iterations, "horizon": horizon, "dt": dt * hold_steps,
            "hold_steps": hold_steps, "controls": int(controls.shape[0]),
            "control_set": controls.tolist(),
            "unreached_fraction": vg.extras.get("unreached_fraction"),
            "clf_check_fraction": None, "wall_time": vg.wall_time, "path": str(path),
            "target": describe() if describe is not None else None}


def solve_reach_one(system, spec, settings, target, path: Path, horizon: float = 30.0,
                    stay_in_box: bool = False) -> dict:
    """Solve and save one reach-time grid (:func:`~ndclf.grid_solver.solve_reach_time` on the
    grid of ``spec``, its solver settings without the CLVF target offset; with ``stay_in_box``
    the system's state box is a reach-avoid constraint); its report row (with ``target``: the
    target's description where it has one, e.g. a holdable ellipsoid's centre, extents and
    holding rate)."""
    from ndclf.grid_solver import solve_reach_time
    from ndclf.grid_solver.reach import box_constraint

    settings = settings.replace(target_offset=0.0, progress=False, compile=False)
    grid = grid_for(system, spec)
    vg = solve_reach_time(system, grid, target=target, horizon=horizon, settings=settings,
                          constraint=box_constraint(system) if stay_in_box else None)
    vg.save(path)
    describe = getattr(target, "describe", None)
    return {"name": path.stem, "system": system.name, "shape": list(grid.shape),
            "kind": "reach_time", "converged": vg.converged, "residual": vg.residual,
            "iterations": vg.iterations, "marched_time": vg.extras.get("marched_time"),
            "horizon": horizon, "unreached_fraction": vg.extras.get("unreached_fraction"),
            # the march ran to the horizon: T is exact below it and capped at it elsewhere (the
            # contract of a finite horizon, not a failure to converge)
            "reached_horizon": (not vg.converged and vg.extras.get("marched_time", 0.0)
                                >= horizon - 0.5 * vg.extras.get("dt", 0.0)),
            "stay_in_box": stay_in_box,
            "constrained_fraction": vg.extras.get("constrained_fraction"),
            "clf_check_fraction": None, "wall_time": vg.wall_time, "path": str(path),
            "target": describe() if describe is not None else None}


def _job_size(solve) -> Optional[tuple]:
    """``(system, grid, settings, clvf)`` of a job of :func:`kind_jobs` (``clvf``: a CLVF march,
    timed by :func:`probe_time`; False for a reach grid), None for a kind's own solver."""
    func = getattr(solve, "func", None)
    if func is solve_one:
        system, grid, settings = solve.args[:3]
        return system, grid, settings, True
    if func is solve_reach_one:
        system, spec, settings = solve.args[:3]
        return system, grid_for(system, spec), settings, False
    return None


def kind_jobs(cfg, system, check_tol: float = CHECK_TOL) -> list[tuple]:
    """``(file stem, solve: path -> report row)`` of every grid the config asks for, as the kinds
    of W say (:attr:`ndclf.potentials.PotentialKind.grids`, in registry order; a grid two kinds
    read is solved once): the subsystem CLVF grids, ``full``, the reach grids, a kind's own.
    Bad bounds fail here, before anything is solved."""
    from ndclf.config import ConfigError
    from ndclf.potentials import KINDS

    needs = {}
    for kind in KINDS.values():
        for job in kind.grids(cfg):
            needs.setdefault(job.stem, job)
    reach = [j for j in needs.values() if j.solver == "reach"]
    targets = {}
    if reach:
        targets = {name: (sys_, spec, target) for name, sys_, spec, target in reach_jobs(
            cfg, system, subsystems=any(j.subsystem is not None for j in reach),
            full=any(j.subsystem is None for j in reach))}
    sampled = {}
    from ndclf.systems import get_definition
    definition = get_definition(cfg.system)
    if any(j.solver == "sampled" for j in needs.values()):
        sampled = {name: (sys_, spec, target)
                   for name, sys_, spec, target in sampled_jobs(cfg, system)}
    jobs = []
    for stem, job in needs.items():
        if callable(job.solver):
            jobs.append((stem, partial(job.solver, cfg, system)))
        elif job.solver == "clvf" and job.subsystem is not None:
            spec = next(s for s in cfg.subsystems if s.name == job.subsystem)
            sub = system.subsystem(spec.name)
            jobs.append((stem, partial(solve_one, sub, grid_for(sub, spec), cfg.solver_for(spec),
                                       check_tol=check_tol)))
        elif job.solver == "clvf":
            if len(cfg.full_grid.shape) != system.state_dim:
                raise ConfigError(f"full_grid.shape: needs {system.state_dim} entries, got "
                                  f"{len(cfg.full_grid.shape)}")
            jobs.append((stem, partial(solve_one, system, grid_for(system, cfg.full_grid),
                                       cfg.solver_for(cfg.full_grid), check_tol=check_tol)))
        elif job.solver == "reach":
            if stem not in targets:
                raise ValueError(f"grid {stem!r}: the 'reach' solver writes reach_<subsystem> and "
                                 f"reach_full ({', '.join(targets)}); give a kind's own grid a "
                                 f"callable solver")
            sys_, spec, target = targets[stem]
            grid_for(sys_, spec)  # bad bounds fail here, before anything is solved
            jobs.append((stem, partial(solve_reach_one, sys_, spec, cfg.solver_for(spec), target,
                                       horizon=cfg.reach.horizon,
                                       stay_in_box=cfg.reach.stay_in_box)))
        elif job.solver == "sampled":
            sys_, spec, target = sampled[stem]
            grid_for(sys_, spec)
            jobs.append((stem, partial(solve_sampled_one, sys_, spec, target,
                                       dt=control_period(cfg), horizon=cfg.reach.horizon,
                                       per_axis=cfg.reach.control_samples,
                                       hold_steps=cfg.reach.hold_steps,
                                       tol=cfg.reach.sampled_tol,
                                       applied=definition.applied_control)))
        else:
            raise ValueError(f"grid {stem!r}: unknown solver {job.solver!r} (allowed: 'clvf', "
                             f"'reach', 'sampled' or a callable)")
    return jobs


def format_table(rows: list[dict]) -> str:
    """The report rows as a fixed-width text table."""
    head = (f"{'grid':<16} {'shape':<18} {'conv':<5} {'residual':>9} {'iters':>7} {'CLF ok':>7} "
            f"{'time s':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['name']:<16} {'x'.join(map(str, r['shape'])):<18} "
                     f"{_converged(r):<5} {r['residual']:>9.2e} "
                     f"{r['iterations']:>7d} {_percent(r.get('clf_check_fraction')):>7} "
                     f"{r['wall_time']:>8.1f}")
    return "\n".join(lines)


def _converged(row: dict) -> str:
    """``yes``, ``NO``, or ``hzn`` for a reach grid whose march ran to its horizon."""
    if row["converged"]:
        return "yes"
    return "hzn" if row.get("reached_horizon") else "NO"


def _percent(x) -> str:
    return "-" if x is None else f"{x:.1%}"


def _solve_named(name: str, solve, path: Path) -> dict:
    """``solve(path)``, with a model that fails on the grid reported as a ConfigError naming the
    grid (the subsystem, ``full`` or ``reach_<subsystem>``) and the state
    (:class:`~ndclf.grid_solver.broadcast_fields.NonFiniteFieldError`: the dynamics are NaN or
    inf on part of the grid box, e.g. near its edge, where the config's sampled check of an own
    model may not look)."""
    from ndclf.config import ConfigError
    from ndclf.grid_solver.broadcast_fields import NonFiniteFieldError
    try:
        return solve(path)
    except NonFiniteFieldError as exc:
        what = "the full grid" if name == "full" else f"grid {name!r}"
        raise ConfigError(f"{what}: {exc}") from None


def main(args) -> int:
    """Solve every subsystem grid of the config; 0 if all converged (a reach grid also when its
    march ran to the horizon), 1 otherwise."""
    from ndclf.config import ConfigError, load_config
    from ndclf.systems import get_system

    cfg = load_config(args.config, args.overrides)
    system = get_system(cfg.system)
    jobs = kind_jobs(cfg, system, check_tol=args.check_tol)
    sizes = {name: _job_size(solve) for name, solve in jobs}  # for the cost estimates
    if getattr(args, "reach_only", False):
        if not cfg.reach.any:
            raise ConfigError("--reach-only: the config's `reach:` section asks for no reach grid "
                              "(set reach.subsystems and/or reach.full to true)")
        jobs = [job for job in jobs if job[0].startswith("reach_")]
    if args.only:
        known = [job[0] for job in jobs]
        unknown = sorted(set(args.only) - set(known))
        if unknown:
            raise ConfigError(f"--only: unknown grid(s) {', '.join(unknown)}; allowed: "
                              f"{', '.join(known)}")
        jobs = [job for job in jobs if job[0] in args.only]
    if not jobs:
        raise ConfigError("subsystems: the config names no grid to solve")
    # the cost of each grid, before any march: memory refused above what the machine has
    costs = [(name, grid_cost(sizes[name][1], sizes[name][2])) for name, _ in jobs
             if sizes.get(name) is not None]
    check_costs(costs, getattr(args, "force", False), cfg.solver.device)
    for name, cost in costs:
        sub, grid, settings, clvf = sizes[name]
        timing = probe_time(sub, grid, settings) if clvf else None
        print(cost_line(name, cost, timing), file=sys.stderr, flush=True)
    rows = [_solve_named(name, solve, cfg.grid_dir / f"{name}.pt") for name, solve in jobs]
    report_path = cfg.output_path / "solve_report.json"
    solved = {r["name"] for r in rows}
    if args.only and report_path.is_file():  # keep the rows of grids this call did not solve
        previous = json.loads(report_path.read_text()).get("grids", [])
        rows = [r for r in previous if r.get("name") not in solved] + rows
    report = {"experiment": cfg.experiment, "system": cfg.system,
              "solver": cfg.solver.to_dict(), "grids": rows}
    _write_json(cfg.output_path / "solve_report.json", report)
    print(format_table(rows))
    print(f"report: {cfg.output_path / 'solve_report.json'}")
    return 0 if all(r["converged"] or r.get("reached_horizon") for r in rows) else 1
