"""The SCIS level: the smallest m such that {g ≤ m} contains a control-invariant set.

m = min_x V₀(x) with V₀(x) = inf_u sup_{t≥0} g(x(t)) (the γ = 0 CLVF). Marching V₀ with a
dissipative scheme does not converge to it: a monotone scheme behaves like a controlled random
walk, along which sup_t g grows without bound, so min V₀ creeps upward with the marched time
(Dubins car, 81×81×48, first order: 1.65 at 5 s, 2.03 at 10 s, 2.32 at 20 s against 4/π = 1.27).

This pass computes V₀ on the grid's nodes as the value of a finite min-max path problem instead:

    V(x) = max(g(x), min_{u ∈ U} max(ĝ_u(x), min_{y ∈ corners(Φ_u^Δ(x))} V(y))),

where Φ_u^Δ is the flow over Δ seconds under the constant control u (RK4, 16 sub-steps), U is
each control at its lower bound, centre and upper bound (their product; a FiniteControlSystem's
own rows), and corners(z) are the 2ⁿ nodes of the cell containing z (periodic axes wrapped, a
flow leaving a non-periodic box has no successor), and ĝ_u(x) is the largest target along the
flow (g interpolated at its sub-steps, so that a path cannot step over a peak of g). Starting from
V = g the iteration is monotone and the values stay in the finite set of node targets, so it reaches
its fixed point exactly in finitely many sweeps: ``converged`` is exact. Choosing the best corner
lets the path round towards lower values, so the level is a lower bound of the exact one up to the
time discretization (the optimal control of an invariant circle is constant, exact here); its error
is O(h/(vΔ)): Δ defaults to ``cells`` times the slowest per-axis crossing time of one cell, so a
step moves several cells and the rounding is a small perturbation. Dubins car over [−3, 3]² ×
[−π, π), 81×81×48: 1.2254 (−3.8% from 4/π) in 27 sweeps, 8 s on one core (without the path
maximum ĝ: 1.186, −6.9%).

Memory: the successor table holds |U|·2ⁿ indices per node (int64): 60 MB for the Dubins
81×81×48 grid; meant for the γ = 0 pass of low-dimensional systems that cannot stop.
"""

from __future__ import annotations

import itertools
import math
import time
from typing import Optional

import torch

from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.hamiltonian import grid_dynamics
from ndclf.grid_solver.value_grid import _cell_coordinates, interpolate

Tensor = torch.Tensor


def scis_controls(system) -> Tensor:
    """The control set U of the pass: ``(K, m)`` (box bounds and centre per control, or a
    FiniteControlSystem's rows)."""
    if hasattr(system, "controls"):
        return system.controls.to(torch.float64)
    lo, hi = system.control_lo.to(torch.float64), system.control_hi.to(torch.float64)
    levels = [(a, 0.5 * (a + b), b) for a, b in zip(lo.tolist(), hi.tolist())]
    return torch.tensor(list(itertools.product(*levels)), dtype=torch.float64)


