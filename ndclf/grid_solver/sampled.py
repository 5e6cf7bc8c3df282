"""Sampled-data minimum time: the value of the task the agent faces at the env's control period.

The agent acts every Δ seconds with a zero-order hold, so the task's own value is the discrete-time
minimum time

    T_Δ(x) = min_u [Δ + T_Δ(F_Δ(x, u))],   T_Δ = 0 on the target,

with F_Δ the env's one-step map (:func:`ndclf.systems.integration.held_step`: the same RK4 step,
hold and periodic wrap the env uses). A state whose step leaves the state box is terminated by the
env (a failure), so a control that leaves the box is never part of a path here (stay in the box).

It is solved by semi-Lagrangian value iteration on a grid:

* for every node x and control sample u_k, the landing point F_Δ(x, u_k) is computed once, with
  whether it lies in the target (checked on the landing state itself, not interpolated: the
  target may be smaller than a cell), whether it leaves the box, and the 2^d corners and
  weights of its multilinear interpolation cell;
* each sweep is then a gather and a min: T ← min_k [Δ + (0 | H | Σ_c w_c T[i_c])], capped at the
  horizon H (nodes not reached within H hold T = H and are counted as unreached).

Starting from T = H off the target the sweeps decrease T monotonically (the update is monotone
and T = H is a supersolution); they stop when no node moves by more than ``tol`` (s).

T_Δ ≥ T (a held control is one of the continuous-time controls) and T_Δ → T as Δ → 0 on a fine
enough grid (Falcone & Ferretti 2014 for the semi-Lagrangian scheme); on a grid the scheme's
error is of order h²/Δ + h for linear interpolation, so Δ must not be small against the cell's
transit time (at Δ ≪ h/|f| the landing point stays in its own cell and interpolation smears T).

Decomposition: for subsystems that share no states or controls, each able to stay in its own
target under a held control, the product target is reached in maxᵢ T_Δ,ᵢ (each waits in its
target for the slowest); otherwise the max is a lower bound. Which of the two holds is a property
of the targets and Δ: the gate (``ndclf control --controller lookahead``) measures it.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, Optional

import torch

from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.value_grid import ValueGrid

Tensor = torch.Tensor


def control_samples(control_lo, control_hi, per_axis: int = 11) -> Tensor:
    """The control set of the sampled-data solve and of the lookahead controller.

    A tensor product of ``per_axis`` evenly spaced values per control axis, endpoints included, so
    the box's vertices are among the samples and the rest lie inside.

    Args:
        control_lo, control_hi: ``(m,)`` box bounds (physical units).
        per_axis: samples per axis (>= 2; 2 gives the vertices alone).
    Returns:
        float64 ``(per_axis**m, m)``; an axis with lo == hi contributes its single value.
    """
    lo = torch.as_tensor(control_lo, dtype=torch.float64).reshape(-1)
    hi = torch.as_tensor(control_hi, dtype=torch.float64).reshape(-1)
    if lo.shape != hi.shape:
        raise ValueError(f"control_lo and control_hi must have one entry per control, got "
                         f"{tuple(lo.shape)} and {tuple(hi.shape)}")
    if not isinstance(per_axis, int) or isinstance(per_axis, bool) or per_axis < 2:
        raise ValueError(f"per_axis (control samples per axis) must be an integer >= 2, got "
                         f"{per_axis!r}")
    axes = [torch.linspace(float(a), float(b), per_axis if b > a else 1, dtype=torch.float64)
            for a, b in zip(lo.tolist(), hi.tolist())]
    return torch.cartesian_prod(*axes).reshape(-1, lo.numel())


def add_axis_values(samples: Tensor, values) -> Tensor:
    """The tensor-product sample set of ``samples`` (``(K, m)``, a product of per-axis values)
    with one more value per axis (``values``, ``(m,)``: e.g. the control that holds a target),
    added where the axis has no value within 1e-9 of it (relative to the axis's span)."""
    m = samples.shape[1]
    values = torch.as_tensor(values, dtype=torch.float64).reshape(-1)
    if values.numel() != m:
        raise ValueError(f"need one value per control axis ({m}), got {values.numel()}")
    axes = []
    for j in range(m):
        axis = torch.unique(samples[:, j])
        span = float(axis.max() - axis.min()) or 1.0
        if not bool(((axis - values[j]).abs() <= 1e-9 * span).any()):
            axis = torch.sort(torch.cat([axis, values[j:j + 1]])).values
        axes.append(axis)
    return torch.cartesian_prod(*axes).reshape(-1, m)


def _landing_cells(grid: Grid, x: Tensor) -> tuple[Tensor, Tensor]:
    """Flat node indices ``(2^d, N)`` (int64) and weights ``(2^d, N)`` of the multilinear
    interpolation cell of each state ``x`` ``(N, d)`` (the rule of
    :func:`ndclf.grid_solver.value_grid.interpolate`: periodic axes wrap, others clamp)."""
    strides = [math.prod(grid.shape[i + 1:]) for i in range(grid.ndim)]
    index = torch.zeros(1, x.shape[0], dtype=torch.int64)
    weight = torch.ones(1, x.shape[0], dtype=x.dtype)
    for i in range(grid.ndim):
        i0, i1, t = grid.bracket(i, x[:, i])
        index = torch.cat([index + i0 * strides[i], index + i1 * strides[i]])
        weight = torch.cat([weight * (1 - t), weight * t])
    return index, weight


def solve_sampled_time(step: Callable[[Tensor, Tensor], Tensor], grid: Grid, *,
                       target: Callable[[Tensor], Tensor], dt: float, controls: Tensor,
                       horizon: float, in_box: Optional[Callable[[Tensor], Tensor]] = None,
                       tol: float = 1e-6, max_sweeps: Optional[int] = None,
                       dtype: torch.dtype = torch.float32, chunk: int = 1 << 18,
                       name: str = "", progress: bool = False) -> ValueGrid:
    """T_Δ on every node of ``grid`` by semi-Lagrangian value iteration (module docstring), in s.

    Args:
        step: F_Δ, ``(N, d)`` states and ``(N, m)`` controls -> ``(N, d)`` states after one
            period (for a system: ``lambda x, u: held_step(system, x, u, dt)``).
        grid: the :class:`Grid` (it should cover the state box; landing points off the grid are
            clamped to it on non-periodic axes).
        target: ``(N, d) -> (N,)``, ≤ 0 exactly on the target set (the ``reach:`` targets).
        dt: Δ, the control period, s (> 0).
        controls: ``(K, m)`` control samples (:func:`control_samples`), physical units.
        horizon: H, s: T is capped there; nodes not reached within H keep T = H.
        in_box: ``(N, d) -> bool (N,)``, where the env does not terminate (None: everywhere). A
            landing point outside it ends the episode as a failure: T = H there.
        tol: stop when the largest change of T in a sweep is below ``tol`` s.
        max_sweeps: cap on sweeps (default ``ceil(H/Δ)·4 + 10``).
        dtype: dtype of T and the weights (float32 halves memory; indices are int64).
        chunk: nodes per batch when computing landing points.
        name: the (sub)system's name (recorded; shown in progress lines).
        progress: print a progress line per sweep batch.
    Returns:
        a :class:`ValueGrid` with ``extras["kind"] = "sampled_time"``, ``extras["dt"] = Δ``,
        ``extras["unreached_fraction"]``, ``extras["controls"]`` (K) and ``extras["sweeps"]``;
        ``converged`` is True when the sweeps stopped moving before ``max_sweeps``.
    Raises:
        ValueError: bad Δ, horizon, controls, or a step/target of the wrong shape or non-finite.
    """
    start = time.perf_counter()
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt (the control period) must be a finite number of seconds > 0, got "
                         f"{dt!r}")
    if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon >= dt):
        raise ValueError(f"horizon must be a finite number of seconds >= dt = {dt}, got "
                         f"{horizon!r}")
    controls = torch.as_tensor(controls, dtype=torch.float64)
    if controls.ndim != 2 or controls.shape[0] < 1 or not bool(torch.isfinite(controls).all()):
        raise ValueError(f"controls must be a finite (K, m) tensor with K >= 1, got shape "
                         f"{tuple(controls.shape)}")
    d, N, K = grid.ndim, grid.num_points, controls.shape[0]
    corners = 1 << d
    nodes = grid.states(torch.float64).reshape(N, d)
    node_target = target(nodes)
    if not isinstance(node_target, Tensor) or tuple(node_target.shape) != (N,):
        raise ValueError(f"target must map states ({N}, {d}) to ({N},)")
    on_target = node_target <= 0
    node_in_box = (torch.ones(N, dtype=torch.bool) if in_box is None
                   else in_box(nodes).reshape(N).to(torch.bool))

    # int32 indices halve the largest array (index_select takes them)
    index = torch.empty(K, corners, N, dtype=torch.int32 if N < 2 ** 31 else torch.int64)
    weight = torch.empty(K, corners, N, dtype=dtype)
    hit = torch.empty(K, N, dtype=torch.bool)
    out = torch.empty(K, N, dtype=torch.bool)
    for k in range(K):
        for a in range(0, N, chunk):
            x = nodes[a:a + chunk]
            u = controls[k].expand(x.shape[0], -1)
            y = step(x, u)
            if tuple(y.shape) != tuple(x.shape):
                raise ValueError(f"step must map ({x.shape[0]}, {d}) states and "
                                 f"({x.shape[0]}, {controls.shape[1]}) controls to "
                                 f"({x.shape[0]}, {d}), got {tuple(y.shape)}")
            if not bool(torch.isfinite(y).all()):
                bad = x[~torch.isfinite(y).all(-1)][0].tolist()
                raise ValueError(f"step of {name or 'the system'} is not finite from state "
                                 f"{[round(v, 4) for v in bad]} with control "
                                 f"{controls[k].tolist()}")
            reached = target(y) <= 0
            hit[k, a:a + chunk] = reached
            left = (~in_box(y).reshape(-1).to(torch.bool) if in_box is not None
                    else torch.zeros_like(reached))
            out[k, a:a + chunk] = left & ~reached  # the env checks success first
            i, w = _landing_cells(grid, y)
            index[k, :, a:a + chunk] = i.to(index.dtype)
            weight[k, :, a:a + chunk] = w.to(dtype)
    fixed = on_target | ~node_in_box
    H = float(horizon)
    T = torch.full((N,), H, dtype=dtype)
    T[on_target] = 0.0
    max_sweeps = int(max_sweeps) if max_sweeps is not None else 4 * math.ceil(H / dt) + 10
    sweeps, change, converged = 0, math.inf, False
    while sweeps < max_sweeps:
        interp = (torch.index_select(T, 0, index.reshape(-1)).reshape(K, corners, N)
                  * weight).sum(1)                                # (K, N)
        cand = torch.where(hit, 0.0, torch.where(out, H, interp))
        Tn = (cand.min(0).values + dt).clamp_(max=H)
        Tn = torch.where(fixed, T, Tn)
        change = float((Tn - T).abs().max())
        T = Tn
        sweeps += 1
        if progress and (sweeps % 10 == 0 or change <= tol):
            print(f"sampled time {name}: sweep {sweeps}, max change {change:.3g} s, "
                  f"{time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
        if change <= tol:
            converged = True
            break
    unreached = (T >= H) & ~on_target & node_in_box
    extras = {"kind": "sampled_time", "dt": float(dt), "horizon": H, "controls": int(K),
              "sweeps": sweeps, "points": N,
              "unreached_fraction": float(unreached.to(torch.float64).mean()),
              "target_fraction": float(on_target.to(torch.float64).mean()),
              "outside_box_fraction": float((~node_in_box).to(torch.float64).mean())}
    return ValueGrid(T.reshape(grid.shape), grid, gamma=0.0, converged=converged,
                     residual=change / dt, iterations=sweeps,
                     wall_time=time.perf_counter() - start,
                     settings={"dt": float(dt), "horizon": H, "controls": int(K), "tol": tol},
                     system_name=name, extras=extras)


def box_membership(system) -> Callable[[Tensor], Tensor]:
    """``in_box`` for :func:`solve_sampled_time`: True where the state is inside the system's
    state box on every non-periodic axis (the env's termination test,
    :meth:`ndclf.systems.task.ControlTask.out_of_bounds`, negated)."""
    if system.state_lo is None or system.state_hi is None:
        return lambda x: torch.ones(x.shape[0], dtype=torch.bool)
    periodic = torch.tensor(system.periodic)
    centre = 0.5 * (system.state_hi + system.state_lo)
    half = torch.where(periodic, torch.full_like(centre, math.inf),
                       0.5 * (system.state_hi - system.state_lo))

    def in_box(x: Tensor) -> Tensor:
        return ~((x - centre.to(x)).abs() > half.to(x)).any(-1)

    return in_box
