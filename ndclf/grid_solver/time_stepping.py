"""Total-variation-diminishing (strong-stability-preserving) Runge-Kutta steps of order 1-3.

``rhs(V)`` is the time derivative ∂V/∂τ of the backward march (τ = time to go, in s). The stages
are those of Shu and Osher: forward Euler (1), Heun (2), SSP-RK3 (3), in two forms of the same
step: :func:`tvd_rk_step` returns the new values (the reach-time march), :func:`tvd_rk_increment`
the increment R with V_new = V + dt·R (the CLVF march, which reports R as the update rate, finer
than (V_new − V)/dt in float32, and holds one stage value and R, never every stage). The two
forms round differently; each march keeps the one its grids were solved with.
"""

from __future__ import annotations

from typing import Callable

import torch

Tensor = torch.Tensor


#: the increment form's stage weights: after stage k (k >= 2) the increment is
#: R = w_k·(R + k_k), the stage values being V + dt·R (Heun: 1/2; SSP-RK3: 1/4, then 2/3)
INCREMENT_WEIGHTS = {1: (), 2: (0.5,), 3: (0.25, 2.0 / 3.0)}


def tvd_rk_increment(rhs: Callable[[Tensor], Tensor], V: Tensor, dt, order: int) -> Tensor:
    """The increment R of one step of size ``dt`` (s; a float or a tensor broadcastable to V,
    local time steps), V_new = V + dt·R, with the stages of :func:`tvd_rk_step`.

    ``rhs``'s output is updated in place (it must return a fresh tensor each call); ``V`` is not
    changed. Each stage value is computed as dt·R + V (the same rounding as V + dt·R)."""
    if order not in INCREMENT_WEIGHTS:
        raise ValueError(f"rk_order must be 1, 2 or 3, got {order!r}")
    R = rhs(V)
    for weight in INCREMENT_WEIGHTS[order]:
        k = rhs(torch.mul(R, dt).add_(V))
        R = R.add_(k).mul_(weight)
        del k
    return R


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
