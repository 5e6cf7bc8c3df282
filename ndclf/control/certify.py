"""Admissible control sets of the subsystems and the certified sublevel set of their combination.

For subsystem i with value Vᵢ (a function of its states, embedded into the full state) the
controls that decrease it at rate γ at the full state x form the polytope (Gong, Jeong & Herbert,
arXiv 2404.01829, "admissible control sets")

    Uᵢ(x) = {u ∈ box : aᵢ + bᵢ·u ≤ 0},   aᵢ = ∇Vᵢ·f(x) + γVᵢ − tolᵢ,   bᵢ = G(x)ᵀ∇Vᵢ,

with the *full* dynamics (shared states and controls included). Where ∩ᵢ Uᵢ(x) ≠ ∅, one control
decreases every Vᵢ at rate γ, so W = ΣVᵢ does too; W = maxᵢVᵢ needs the intersection only over
the subsystems attaining the maximum (ties within ``tie_tol``).

Emptiness is measured by the gap  ρ*(x) = min_{u ∈ box} maxᵢ (aᵢ + bᵢ·u)  (≤ 0 iff non-empty),
computed exactly through its LP dual  max_{λ ∈ simplex} λ·a + Σⱼ min(loⱼcⱼ, hiⱼcⱼ), c = bᵀλ: a
concave piecewise-linear function of λ whose maximum is at a vertex of the arrangement of the
hyperplanes {λᵢ = 0} and {cⱼ = 0} inside the simplex; all C(S+m, S−1) candidate vertices are
solved for at once (small S and m: 2-3 subsystems, 1-3 controls). Any λ in the simplex gives a
lower bound, so rounding can only under-estimate the gap at a degenerate vertex.

The certified level is c = min W over the states where the (relevant) intersection is empty and
which are not exempt; {W < c} is then certified on the states examined. For a system that cannot
stop at the goal (the Dubins car) the states inside its smallest control-invariant set are exempt
(``exempt``), as they are in the CLVF itself.
"""

from __future__ import annotations

import itertools
import math
from typing import Callable, Optional, Sequence

import torch

Tensor = torch.Tensor
BIG = 1e30


def subsystem_values_and_grads(W, x: Tensor) -> tuple[Tensor, list[Tensor]]:
    """Each subsystem's value ``(S, B)`` and gradient w.r.t. its own states (list of ``(B, kᵢ)``),
    in the dtype of ``x``: interpolated for a GridDCLF (its ``grids``), by autograd through
    ``W.subsystem_values`` otherwise (a DCLF)."""
    if not hasattr(W, "groups"):
        raise TypeError(f"W must be a decomposed function (DCLF or GridDCLF with .groups), got "
                        f"{type(W).__name__}")
    if hasattr(W, "grids"):
        pairs = [vg.value_and_grad(x[:, list(g)]) for vg, g in zip(W.grids, W.groups)]
        return torch.stack([v.to(x.dtype) for v, _ in pairs]), [g.to(x.dtype) for _, g in pairs]
    xr = x.detach().clone().requires_grad_(True)
    with torch.enable_grad():
        values = W.subsystem_values(xr)
        grads = [torch.autograd.grad(values[s].sum(), xr, retain_graph=True)[0][:, list(g)]
                 for s, g in enumerate(W.groups)]
    return values.detach().to(x.dtype), [g.to(x.dtype) for g in grads]


def subsystem_constraints(W, system, x: Tensor, gamma: float,
                          tol: float | Sequence[float] = 0.0) -> tuple[Tensor, Tensor, Tensor]:
    """``(V (S, B), a (S, B), b (S, B, m))`` of the admissible sets Uᵢ(x) (module docstring).

    Args:
        W: a DCLF or GridDCLF (its ``groups`` name each subsystem's full-state indices).
        system: the full control-affine system. x: full states ``(B, n)``.
        gamma: decay rate in 1/s. tol: per-subsystem tolerance on the rate (W units per second),
            a number or one per subsystem.
    Computed in float64.
    """
    n = getattr(W, "state_dim", None)
    if n != system.state_dim:
        raise ValueError(f"W is a function of {n} states but system {system.name!r} has "
                         f"{system.state_dim}: W belongs to another system")
    values, grads = subsystem_values_and_grads(W, x)
    x64 = x.to(torch.float64)
    f, G = system.drift(x64), system.control_matrix(x64)
    S = len(W.groups)
    tols = torch.as_tensor(tol, dtype=torch.float64).expand(S)
    a, b = [], []
    for s, group in enumerate(W.groups):
        gi = grads[s].to(torch.float64)
        idx = list(group)
        a.append((gi * f[:, idx]).sum(-1) + gamma * values[s].to(torch.float64) - tols[s])
        b.append((gi.unsqueeze(-1) * G[:, idx, :]).sum(-2))
    return values.to(torch.float64), torch.stack(a), torch.stack(b)


