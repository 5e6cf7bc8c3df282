"""Warm starts of the CLVF march: coarser grids of the same box and multilinear prolongation.

A coarse grid has the final grid's box, periodic axes and about half its cells along every axis.
Where the goal is a node of the finer grid, the coarse cell count is picked so that the goal stays
a node (the target's minimum, and so the pinned band, stay at the goal): an axis whose goal lies at
the fraction f of the box keeps f·cells an integer (f = 1/2 on a symmetric box: an even number of
cells). Values move from a coarse grid to a finer one by multilinear interpolation of the coarse
node values at the fine nodes (tensor-product linear interpolation, one axis at a time; a
periodic axis wraps, a non-periodic one clamps to the box, which the coarse grid spans exactly).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import torch

from ndclf.grid_solver.grid import Grid

Tensor = torch.Tensor

#: fewest nodes per axis a coarse grid may have (WENO5 reads 3 cells either side)
MIN_COARSE_NODES = 7


def _cells(grid: Grid, i: int) -> int:
    return grid.shape[i] if grid.periodic[i] else grid.shape[i] - 1


def _goal_fraction(grid: Grid, i: int, goal: float) -> Optional[float]:
    """Where the goal lies on axis i as a fraction of the box, if it is a node; else None."""
    c = _cells(grid, i)
    s = (goal - grid.lo[i]) / grid.spacing[i]
    if grid.periodic[i]:
        s = s % c
    k = round(s)
    if abs(s - k) > 1e-6 or not 0 <= k <= c:
        return None
    return k / c


def coarse_cells(cells: int, fraction: Optional[float], minimum: int) -> int:
    """About half of ``cells`` (>= ``minimum``), keeping ``fraction · cells`` an integer if given.

    Among the counts c' in [minimum, cells) for which ``fraction·c'`` is an integer, the one
    closest to cells/2 in ratio; ``cells`` itself if there is none.
    """
    target = cells / 2
    best = None
    for c in range(minimum, cells):
        if fraction is not None and abs(fraction * c - round(fraction * c)) > 1e-6:
            continue
        if best is None or abs(math.log(c / target)) < abs(math.log(best / target)):
            best = c
    return cells if best is None else best


def coarse_grids(grid: Grid, levels: int, goal: Sequence[float]) -> list[Grid]:
    """Up to ``levels`` ever coarser grids of ``grid``'s box, coarsest first (see module docstring).

    An axis whose cells cannot be halved usefully (fewer than :data:`MIN_COARSE_NODES` nodes
    after halving, or no goal-keeping count) keeps its count; the sequence stops at a level that
    would not reduce the number of nodes by at least a quarter.
    """
    out = []
    current = grid
    for _ in range(levels):
        shape = []
        for i in range(current.ndim):
            c = _cells(current, i)
            minimum = MIN_COARSE_NODES if current.periodic[i] else MIN_COARSE_NODES - 1
            f = _goal_fraction(current, i, float(goal[i]))
            cc = coarse_cells(c, f, minimum) if c // 2 >= minimum else c
            shape.append(cc if current.periodic[i] else cc + 1)
        if math.prod(shape) > 0.75 * current.num_points:
            break
        current = Grid(current.lo, current.hi, shape, current.periodic)
        out.append(current)
    return out[::-1]


def _axis_weights(coarse: Grid, fine: Grid, i: int, dtype, device):
    """Lower and upper coarse node index and the weight t of the upper one, per fine node."""
    i0, i1, t = coarse.bracket(i, fine.axis(i, torch.float64))
    return i0.to(device), i1.to(device), t.to(device=device, dtype=dtype)


def prolong(values: Tensor, coarse: Grid, fine: Grid) -> Tensor:
    """Multilinear interpolation of coarse node ``values`` (``coarse.shape``) at ``fine``'s nodes.

    Both grids must have the same box and periodic axes. Returns a tensor of ``fine.shape`` with
    the dtype and device of ``values``; exact for functions that are multilinear on each cell.
    """
    if tuple(values.shape) != coarse.shape:
        raise ValueError(f"values must have the coarse grid's shape {coarse.shape}, got "
                         f"{tuple(values.shape)}")
    if (coarse.ndim != fine.ndim or coarse.periodic != fine.periodic
            or any(abs(a - b) > 1e-12 * (1 + abs(a)) for a, b in zip(coarse.lo + coarse.hi,
                                                                       fine.lo + fine.hi))):
        raise ValueError("prolong: the coarse and fine grids must share the box and periodic axes")
    out = values
    for i in range(fine.ndim):
        if coarse.shape[i] == fine.shape[i]:
            continue
        i0, i1, t = _axis_weights(coarse, fine, i, values.dtype, values.device)
        view = [1] * fine.ndim
        view[i] = fine.shape[i]
        t = t.reshape(view)
        lower = out.index_select(i, i0)
        out = torch.lerp(lower, out.index_select(i, i1), t)
    return out.contiguous()
