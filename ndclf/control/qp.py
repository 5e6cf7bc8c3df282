"""The CLF-QP controller, solved exactly for a whole batch.

For each state, with a = ∇W·f + γW and b = Gᵀ∇W (:mod:`ndclf.control.decrease`):

    min_{u, δ} ‖u − u_ref‖² + ρ δ²   s.t.   a + b·u ≤ δ,   lo ≤ u ≤ hi.

KKT: u(λ) = clip(u_ref − λb/2, lo, hi), δ = λ/(2ρ), λ ≥ 0 and λ·φ(λ) = 0 with

    φ(λ) = a + b·u(λ) − λ/(2ρ),

which is continuous, piecewise linear and strictly decreasing in λ. If φ(0) ≤ 0 the reference is
admissible (λ = 0, δ = 0); otherwise the root lies in (0, λ_cap] with λ_cap = 2ρ(a + max_u b·u),
φ(λ_cap) ≤ 0. Between the breakpoints where a component of u(λ) reaches its bound φ is linear,
so evaluating φ at the sorted breakpoints and interpolating in the bracketing interval gives
the root exactly (up to rounding): no iteration, O(m²) work per state.
"""

from __future__ import annotations

from typing import Optional

import torch

from ndclf.control.decrease import decrease_constraint

Tensor = torch.Tensor


def _phi(lam: Tensor, a: Tensor, b: Tensor, u_ref: Tensor, lo: Tensor, hi: Tensor,
         rho: float) -> tuple[Tensor, Tensor]:
    """u(λ) ``(B, K, m)`` and φ(λ) ``(B, K)`` at multipliers ``lam`` ``(B, K)``."""
    u = torch.clamp(u_ref.unsqueeze(1) - 0.5 * lam.unsqueeze(-1) * b.unsqueeze(1), lo, hi)
    return u, a.unsqueeze(1) + (u * b.unsqueeze(1)).sum(-1) - lam / (2.0 * rho)


def solve_box_qp(a: Tensor, b: Tensor, u_ref: Tensor, lo: Tensor, hi: Tensor,
                 slack_weight: float) -> tuple[Tensor, Tensor]:
    """Solve the QP of the module docstring for a batch; returns ``(u (B, m), δ (B,))``.

    Args:
        a: ``(B,)``; b: ``(B, m)``; u_ref: ``(B, m)`` or ``(m,)`` (clipped into the box first);
        lo, hi: the box, ``(m,)``; slack_weight: ρ > 0 (finite).
    Computed in float64, returned in the dtype of ``b``.
    """
    rho = float(slack_weight)
    if not (rho > 0 and rho < float("inf")):
        raise ValueError(f"slack_weight must be a finite number > 0, got {slack_weight!r}")
    dtype = b.dtype
    a, b = a.to(torch.float64), b.to(torch.float64)
    lo, hi = lo.to(b), hi.to(b)
    B, m = b.shape
    u_ref = torch.clamp(u_ref.to(b).expand(B, m), lo, hi)
    zero = torch.zeros(B, 1, dtype=b.dtype, device=b.device)
    phi0 = (a + (b * u_ref).sum(-1)).unsqueeze(1)  # φ(0): u(0) = u_ref (already in the box)
    best = torch.clamp_min(a + torch.maximum(b * lo, b * hi).sum(-1), 0.0)
    cap = (2.0 * rho * best).unsqueeze(1)  # (B, 1): φ(cap) <= 0
    safe_b = torch.where(b == 0, torch.ones_like(b), b)
    bound = torch.where(b > 0, lo, hi)
    breaks = torch.where(b == 0, torch.full_like(b, float("inf")), 2.0 * (u_ref - bound) / safe_b)
    knots = torch.cat([zero, torch.minimum(breaks.clamp_min(0.0), cap), cap], 1).sort(1).values
    _, phis = _phi(knots, a, b, u_ref, lo, hi, rho)
    # first knot with φ <= 0 (there is one: the last knot is the cap); bracket [k-1, k]
    k = torch.argmax((phis <= 0).to(torch.int8), dim=1).clamp_min(1).unsqueeze(1)
    l0, l1 = knots.gather(1, k - 1), knots.gather(1, k)
    p0, p1 = phis.gather(1, k - 1), phis.gather(1, k)
    denom = p0 - p1
    t = torch.where(denom > 0, p0 / torch.where(denom > 0, denom, torch.ones_like(denom)),
                    torch.zeros_like(denom)).clamp(0.0, 1.0)
    lam = torch.where(phi0 > 0, l0 + t * (l1 - l0), zero)
    u = torch.clamp(u_ref - 0.5 * lam * b, lo, hi)
    delta = torch.clamp_min(a + (b * u).sum(-1), 0.0)
    return u.to(dtype), delta.to(dtype)


def clf_qp_control(W, system, x: Tensor, *, gamma: float, u_ref: Optional[Tensor] = None,
                   slack_weight: float = 1e6) -> Tensor:
    """Controls ``(B, m)`` of the CLF-QP (module docstring) for states ``x`` ``(B, n)``.

    Args:
        W: anything with ``value_and_grad(x) -> ((B,), (B, n))`` on full states of ``system``.
        system: the control-affine system (its control box bounds u).
        gamma: required decay rate γ ≥ 0 in 1/s (Ẇ ≤ −γW + δ).
        u_ref: reference control ``(m,)`` or ``(B, m)`` (default 0 clipped into the box; the
            hover control is :func:`ndclf.control.equilibrium_control`).
        slack_weight: ρ, the weight of δ² (units: (control unit / W-rate unit)²); large values
            make the rate condition nearly hard: where it is infeasible the solution tends to the
            greedy control.
    Returns:
        controls inside the box, dtype of ``x``.
    """
    _, a, b = decrease_constraint(W, system, x, gamma)
    lo = system.control_lo.to(x.device, torch.float64)
    hi = system.control_hi.to(x.device, torch.float64)
    if u_ref is None:
        u_ref = torch.zeros(system.control_dim, dtype=torch.float64, device=x.device)
    u_ref = torch.as_tensor(u_ref, dtype=torch.float64, device=x.device)
    if u_ref.shape not in ((system.control_dim,), (x.shape[0], system.control_dim)):
        raise ValueError(f"u_ref must have shape ({system.control_dim},) or "
                         f"({x.shape[0]}, {system.control_dim}), got {tuple(u_ref.shape)}")
    u, _ = solve_box_qp(a, b, u_ref, lo, hi, slack_weight)
    return u.to(x.dtype)
