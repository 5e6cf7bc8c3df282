"""Total-variation-diminishing (strong-stability-preserving) Runge-Kutta steps of order 1-3.

``rhs(V)`` is the time derivative ∂V/∂τ of the backward march (τ = time to go, in s).
"""

from __future__ import annotations

from typing import Callable

import torch

Tensor = torch.Tensor


def tvd_rk_step(rhs: Callable[[Tensor], Tensor], V: Tensor, dt: float, order: int) -> Tensor:
    """One step of size ``dt`` (s): forward Euler (1), Heun (2) or Shu-Osher SSP-RK3 (3)."""
    V1 = V + dt * rhs(V)
    if order == 1:
        return V1
    if order == 2:
        return 0.5 * V + 0.5 * (V1 + dt * rhs(V1))
    if order == 3:
        V2 = 0.75 * V + 0.25 * (V1 + dt * rhs(V1))
        return V / 3.0 + (2.0 / 3.0) * (V2 + dt * rhs(V2))
    raise ValueError(f"rk_order must be 1, 2 or 3, got {order!r}")