def admissible_gap(a: Tensor, b: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """min over the box of maxᵢ (aᵢ + bᵢ·u), ``(B,)``, for ``a`` ``(S, B)``, ``b`` ``(S, B, m)``
    and the box ``lo``, ``hi`` ``(m,)`` (the LP dual of the module docstring)."""
    S, B, m = b.shape
    a, b = a.to(torch.float64), b.to(torch.float64)
    lo, hi = lo.to(b), hi.to(b)
    if S == 1:
        return a[0] + torch.minimum(b[0] * lo, b[0] * hi).sum(-1)
    # hyperplanes in λ ∈ R^S, rows (B, S): λ_i = 0 for i < S, c_j = Σ_i λ_i b_ij = 0 after
    eye = torch.eye(S, dtype=b.dtype, device=b.device).unsqueeze(1).expand(S, B, S)
    planes = torch.cat([eye, b.permute(2, 1, 0)], 0)  # (S + m, B, S)
    subsets = torch.tensor(list(itertools.combinations(range(S + m), S - 1)), device=b.device)
    K = subsets.shape[0]
    ones = torch.ones(K, B, 1, S, dtype=b.dtype, device=b.device)
    M = torch.cat([ones, planes[subsets].permute(0, 2, 1, 3)], 2)  # (K, B, S, S)
    rhs = torch.zeros(K, B, S, 1, dtype=b.dtype, device=b.device)
    rhs[..., 0, 0] = 1.0
    lam, info = torch.linalg.solve_ex(M, rhs)
    lam = lam[..., 0]  # (K, B, S)
    ok = (info == 0) & torch.isfinite(lam).all(-1) & (lam >= -1e-9).all(-1)
    lam = torch.where(ok.unsqueeze(-1), lam.clamp_min(0.0), torch.full_like(lam, 1.0 / S))
    lam = lam / lam.sum(-1, keepdim=True)
    c = torch.einsum("kbs,sbm->kbm", lam, b)
    dual = (lam * a.T.unsqueeze(0)).sum(-1) + torch.minimum(c * lo, c * hi).sum(-1)
    return dual.amax(0)


def combination_gap(values: Tensor, a: Tensor, b: Tensor, lo: Tensor, hi: Tensor, combine: str,
                    tie_tol: float = 1e-3) -> Tensor:
    """The gap of :func:`admissible_gap` over the subsystems that matter for ``combine``: all of
    them for ``"sum"``; for ``"max"`` those with Vᵢ ≥ maxⱼVⱼ − ``tie_tol`` (W units)."""
    if combine == "sum":
        return admissible_gap(a, b, lo, hi)
    if combine != "max":
        raise ValueError(f"combine must be 'sum' or 'max', got {combine!r}")
    tied = values >= values.amax(0, keepdim=True) - tie_tol
    a = torch.where(tied, a, torch.full_like(a, -BIG))
    b = torch.where(tied.unsqueeze(-1), b, torch.zeros_like(b))
    return admissible_gap(a, b, lo, hi)


def certified_level(W, system, states: Tensor, *, gamma: float,
                    tol: float | Sequence[float] = 0.0,
                    exempt: Optional[Callable[[Tensor], Tensor]] = None,
                    tie_tol: float = 1e-3) -> dict:
    """The largest level c such that ∩ᵢUᵢ ≠ ∅ on every examined state with W < c.

    Args:
        W: a DCLF or GridDCLF; its ``combine`` ("sum" or "max") decides which intersections count.
        system: the full system. states: the states examined ``(N, n)`` (sampled or grid nodes).
        gamma: decay rate in 1/s. tol: rate tolerance per subsystem (W units per second).
        exempt: optional map from states ``(N, n)`` to a bool mask of states not required to
            decrease (inside the smallest control-invariant set of a system that cannot stop).
        tie_tol: for "max", subsystems within this of the maximum count as tied (W units).
    Returns:
        dict with ``level`` (c; ``inf`` when no examined state fails), ``covered_fraction``
        (fraction of the examined states with W < c), ``empty_fraction`` (states where the
        relevant intersection is empty, exempt ones excluded), ``exempt_fraction``, ``count``,
        ``combine``, ``gamma``.
    """
    values, a, b = subsystem_constraints(W, system, states, gamma, tol)
    lo, hi = system.control_lo, system.control_hi
    gap = combination_gap(values, a, b, lo, hi, W.combine, tie_tol)
    w = values.sum(0) if W.combine == "sum" else values.amax(0)
    bad = gap > 0
    ex = torch.zeros_like(bad)
    if exempt is not None:
        ex = exempt(states).reshape(-1).to(torch.bool)
        bad = bad & ~ex
    level = float(w[bad].min()) if bool(bad.any()) else math.inf
    return {"combine": W.combine, "level": level,
            "covered_fraction": float((w < level).double().mean()),
            "empty_fraction": float(bad.double().mean()),
            "exempt_fraction": float(ex.double().mean()),
            "count": int(states.shape[0]), "gamma": float(gamma), "tie_tol": float(tie_tol)}


class CertifiedW:
    """W restricted to its certified set: W_c(x) = min(W(x), c).

    Inside {W < c} it is W (value and gradient); outside it is the constant c, with zero gradient:
    a shaping term built from it is 0 for transitions that stay outside, and a controller built
    from it has no decrease information there (the greedy control is the box centre). A
    transition leaving the set is rewarded/penalized only by the part below c.
    """

    def __init__(self, W, level: float):
        if not callable(getattr(W, "value_and_grad", None)):
            raise TypeError(f"W must provide value_and_grad, got {type(W).__name__}")
        if not isinstance(level, (int, float)) or math.isnan(level) or level <= 0:
            raise ValueError(
                f"level must be a number > 0 (use inf to keep all of W), got {level!r}")
        self.W = W
        self.level = float(level)
        self.state_dim = getattr(W, "state_dim", None)
        self.combine = getattr(W, "combine", None)

    def __call__(self, x: Tensor) -> Tensor:
        """W_c(x) ``(B,)``."""
        return torch.clamp(self.W(x), max=self.level)

    def value_and_grad(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(W_c(x), ∇W_c(x))``, shapes ``(B,)`` and ``(B, n)``."""
        w, g = self.W.value_and_grad(x)
        inside = w < self.level
        return torch.clamp(w, max=self.level), g * inside.unsqueeze(-1).to(g.dtype)
