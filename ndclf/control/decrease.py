"""The decrease condition of W as one affine constraint on the control, with the input checks.

For ẋ = f(x) + G(x)u and a differentiable W, the rate condition Ẇ ≤ −γW reads

    a(x) + b(x)·u ≤ 0,   a = ∇W·f + γW  (units of W per second),   b = Gᵀ∇W  ((B, m)).

Every controller of this package starts from ``(a, b)``; the checks here turn a W of the wrong
system (gradient width ≠ n) or an object without gradients into errors that say so.
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor


def _state_dim_of(W):
    for attr in ("state_dim", "ndim"):
        value = getattr(W, attr, None)
        if isinstance(value, int):
            return value
    return None


def check_inputs(W, system, x: Tensor) -> None:
    """Raise TypeError/ValueError unless ``W`` has ``value_and_grad``, ``system`` is control-affine
    and ``x`` is a ``(B, n)`` tensor of that system's states."""
    if not hasattr(system, "control_matrix") or not hasattr(system, "drift"):
        raise TypeError(f"system must be a ControlAffineSystem (f(x) + G(x)u with a control box), "
                        f"got {type(system).__name__}")
    if not callable(getattr(W, "value_and_grad", None)):
        raise TypeError(f"W must provide value_and_grad(x) -> ((B,), (B, n)) (a DCLF, GridDCLF or "
                        f"ValueGrid); got {type(W).__name__}, which has no gradients")
    if not isinstance(x, torch.Tensor) or x.ndim != 2 or x.shape[1] != system.state_dim:
        shape = tuple(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise ValueError(f"states x must have shape (B, {system.state_dim}) for system "
                         f"{system.name!r}, got {shape}")
    n = _state_dim_of(W)
    if n is not None and n != system.state_dim:
        raise ValueError(f"W is a function of {n} states but system {system.name!r} has "
                         f"{system.state_dim}: W belongs to another system (or to a subsystem)")


def value_and_grad(W, system, x: Tensor) -> tuple[Tensor, Tensor]:
    """``W.value_and_grad(x)`` after :func:`check_inputs`, with the returned shapes checked and
    cast to the dtype of ``x``."""
    check_inputs(W, system, x)
    w, g = W.value_and_grad(x)
    B, n = x.shape
    if tuple(w.shape) != (B,) or tuple(g.shape) != (B, n):
        raise ValueError(f"W.value_and_grad returned shapes {tuple(w.shape)}, {tuple(g.shape)}; "
                         f"expected ({B},) and ({B}, {n}) for system {system.name!r}")
    return w.to(x.dtype), g.to(x.dtype)


def decrease_constraint(W, system, x: Tensor, gamma: float) -> tuple[Tensor, Tensor, Tensor]:
    """``(w, a, b)``: W(x) ``(B,)``, a = ∇W·f + γW ``(B,)`` and b = Gᵀ∇W ``(B, m)`` (module doc).

    Args:
        W: any object with ``value_and_grad`` on full states. system: the control-affine system.
        x: states ``(B, n)``. gamma: decay rate γ ≥ 0 in 1/s.
    """
    if not isinstance(gamma, (int, float)) or not gamma >= 0:
        raise ValueError(f"gamma must be a number >= 0 (1/s), got {gamma!r}")
    w, g = value_and_grad(W, system, x)
    a = (g * system.drift(x).to(g.dtype)).sum(-1) + gamma * w
    b = (g.unsqueeze(-1) * system.control_matrix(x).to(g.dtype)).sum(-2)
    return w, a, b


def equilibrium_control(system, x: Tensor | None = None) -> Tensor:
    """The box control closest (least squares, then clipped) to holding ẋ = 0 at ``x``
    (default: the goal), shape ``(m,)`` for one state or ``(B, m)``: u_ref for the CLF-QP
    (the drone's hover thrust g/k_T, 0 for the Dubins car)."""
    single = x is None or x.ndim == 1
    xs = (system.goal if x is None else x).to(torch.float64).reshape(-1, system.state_dim)
    G, f = system.control_matrix(xs), system.drift(xs)
    u = torch.linalg.lstsq(G, -f.unsqueeze(-1)).solution.squeeze(-1)
    u = system.clip_control(u)
    return u[0] if single else u
