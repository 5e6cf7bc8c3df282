"""Check a solved value grid as a control Lyapunov function.

At each checked node x the CLF decrease condition min_u ∇V(x)·f(x, u) + γV(x) <= tol is tested,
with ∇V the node gradient of :func:`ndclf.grid_solver.gradient.node_gradient` (the gradient that
:meth:`ValueGrid.grad` interpolates) and the exact minimum over the controls (no dissipation).

``vg`` is any solved grid (:class:`SolvedGrid`: ``values`` of ``grid.shape``, ``grid``, ``gamma``
and ``diverged_mask()``), as :class:`~ndclf.grid_solver.value_grid.ValueGrid` is; this module does
not import ValueGrid, which calls it (:meth:`ValueGrid.clf_check`).

Checked nodes: at least ``margin`` nodes away from every non-periodic boundary (the ghost cells
corrupt derivatives there), below the divergence threshold, and with no frozen (diverged) node in
their 3ⁿ neighbourhood (a frozen node holds the clamped threshold, not the true +∞, so the
differences next to it are meaningless).
"""

from __future__ import annotations

import itertools
from typing import Protocol

import torch

from ndclf.grid_solver.gradient import node_gradient
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.hamiltonian import grid_dynamics


class SolvedGrid(Protocol):
    """What the check reads of a solved value grid (a :class:`~ndclf.grid_solver.ValueGrid`)."""

    values: torch.Tensor  #: V on every node, ``grid.shape``
    grid: Grid
    gamma: float  #: the CLVF decay rate γ, 1/s

    def diverged_mask(self) -> torch.Tensor:
        """Boolean ``grid.shape``: nodes at or above the divergence threshold (frozen)."""


def checked_nodes(vg: SolvedGrid, margin: int = 2) -> torch.Tensor:
    """Boolean mask of ``grid.shape``: the nodes the CLF check looks at (see module docstring)."""
    grid = vg.grid
    frozen = vg.diverged_mask()
    near_frozen = frozen.clone()
    for offset in itertools.product((-1, 0, 1), repeat=grid.ndim):
        if any(offset):
            near_frozen |= torch.roll(frozen, shifts=offset, dims=tuple(range(grid.ndim)))
    mask = ~near_frozen
    for i, per in enumerate(grid.periodic):
        if not per and margin > 0:
            index = [slice(None)] * grid.ndim
            index[i] = slice(0, margin)
            mask[tuple(index)] = False
            index[i] = slice(grid.shape[i] - margin, None)
            mask[tuple(index)] = False
    return mask


def decrease_rate(vg: SolvedGrid, system) -> torch.Tensor:
    """min_u ∇V·f + γV on every node (units of V per second), tensor of ``grid.shape``."""
    dyn = grid_dynamics(system, vg.grid, dissipation="local", dtype=vg.values.dtype,
                        device=vg.values.device)
    p = list(node_gradient(vg.values, vg.grid).unbind(0))
    return dyn.hamiltonian(p) + vg.gamma * vg.values


def clf_check_fraction(vg: SolvedGrid, system, tol: float = 1e-3, margin: int = 2) -> dict:
    """Fraction of checked nodes where min_u ∇V·f + γV <= ``tol``.

    Returns:
        ``{"fraction", "checked", "passed", "worst"}``: the fraction in [0, 1] (nan if no node was
        checked), the counts, and the largest violation min_u ∇V·f + γV over the checked nodes.
    """
    if not tol >= 0:
        raise ValueError(f"tol must be >= 0, got {tol!r}")
    rate = decrease_rate(vg, system)
    mask = checked_nodes(vg, margin)
    checked = int(mask.sum())
    if checked == 0:
        return {"fraction": float("nan"), "checked": 0, "passed": 0, "worst": float("nan")}
    passed = int(((rate <= tol) & mask).sum())
    return {"fraction": passed / checked, "checked": checked, "passed": passed,
            "worst": float(rate[mask].max())}
