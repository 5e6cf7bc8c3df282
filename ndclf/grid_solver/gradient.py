"""Node gradients of values on a grid (the gradient :class:`ValueGrid` interpolates and the CLF
check tests), in units of V per state unit. A module of its own so that ``clf_check.py`` and
``value_grid.py`` both use it without importing each other in a cycle."""

from __future__ import annotations

import torch

from ndclf.grid_solver.grid import Grid

Tensor = torch.Tensor


def node_gradient(values: Tensor, grid: Grid) -> Tensor:
    """Gradient of node values, ``grid.shape -> (ndim, *grid.shape)``, in units of V per state unit.

    Central differences inside; one-sided second-order differences at non-periodic ends; periodic
    axes wrap.
    """
    out = []
    for i, (h, per) in enumerate(zip(grid.spacing, grid.periodic)):
        if per:
            d = (torch.roll(values, -1, dims=i) - torch.roll(values, 1, dims=i)) / (2 * h)
        else:
            (d,) = torch.gradient(values, spacing=h, dim=i, edge_order=2)
        out.append(d)
    return torch.stack(out)
