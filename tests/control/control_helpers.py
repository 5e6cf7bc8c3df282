"""Small hand-checkable systems and decomposed functions for the controller tests."""

from __future__ import annotations

import torch

from ndclf.systems import ControlAffineSystem


def integrator(n: int = 1, bound: float = 1.0, lo=None, hi=None) -> ControlAffineSystem:
    """ẋ = u in R^n with the box [−bound, bound]^n (or the given lo, hi)."""
    lo = [-bound] * n if lo is None else lo
    hi = [bound] * n if hi is None else hi
    return ControlAffineSystem(
        state_dim=n, control_dim=n, drift=lambda x: torch.zeros_like(x),
        control_matrix=lambda x: torch.eye(n, dtype=x.dtype).expand(*x.shape[:-1], n, n),
        control_lo=lo, control_hi=hi, name=f"integrator{n}",
        state_lo=[-2.0] * n, state_hi=[2.0] * n)


def linear_system(A, B, lo, hi, name="linear") -> ControlAffineSystem:
    """ẋ = Ax + Bu with a control box."""
    A = torch.as_tensor(A, dtype=torch.float64)
    B = torch.as_tensor(B, dtype=torch.float64)
    n, m = B.shape
    return ControlAffineSystem(
        state_dim=n, control_dim=m, drift=lambda x: x @ A.T.to(x.dtype),
        control_matrix=lambda x: B.to(x.dtype).expand(*x.shape[:-1], n, m),
        control_lo=lo, control_hi=hi, name=name, state_lo=[-1.0] * n, state_hi=[1.0] * n)


class QuadraticW:
    """W from subsystem quadratics Vᵢ(z) = zᵀPᵢz on index groups, combined by sum or max: the
    interface of a DCLF (``groups``, ``state_dim``, ``combine``, ``subsystem_values``,
    ``value_and_grad``, ``with_combine``) with exact values and gradients."""

    def __init__(self, Ps, groups, state_dim, combine="sum"):
        self.Ps = [torch.as_tensor(P, dtype=torch.float64) for P in Ps]
        self.groups = [tuple(g) for g in groups]
        self.state_dim = state_dim
        self.combine = combine

    def subsystem_values(self, x):
        return torch.stack([torch.einsum("bi,ij,bj->b", x[:, list(g)], P.to(x.dtype), x[:, list(g)])
                            for P, g in zip(self.Ps, self.groups)])

    def __call__(self, x):
        v = self.subsystem_values(x)
        return v.sum(0) if self.combine == "sum" else v.amax(0)

    def value_and_grad(self, x):
        v = self.subsystem_values(x)
        grads = []
        for P, g in zip(self.Ps, self.groups):
            gi = torch.zeros_like(x)
            gi[:, list(g)] = 2 * x[:, list(g)] @ P.to(x.dtype)
            grads.append(gi)
        grads = torch.stack(grads)
        if self.combine == "sum":
            return v.sum(0), grads.sum(0)
        top = v.argmax(0)
        return v.amax(0), grads[top, torch.arange(x.shape[0])]

    def with_combine(self, combine):
        return QuadraticW(self.Ps, self.groups, self.state_dim, combine)
