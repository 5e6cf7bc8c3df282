"""Target functions g of the CLVF (the cost whose discounted running maximum V bounds).

The default target is the weighted Euclidean distance to the goal,
g(x) = ‖diag(w)(x − goal)‖₂, with w = 1 on non-periodic axes and w = 0 on periodic axes (an angle
is left free, as for the Dubins car whose goal is a position); differences on a periodic axis with
w > 0 are wrapped to the shortest angle. Any callable ``g: (..., n) -> (...)`` may be given instead.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import torch

from ndclf.grid_solver.grid import Grid

Tensor = torch.Tensor
Target = Callable[[Tensor], Tensor]


def default_weights(grid: Grid, weights: Optional[Sequence[float]] = None) -> list[float]:
    """The per-axis weights w of the default target (validated against the grid's dimension)."""
    if weights is None:
        return [0.0 if p else 1.0 for p in grid.periodic]
    w = [float(v) for v in weights]
    if len(w) != grid.ndim:
        raise ValueError(f"target_weights has {len(w)} entries but the grid has {grid.ndim} "
                         f"dimensions")
    if any(not math.isfinite(v) or v < 0 for v in w) or not any(v > 0 for v in w):
        raise ValueError(f"target_weights must be finite, >= 0 and not all 0, got {w}")
    return w


def weighted_norm(grid: Grid, goal: Sequence[float], weights: Sequence[float]) -> Target:
    """g(x) = ‖diag(w)(x − goal)‖₂ as a callable on states ``(..., n)`` (periodic axes wrapped)."""
    goal = [float(v) for v in goal]
    w = [float(v) for v in weights]

    def g(x: Tensor) -> Tensor:
        total = torch.zeros(x.shape[:-1], dtype=x.dtype, device=x.device)
        for i in range(grid.ndim):
            if w[i] == 0:
                continue
            d = x[..., i] - goal[i]
            if grid.periodic[i]:
                period = grid.hi[i] - grid.lo[i]
                d = torch.remainder(d + 0.5 * period, period) - 0.5 * period
            total = total + (w[i] * d) ** 2
        return total.sqrt()

    return g


def weighted_norm_on_grid(grid: Grid, goal: Sequence[float], weights: Sequence[float],
                          dtype=torch.float64, device=None) -> Tensor:
    """The default target on every node, ``grid.shape``, built per axis (no state array)."""
    total = torch.zeros(grid.shape, dtype=dtype, device=device)
    for i in range(grid.ndim):
        if weights[i] == 0:
            continue
        d = grid.axis_view(i, dtype, device) - float(goal[i])
        if grid.periodic[i]:
            period = grid.hi[i] - grid.lo[i]
            d = torch.remainder(d + 0.5 * period, period) - 0.5 * period
        total = total + (float(weights[i]) * d) ** 2
    return total.sqrt()


def target_on_grid(target: Target, grid: Grid, dtype=torch.float64, device=None,
                   chunk: int = 1 << 20) -> Tensor:
    """A callable target evaluated on every node, ``grid.shape``; states built slice by slice.

    Raises ValueError if ``target`` does not return one finite value per state.
    """
    axes = grid.axes(torch.float64)
    out = torch.empty(grid.shape, dtype=torch.float64)
    flat = out.reshape(-1)
    total = grid.num_points
    strides = [math.prod(grid.shape[i + 1:]) for i in range(grid.ndim)]
    for start in range(0, total, chunk):
        idx = torch.arange(start, min(start + chunk, total))
        cols = [axes[i][(idx // strides[i]) % grid.shape[i]] for i in range(grid.ndim)]
        x = torch.stack(cols, dim=-1)
        val = target(x)
        if not isinstance(val, torch.Tensor) or tuple(val.shape) != (x.shape[0],):
            shape = tuple(val.shape) if isinstance(val, torch.Tensor) else type(val).__name__
            raise ValueError(
                f"target must map states (batch, {grid.ndim}) to (batch,), got {shape}")
        flat[start:start + x.shape[0]] = val.to(torch.float64)
    if not bool(torch.isfinite(out).all()):
        raise ValueError("target returned non-finite values on the grid")
    check_nonnegative(out, grid)
    return out.to(dtype=dtype, device=device)


def check_nonnegative(values: Tensor, grid: Grid) -> None:
    """Raise ValueError naming the state where the target ``values`` (``grid.shape``) are < 0.

    A CLVF target is a distance-like cost with its minimum 0 at the goal; a negative target gives
    V < 0 (V(goal) = min g), which is no Lyapunov function.
    """
    low = float(values.min())
    if low < 0:
        node = torch.nonzero(values == values.min())[0].tolist()
        state = ", ".join(f"{float(grid.axis(k)[i]):.4g}" for k, i in enumerate(node))
        raise ValueError(f"target must be >= 0 on the whole grid (a distance-like cost, 0 at the "
                         f"goal); its minimum is {low:.4g} at state ({state}): shift it, e.g. "
                         f"max(g - m, 0)")
