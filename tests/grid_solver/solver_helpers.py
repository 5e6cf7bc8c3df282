"""Closed-form test systems of the grid-solver tests (facts.md §2)."""

import torch

from ndclf.bench.grid import double_integrators  # noqa: F401 (the one model of the product case)


def integrator(a: float = 1.0, dim: int = 1, periodic=None):
    """ẋ_i = u_i, |u_i| <= a_i: the closed-form test system of facts.md §2."""
    from ndclf.systems import ControlAffineSystem
    a_list = [a] * dim if isinstance(a, (int, float)) else list(a)
    return ControlAffineSystem(
        state_dim=dim, control_dim=dim, drift=lambda x: torch.zeros_like(x),
        control_matrix=lambda x: torch.diag_embed(torch.ones_like(x)),
        control_lo=[-v for v in a_list], control_hi=a_list, name=f"integrator{dim}d",
        periodic=periodic)


def closed_form(x: torch.Tensor, a: float, gamma: float) -> torch.Tensor:
    """V(x) = |x| for |x| <= a/γ, (a/γ) exp(γ|x|/a − 1) beyond (facts.md §2)."""
    r = x.abs()
    return torch.where(r <= a / gamma, r, (a / gamma) * torch.exp(gamma * r / a - 1.0))


#: the box of each double integrator of the product tests, (x, v) in [-3, 3] x [-2.5, 2.5]
DI_LO, DI_HI = [-3.0, -2.5], [3.0, 2.5]


def pair_max(x: torch.Tensor) -> torch.Tensor:
    """The product target max(‖(x₁, v₁)‖, ‖(x₂, v₂)‖) on states ``(batch, 4)``."""
    return torch.maximum(x[:, :2].norm(dim=-1), x[:, 2:].norm(dim=-1))
