"""The grid CLVF solve: march max{g − V, min_u ∇V·f + γV} = 0 backward to convergence.

With τ the time to go (s), the march is

    V(·, 0) = g,   ∂V/∂τ = Ĥ(x, ∇⁻V, ∇⁺V) + γV,   then V ← max(V, g) after every step,

where Ĥ is the Lax-Friedrichs numerical Hamiltonian of min_u ∇V·f (``hamiltonian.py``) on upwind
derivatives (``derivatives.py``), stepped with TVD Runge-Kutta at a CFL time step
dt = cfl / (max_x Σ_i α_i/h_i + γ). Per step, after the projection:

* nodes pinned by ``pinning.pin_mask`` are reset to V = g;
* nodes reaching the divergence threshold are clamped to it and frozen (∂V/∂τ = 0 from then on):
  they lie outside the region stabilizable at rate γ, where the true V is +∞;
* every ``check_interval`` steps the residual max |ΔV|/dt over the non-frozen, non-pinned nodes is
  measured; the solve has converged when it is below ``tol``.

The dynamics are evaluated once (they are time-invariant) on broadcastable sub-grids
(``fields.py``), so the states are never materialized.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Callable, Optional

import torch
from tqdm.auto import tqdm

from ndclf.grid_solver.derivatives import upwind_derivatives
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.hamiltonian import GridDynamics, grid_dynamics, lax_friedrichs
from ndclf.grid_solver.pinning import pin_mask
from ndclf.grid_solver.scis import scis_level as scis_pass
from ndclf.grid_solver.settings import SolverSettings
from ndclf.grid_solver.targets import (default_weights, target_on_grid, weighted_norm,
                                       weighted_norm_on_grid)
from ndclf.grid_solver.time_stepping import tvd_rk_step
from ndclf.grid_solver.value_grid import ValueGrid

Tensor = torch.Tensor


def resolve_settings(settings: Optional[SolverSettings], gamma: Optional[float],
                     overrides: dict) -> SolverSettings:
    """``settings`` (default :class:`SolverSettings`) with ``gamma`` and keyword overrides applied."""
    if settings is None:
        settings = SolverSettings()
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a SolverSettings, got {type(settings).__name__}")
    if gamma is not None:
        overrides = dict(overrides, gamma=gamma)
    return settings.replace(**overrides)


def _check_inputs(system, grid: Grid) -> None:
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be an ndclf.grid_solver.Grid, got {type(grid).__name__}")
    n = getattr(system, "state_dim", None)
    if n is None:
        raise TypeError(f"system must be a ControlAffineSystem or FiniteControlSystem, got "
                        f"{type(system).__name__}")
    if n != grid.ndim:
        raise ValueError(f"system {getattr(system, 'name', '')!r} has state_dim = {n} but the grid "
                         f"has {grid.ndim} dimensions")
    periodic = tuple(getattr(system, "periodic", ()) or ())
    if periodic and periodic != grid.periodic:
        warnings.warn(f"grid periodic axes {grid.periodic} differ from the system's {periodic}",
                      RuntimeWarning)


def make_step(dyn: GridDynamics, grid: Grid, g: Tensor, pinned: Tensor, gamma: float, dt: float,
              threshold: float, scheme: str, rk_order: int) -> Callable[[Tensor, Tensor], tuple]:
    """One full march step ``(V, active) -> (V_new, active_new)``.

    ``active`` is a 0/1 tensor of the grid shape (1 on nodes neither frozen nor pinned).
    """
    spacing, periodic = grid.spacing, grid.periodic

    def step(V: Tensor, active: Tensor) -> tuple[Tensor, Tensor]:
        def rhs(W: Tensor) -> Tensor:
            pm, pp = [], []
            for i in range(grid.ndim):
                a, b = upwind_derivatives(W, i, spacing[i], periodic[i], scheme)
                pm.append(a)
                pp.append(b)
            return (lax_friedrichs(dyn, pm, pp) + gamma * W) * active

        Vn = tvd_rk_step(rhs, V, dt, rk_order)
        Vn = torch.where(pinned, g, torch.maximum(Vn, g))
        Vn = torch.clamp(Vn, max=threshold)
        return Vn, active * (Vn < threshold).to(V.dtype)

    return step


def _compiled(step, settings: SolverSettings, grid: Grid):
    if not settings.compile or grid.num_points < settings.compile_min_points:
        return step, False
    try:
        return torch.compile(step, dynamic=False), True
    except Exception as exc:  # noqa: BLE001 - any backend failure means: run eager
        warnings.warn(f"torch.compile unavailable ({exc}); running eager", RuntimeWarning)
        return step, False


def march(system, grid: Grid, g: Tensor, target: Callable[[Tensor], Tensor], gamma: float,
          settings: SolverSettings, dyn: Optional[GridDynamics] = None, label: str = "CLVF", *,
          on_residual: Optional[Callable[[int, float, float], None]] = None) -> ValueGrid:
    """March one CLVF (decay rate ``gamma`` in 1/s) from V = g; returns the :class:`ValueGrid`.

    ``on_residual(step, residual, marched_time)`` is called at every residual check (every
    ``settings.check_interval`` steps), e.g. to log the residual per step."""
    start = time.perf_counter()
    dtype = getattr(torch, settings.dtype)
    device = torch.device(settings.device)
    if dyn is None:
        dyn = grid_dynamics(system, grid, dissipation=settings.dissipation, dtype=dtype, device=device)
    rate = dyn.max_rate(grid.spacing) + gamma
    dt = settings.cfl / rate if rate > 0 else settings.max_time
    gmax = float(g.max())
    threshold = (settings.divergence_threshold if settings.divergence_threshold is not None
                 else settings.divergence_factor * max(gmax, 1e-12))
    if threshold <= gmax:
        raise ValueError(f"divergence_threshold = {threshold} must exceed the largest target value "
                         f"on the grid ({gmax})")
    pinned, pin_info = pin_mask(system, grid, g, target, settings.pin_radius)
    V = g.clone()
    active = (~pinned).to(dtype)
    step = make_step(dyn, grid, g, pinned, gamma, dt, threshold, settings.scheme, settings.rk_order)
    fast_step, compiled = _compiled(step, settings, grid)

    iterations, residual, converged, marched = 0, math.inf, False, 0.0
    bar = tqdm(desc=f"{label} {getattr(system, 'name', '')} γ={gamma:g}", unit="step",
               disable=not settings.progress, leave=False)
    try:
        while iterations < settings.max_iterations and marched < settings.max_time:
            if settings.max_wall_time is not None and time.perf_counter() - start > settings.max_wall_time:
                break
            check = (iterations + 1) % settings.check_interval == 0
            previous = V if check else None
            try:
                V, new_active = fast_step(V, active)
            except Exception as exc:  # noqa: BLE001 - compile errors surface on the first call
                if not compiled:
                    raise
                warnings.warn(f"torch.compile failed ({type(exc).__name__}: {exc}); running eager",
                              RuntimeWarning)
                fast_step, compiled = step, False
                V, new_active = step(V, active)
            iterations += 1
            marched += dt
            bar.update(1)
            if check:
                moving = active > 0
                residual = float(((V - previous).abs() * active).max()) / dt if bool(moving.any()) else 0.0
                bar.set_postfix(residual=f"{residual:.2e}", t=f"{marched:.2f}s")
                if on_residual is not None:
                    on_residual(iterations, residual, marched)
                if residual < settings.tol:
                    converged = True
                    active = new_active
                    break
            active = new_active
    finally:
        bar.close()
    if not math.isfinite(residual):
        residual = float(((V - step(V, active)[0]).abs() * active).max()) / dt
    frozen = (V >= threshold) & ~pinned
    if bool(frozen.all()):
        converged = False  # nothing finite is left: not a CLVF, whatever the residual says
        warnings.warn(f"every node of {getattr(system, 'name', '')!r} diverged: no state is "
                      f"stabilizable at rate γ = {gamma:g} to the target's minimum (a system that "
                      f"cannot stop there needs its SCIS level m: a target such as g − m)",
                      RuntimeWarning)
    extras = {"marched_time": marched, "dt": dt, "threshold_source":
              "setting" if settings.divergence_threshold is not None else "factor",
              "diverged_fraction": float(frozen.to(torch.float64).mean()),
              "pinning": pin_info, "compiled": compiled,
              "dynamics": {"fallback_full_grid": dyn.info.get("fallback_full_grid", False),
                           "stored_values": dyn.info.get("stored_values"),
                           "full_values": dyn.info.get("full_values")},
              "points": grid.num_points}
    return ValueGrid(V, grid, gamma=gamma, converged=converged, residual=residual,
                     iterations=iterations, wall_time=time.perf_counter() - start,
                     settings=settings.to_dict(), system_name=getattr(system, "name", ""),
                     divergence_threshold=threshold, extras=extras)


def _offset_target(target: Callable[[Tensor], Tensor], offset: float) -> Callable[[Tensor], Tensor]:
    """g ← max(g − offset, 0) as a callable."""
    return lambda x: (target(x) - offset).clamp_min(0)


def solve_clvf(system, grid: Grid, gamma: Optional[float] = None,
               target: Optional[Callable[[Tensor], Tensor]] = None,
               settings: Optional[SolverSettings] = None, *,
               on_residual: Optional[Callable[[int, float, float], None]] = None,
               **overrides) -> ValueGrid:
    """Solve the CLVF of ``system`` on ``grid`` to convergence.

    Args:
        system: a :class:`~ndclf.systems.ControlAffineSystem` (analytic bang-bang minimum over its
            control box) or :class:`~ndclf.systems.FiniteControlSystem`, with ``state_dim ==
            grid.ndim``.
        grid: the :class:`Grid`; periodic axes should match the system's angles.
        gamma: decay rate γ >= 0 in 1/s (default ``settings.gamma``).
        target: g, a callable from states ``(batch, n)`` to ``(batch,)``; default the weighted norm
            of :mod:`ndclf.grid_solver.targets` (``settings.target_weights``).
        settings: :class:`SolverSettings`; ``**overrides`` replace single fields (``scheme="first"``).
        on_residual: called as ``on_residual(step, residual, marched_time)`` at every residual
            check of the march (see :func:`march`).
    Returns:
        the :class:`ValueGrid`; with ``settings.scis`` its ``scis_level`` is the level m of the
        smallest control-invariant set {V₀ <= m}, computed by the min-max path pass of
        :mod:`ndclf.grid_solver.scis` (which converges exactly; ``extras["scis"]`` says how);
        a γ = 0 solve without ``scis`` records the minimum of its marched V₀, which numerical
        dissipation lifts the longer it marches.
    Raises:
        ValueError: mismatched dimensions, a bad setting (γ < 0 …) or a target of the wrong shape.
    """
    settings = resolve_settings(settings, gamma, overrides)
    _check_inputs(system, grid)
    dtype = getattr(torch, settings.dtype)
    device = torch.device(settings.device)
    goal = getattr(system, "goal", None)
    goal = [0.0] * grid.ndim if goal is None else [float(v) for v in goal]
    if target is None:
        weights = default_weights(grid, settings.target_weights)
        target = weighted_norm(grid, goal, weights)
        g = weighted_norm_on_grid(grid, goal, weights, dtype, device)
    else:
        if not callable(target):
            raise TypeError("target must be a callable (batch, n) -> (batch,)")
        g = target_on_grid(target, grid, dtype, device)
    if settings.target_offset > 0:
        target, g = _offset_target(target, settings.target_offset), (g - settings.target_offset).clamp_min(0)
    dyn = grid_dynamics(system, grid, dissipation=settings.dissipation, dtype=dtype, device=device)
    scis_level, scis_info = None, None
    if settings.scis:
        scis_level, _, scis_info = scis_pass(system, grid, g)
    result = march(system, grid, g, target, settings.gamma, settings, dyn,
                   on_residual=on_residual)
    if settings.gamma == 0 and not settings.scis:
        scis_level = result.min_value  # the marched V₀'s minimum (creeps upward: see scis.py)
    result.scis_level = scis_level
    if scis_info is not None:
        result.extras["scis"] = scis_info
    return result