def _flow(system, x: Tensor, u: Tensor, duration: float, grid: Grid, g: Tensor,
          substeps: int = 16) -> tuple[Tensor, Tensor]:
    """End states of the flow and the largest interpolated target along the sub-steps."""
    h = duration / substeps
    peak = torch.full(x.shape[:1], -math.inf, dtype=torch.float64)
    for _ in range(substeps):
        k1 = system.dynamics(x, u)
        k2 = system.dynamics(x + 0.5 * h * k1, u)
        k3 = system.dynamics(x + 0.5 * h * k2, u)
        k4 = system.dynamics(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        peak = torch.maximum(peak, interpolate(g.unsqueeze(0), grid, x)[0])
    return x, peak


def default_step(system, grid: Grid, cells: float = 6.0) -> float:
    """Δ = ``cells`` × max over axes of (cell width / largest speed along that axis), s."""
    dyn = grid_dynamics(system, grid, dissipation="global", dtype=torch.float64)
    times = [h / float(a.max()) for h, a in zip(grid.spacing, dyn.alpha) if float(a.max()) > 0]
    if not times:
        raise ValueError(f"{getattr(system, 'name', 'system')}: the dynamics are zero on the grid")
    return cells * max(times)


def successors(system, grid: Grid, g: Tensor, step: float, controls: Tensor,
               chunk: int = 1 << 18) -> tuple[Tensor, Tensor]:
    """``(succ, peak)``: ``(N, K·2ⁿ)`` flat node indices of the corners reached from every node
    (−1: left the box) and ``(N, K)`` the largest target along each flow (interpolated at the
    sub-steps, so a peak of g between two nodes of the path is not stepped over)."""
    n = grid.ndim
    strides = [math.prod(grid.shape[i + 1:]) for i in range(n)]
    axes = grid.axes(torch.float64)
    total = grid.num_points
    K = controls.shape[0]
    out = torch.empty(total, K * (1 << n), dtype=torch.long)
    peaks = torch.empty(total, K, dtype=torch.float64)
    for start in range(0, total, chunk):
        idx = torch.arange(start, min(start + chunk, total))
        x = torch.stack([axes[i][(idx // strides[i]) % grid.shape[i]] for i in range(n)], -1)
        cols = []
        for k, u in enumerate(controls):
            e, peaks[start:start + x.shape[0], k] = _flow(system, x, u.expand(x.shape[0], -1),
                                                         step, grid, g)
            lower, upper, _ = _cell_coordinates(e, grid)
            outside = torch.zeros(x.shape[0], dtype=torch.bool)
            for i in range(n):
                if not grid.periodic[i]:
                    outside |= (e[:, i] < grid.lo[i]) | (e[:, i] > grid.hi[i])
            for corner in range(1 << n):
                flat = torch.zeros_like(lower[0])
                for i in range(n):
                    flat = flat + (upper[i] if (corner >> i) & 1 else lower[i]) * strides[i]
                cols.append(torch.where(outside, torch.full_like(flat, -1), flat))
        out[start:start + x.shape[0]] = torch.stack(cols, 1)
    return out, peaks


def scis_level(system, grid: Grid, g: Tensor, *, step: Optional[float] = None,
               max_sweeps: int = 100_000) -> tuple[float, Tensor, dict]:
    """The SCIS level of the target ``g`` (node values, ``grid.shape``) on ``grid``.

    Args:
        system: the system (``dynamics(x, u)``; a control box or a finite control set).
        grid: the grid of ``g``. step: Δ in s (default :func:`default_step`).
        max_sweeps: cap on the sweeps (the fixed point is normally reached in tens).
    Returns:
        ``(m, V₀, info)``: the level (min of V₀), V₀ on the nodes (``grid.shape``, float64) and
        ``{"step", "controls", "sweeps", "converged", "seconds"}``.
    """
    start = time.perf_counter()
    step = default_step(system, grid) if step is None else float(step)
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"step must be a finite number of seconds > 0, got {step!r}")
    U = scis_controls(system)
    g = g.detach().to("cpu", torch.float64)
    succ, peak = successors(system, grid, g, step, U)
    g = g.reshape(-1)
    corners = succ.shape[1] // U.shape[0]
    sentinel = torch.tensor([math.inf], dtype=torch.float64)
    V, converged, sweeps = g.clone(), False, 0
    while sweeps < max_sweeps:
        sweeps += 1
        best = torch.cat([V, sentinel])[succ].view(-1, U.shape[0], corners).amin(2)
        Vn = torch.maximum(g, torch.maximum(best, peak).amin(1))
        if torch.equal(Vn, V):
            converged = True
            break
        V = Vn
    finite = torch.isfinite(V)
    level = float(V[finite].min()) if bool(finite.any()) else math.inf
    V = torch.where(finite, V, torch.full_like(V, float(g.max())))
    info = {"method": "min-max path on the grid", "step": step, "controls": U.tolist(),
            "sweeps": sweeps, "converged": converged, "seconds": time.perf_counter() - start}
    return level, V.reshape(grid.shape), info
