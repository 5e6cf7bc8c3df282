"""Minimum time to reach a target set, from the same grid machinery as the CLVF solve.

T(x) = inf over admissible controls of the first time t with target(x(t)) ≤ 0 (s). It is read off
the backward reachable tube: with τ the time to go,

    V(·, 0) = target,   ∂V/∂τ = min(0, Ĥ(x, ∇⁻V, ∇⁺V)),

where Ĥ is the Lax-Friedrichs Hamiltonian of min_u ∇V·f (``hamiltonian.py``) on upwind
derivatives, stepped with TVD Runge-Kutta at the CFL time step. V(x, τ) ≤ 0 exactly when x can
reach the target within τ (V is not floored at 0: a flat floor stalls the Lax-Friedrichs front;
the kink that the target's minimum leaves inside the tube diffuses outward and delays the front
by O(h) at first order, ~3% of the distance on ẋ = u at h = 0.05, 1e-4 with WENO5), so T(x) is the first τ at which V(x, τ) crosses 0, found per node by
linear interpolation between the two steps that bracket the crossing (sub-step accuracy; for a
target that is a signed distance the error is that of the scheme, not of dt). Nodes with
target ≤ 0 have T = 0. Nodes not reached within ``horizon`` get T = horizon and are counted in
``extras["unreached_fraction"]`` (their true value is larger, possibly +∞).

The march stops when every node is reached, when V has stopped moving (max |ΔV|/dt < tol over
the unreached nodes: the rest is unreachable on this grid), or at the horizon.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Optional

import torch

from ndclf.grid_solver.clvf import _check_inputs, resolve_settings
from ndclf.grid_solver.derivatives import upwind_derivatives
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.hamiltonian import grid_dynamics, lax_friedrichs
from ndclf.grid_solver.settings import SolverSettings
from ndclf.grid_solver.time_stepping import tvd_rk_step
from ndclf.grid_solver.value_grid import ValueGrid

Tensor = torch.Tensor


def signed_target_on_grid(target: Callable[[Tensor], Tensor], grid: Grid, dtype, device) -> Tensor:
    """The reach target on every node, ``grid.shape`` (negative inside the goal set, unlike a
    CLVF target); raises ValueError unless it gives one finite value per state."""
    x = grid.states(torch.float64).reshape(-1, grid.ndim)
    val = target(x)
    if not isinstance(val, torch.Tensor) or tuple(val.shape) != (x.shape[0],):
        shape = tuple(val.shape) if isinstance(val, torch.Tensor) else type(val).__name__
        raise ValueError(f"target must map states (batch, {grid.ndim}) to (batch,), got {shape}")
    if not bool(torch.isfinite(val).all()):
        raise ValueError("target returned non-finite values on the grid")
    return val.to(torch.float64).reshape(grid.shape).to(dtype=dtype, device=device)


def solve_reach_time(system, grid: Grid, *, target: Callable[[Tensor], Tensor],
                     horizon: Optional[float] = None, settings: Optional[SolverSettings] = None,
                     **overrides) -> ValueGrid:
    """The minimum time to reach {target(x) ≤ 0} on ``grid`` (module docstring), in s.

    Args:
        system: a ControlAffineSystem or FiniteControlSystem with ``state_dim == grid.ndim``.
        grid: the :class:`Grid`.
        target: callable from states ``(batch, n)`` to ``(batch,)``; the goal set is where it is
            ≤ 0 (best a signed distance to the set, in state units).
        horizon: largest time to march, s (default ``settings.max_time``).
        settings: :class:`SolverSettings` (``scheme``, ``rk_order``, ``cfl``, ``tol``,
            ``dissipation``, ``dtype``, ``device``, ``max_iterations``, ``max_wall_time``,
            ``check_interval`` are used; ``gamma`` is ignored); ``**overrides`` replace fields.
    Returns:
        a :class:`ValueGrid` of T (``gamma = 0``, ``extras["kind"] = "reach_time"``) whose
        ``converged`` says the march ended because every node was reached or V stopped moving.
    Raises:
        TypeError/ValueError: bad grid, system, target or horizon.
    """
    settings = resolve_settings(settings, None, overrides)
    _check_inputs(system, grid)
    if not callable(target):
        raise TypeError("target must be a callable (batch, n) -> (batch,)")
    horizon = settings.max_time if horizon is None else float(horizon)
    if not (horizon > 0 and math.isfinite(horizon)):
        raise ValueError(f"horizon must be a finite number of seconds > 0, got {horizon!r}")
    start = time.perf_counter()
    dtype, device = getattr(torch, settings.dtype), torch.device(settings.device)
    g = signed_target_on_grid(target, grid, dtype, device)
    dyn = grid_dynamics(system, grid, dissipation=settings.dissipation, dtype=dtype, device=device)
    rate = dyn.max_rate(grid.spacing)
    dt = settings.cfl / rate if rate > 0 else horizon
    spacing, periodic = grid.spacing, grid.periodic

    def rhs(V: Tensor) -> Tensor:
        pm, pp = [], []
        for i in range(grid.ndim):
            a, b = upwind_derivatives(V, i, spacing[i], periodic[i], settings.scheme)
            pm.append(a)
            pp.append(b)
        return torch.clamp(lax_friedrichs(dyn, pm, pp), max=0.0)

    V = g.clone()
    T = torch.where(g <= 0, torch.zeros_like(g), torch.full_like(g, math.inf))
    tau, iterations, residual, converged = 0.0, 0, math.inf, False
    while iterations < settings.max_iterations and tau < horizon:
        if settings.max_wall_time is not None and time.perf_counter() - start > settings.max_wall_time:
            break
        Vn = torch.minimum(tvd_rk_step(rhs, V, dt, settings.rk_order), V)  # the tube only grows
        crossed = (Vn <= 0) & torch.isinf(T)
        if bool(crossed.any()):
            frac = (V / (V - Vn).clamp_min(1e-300)).clamp(0.0, 1.0)
            T = torch.where(crossed, tau + frac * dt, T)
        iterations += 1
        tau += dt
        unreached = torch.isinf(T)
        if not bool(unreached.any()):
            residual, converged, V = 0.0, True, Vn
            break
        if iterations % settings.check_interval == 0:
            residual = float(((V - Vn).abs() * unreached).max()) / dt
            if residual < settings.tol:
                converged, V = True, Vn
                break
        V = Vn
    unreached = torch.isinf(T)
    values = torch.where(unreached, torch.full_like(T, min(tau, horizon)), T)
    extras = {"kind": "reach_time", "horizon": horizon, "marched_time": tau, "dt": dt,
              "unreached_fraction": float(unreached.to(torch.float64).mean()),
              "target_fraction": float((g <= 0).to(torch.float64).mean()),
              "points": grid.num_points}
    return ValueGrid(values, grid, gamma=0.0, converged=converged, residual=residual,
                     iterations=iterations, wall_time=time.perf_counter() - start,
                     settings=settings.to_dict(), system_name=getattr(system, "name", ""),
                     extras=extras)
