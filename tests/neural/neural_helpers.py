"""Closed-form systems and grids shared by the neural tests."""

import math

import torch

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.systems import ControlAffineSystem

torch.set_num_threads(1)


def integrator(bound: float = 1.0, box: float = 3.0, dims: int = 1, shared: bool = False):
    """ẋ = u (dims copies; ``shared``: one control drives every state), |u| <= bound."""
    m = 1 if shared else dims

    def G(x):
        out = torch.zeros(*x.shape, m, dtype=x.dtype)
        for i in range(dims):
            out[..., i, 0 if shared else i] = 1.0
        return out

    return ControlAffineSystem(dims, m, lambda x: torch.zeros_like(x), G, [-bound] * m,
                               [bound] * m, name="integrator", state_lo=[-box] * dims,
                               state_hi=[box] * dims)


def closed_form(x: torch.Tensor, a: float, gamma: float) -> torch.Tensor:
    """The CLVF of ẋ = u, |u| <= a, g = |x| (facts §2)."""
    r = x.abs()
    return torch.where(r <= a / gamma, r, (a / gamma) * torch.exp(gamma * r / a - 1))


def closed_form_grid(a: float = 1.0, gamma: float = 1.0, box: float = 3.0, n: int = 301) -> ValueGrid:
    grid = Grid([-box], [box], [n])
    return ValueGrid(closed_form(grid.axis(0), a, gamma), grid, gamma=gamma, system_name="integrator")



PI = math.pi
