"""The greedy controller: u = argmin over the control box of ∇W·(f + Gu) (bang-bang on Gᵀ∇W)."""

from __future__ import annotations

import torch

from ndclf.control.decrease import value_and_grad

Tensor = torch.Tensor


def greedy_control(W, system, x: Tensor) -> Tensor:
    """Controls ``(B, m)`` minimizing Ẇ = ∇W·(f + Gu) over the box, for states ``x`` ``(B, n)``.

    Each control sits at the bound opposite to the sign of (Gᵀ∇W)ⱼ, at the box centre where that
    component is exactly zero (no information). ``W``: anything with ``value_and_grad``.
    """
    _, g = value_and_grad(W, system, x)
    return system.optimal_control(x, g)
