"""Which nodes near the target's minimum are pinned to V = g during the march.

Why: Lax-Friedrichs dissipation lifts V at the minimum of g (the averaged gradient is zero there),
and with γ > 0 the γV term amplifies the lift until the interior diverges. Pinning V = g on a small
band around the minimum cures it, but only where the system can actually hold the target's zero
set: for the Dubins (x₁, θ) subsystem g = |x₁| vanishes on the whole line x₁ = 0, yet only the
headings θ = ±π/2 keep the car on it.

Rule: the *band* is every node within ``radius`` cells (Euclidean distance in index units) of the
nodes where g attains its grid minimum (the *minimum set*).
  * A node of the minimum set is *holdable* if a one-step check says the system can stay on the
    set: some test control u (every control at its lower bound, centre or upper bound for a
    control-affine system, plus the clipped least-squares equilibrium control; every row of a
    finite control set) keeps g(x + τ ẋ(x, u)) at the minimum, with τ moving at most half a cell.
    (A node merely *moving towards* the set does not count: the Dubins car crossing x₁ = 0 at
    θ = 0 overshoots.)
  * If the minimum set is point-like (it fits in one grid cell) and holdable (an equilibrium), the
    whole band is pinned; if it is point-like and not holdable (a system that cannot stop there),
    nothing is pinned.
  * Otherwise only the holdable nodes of the minimum set itself are pinned.
"""

from __future__ import annotations

import itertools
import math

import torch

from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.targets import Target

Tensor = torch.Tensor


def dilate(mask: Tensor, grid: Grid, radius: float) -> Tensor:
    """Nodes within ``radius`` cells (index units) of a True node; periodic axes wrap."""
    r = int(math.floor(radius))
    out = mask.clone()
    if r < 1:
        return out
    for offset in itertools.product(range(-r, r + 1), repeat=grid.ndim):
        if sum(o * o for o in offset) > radius * radius or not any(offset):
            continue
        shifted = mask
        for axis, o in enumerate(offset):
            if o == 0:
                continue
            shifted = torch.roll(shifted, o, dims=axis)
            if not grid.periodic[axis]:  # rolled-in entries from the far side are not neighbours
                index = [slice(None)] * grid.ndim
                index[axis] = slice(0, o) if o > 0 else slice(o, None)
                shifted = shifted.clone()
                shifted[tuple(index)] = False
        out |= shifted
    return out


def _test_controls(system) -> Tensor:
    if hasattr(system, "controls"):
        return system.controls.to(torch.float64)
    lo, hi = system.control_lo.to(torch.float64), system.control_hi.to(torch.float64)
    # each control at its bounds and its centre: includes the box's vertices, its centre and the
    # edge midpoints (an equilibrium often needs u_j = 0 on a box such as [0, 1] x [-1, 1])
    levels = [(a, 0.5 * (a + b), b) for a, b in zip(lo.tolist(), hi.tolist())]
    return torch.tensor(list(itertools.product(*levels)), dtype=torch.float64)


def _equilibrium_controls(system, x: Tensor):
    """Per node, the box control closest (least squares, then clipped) to holding ẋ = 0.

    Catches equilibria whose control is neither a bound nor the centre of the box (the drone's
    hover thrust g/k_T). ``None`` for a system without a control matrix (finite control sets).
    """
    if not hasattr(system, "control_matrix"):
        return None
    G = system.control_matrix(x).to(torch.float64)
    f = system.drift(x).to(torch.float64)
    if not (bool(torch.isfinite(G).all()) and bool(torch.isfinite(f).all())):
        row = int((~torch.isfinite(f).all(-1) | ~torch.isfinite(G).flatten(-2).all(-1))
                  .nonzero()[0, 0])
        raise ValueError(f"the dynamics return non-finite values at the target's minimum, state "
                         f"{x[row].tolist()}: the drift or control matrix is NaN/inf there")
    u = torch.linalg.lstsq(G, -f.unsqueeze(-1)).solution.squeeze(-1)
    return system.clip_control(u)


def pin_mask(system, grid: Grid, g_values: Tensor, target: Target,
             radius: float) -> tuple[Tensor, dict]:
    """Boolean tensor of ``grid.shape`` (on the device of ``g_values``): the nodes to pin.

    Args:
        system: the system (for the one-step check).
        g_values: the target on the grid.
        target: the target as a callable on states ``(batch, n)`` (for off-grid points).
        radius: band radius in cells (0 disables pinning).
    Returns:
        ``(mask, info)`` with counts of band, holdable and pinned nodes.
    """
    if radius <= 0:
        return torch.zeros_like(g_values, dtype=torch.bool), {"band": 0, "pinned": 0,
                                                               "point_minimum": False}
    g64 = g_values.detach().to("cpu", torch.float64)
    gmin = float(g64.min())
    scale = float(g64.max() - gmin) + 1e-300
    at_min = g64 <= gmin + 1e-9 * scale
    nodes = torch.nonzero(at_min)
    span = (nodes.max(0).values - nodes.min(0).values).tolist()
    point_like = all(s <= 1 for s in span)
    idx = torch.nonzero(at_min)
    axes = grid.axes(torch.float64)
    x = torch.stack([axes[k][idx[:, k]] for k in range(grid.ndim)], dim=1)
    U = _test_controls(system)
    vel = torch.stack([system.dynamics(x, u.expand(x.shape[0], U.shape[1])) for u in U])
    u_eq = _equilibrium_controls(system, x)
    if u_eq is not None:
        vel = torch.cat([vel, system.dynamics(x, u_eq).unsqueeze(0)])
    speed = float(vel.abs().amax()) + 1e-300
    tau = 0.5 * min(grid.spacing) / speed
    g1 = torch.stack([target(x + tau * v).to(torch.float64) for v in vel]).amin(0)
    holdable = g1 <= gmin + 1e-9 * scale
    if point_like:  # an equilibrium at the minimum: pin its whole band
        idx = torch.nonzero(dilate(at_min, grid, radius)) if bool(holdable.any()) else idx[:0]
        holdable = torch.ones(idx.shape[0], dtype=torch.bool)
    band_size = int(dilate(at_min, grid, radius).sum()) if point_like else int(at_min.sum())
    mask = torch.zeros(grid.shape, dtype=torch.bool)
    keep = idx[holdable]
    mask[tuple(keep.T)] = True
    info = {"band": band_size, "pinned": int(keep.shape[0]), "point_minimum": point_like}
    return mask.to(g_values.device), info
