"""Pure tensor helpers for stepping a system in time: RK4, periodic wrapping, action maps.

Shared by every task (:mod:`ndclf.systems.task`), the batched TorchRL env and the Gymnasium envs.
Shapes: states ``(..., n)``, controls and actions ``(..., m)``, bounds ``(n,)`` or ``(m,)``.
"""

from __future__ import annotations

from typing import Callable

import torch

from ndclf.systems.box import Box

Tensor = torch.Tensor


def rk4_step(dynamics: Callable[[Tensor, Tensor], Tensor], x: Tensor, u: Tensor,
             dt: float) -> Tensor:
    """One classical Runge–Kutta 4 step of ``ẋ = dynamics(x, u)`` with ``u`` held constant.

    Args:
        dynamics: maps states ``(..., n)`` and controls ``(..., m)`` to ``(..., n)``.
        x: states ``(..., n)``; u: controls ``(..., m)``; dt: step in seconds.
    Returns:
        the states after ``dt``, ``(..., n)`` (periodic axes not wrapped).
    """
    # torch.add(..., alpha=) fuses each scale-and-add into one kernel (eager speed at large N)
    k1 = dynamics(x, u)
    k2 = dynamics(torch.add(x, k1, alpha=0.5 * dt), u)
    k3 = dynamics(torch.add(x, k2, alpha=0.5 * dt), u)
    k4 = dynamics(torch.add(x, k3, alpha=dt), u)
    return torch.add(x, torch.add(k1, k2 + k3, alpha=2.0).add_(k4), alpha=dt / 6.0)


def control_affine_rate(system, x: Tensor, u: Tensor) -> Tensor:
    """ẋ = f(x) + G(x)u of a ``ControlAffineSystem``, ``(..., n)`` from ``(..., n)`` and ``(..., m)``.

    The one evaluation of the dynamics every env step uses (:func:`held_step`).
    """
    G = system.control_matrix(x)
    out = system.drift(x)
    # m <= 3 here: summing the columns one by one beats a batched (n, m) @ (m,) product or a
    # broadcast-and-reduce on CPU by 2-3x at batch 4096.
    for j in range(system.control_dim):
        out = torch.addcmul(out, G[..., j], u[..., j:j + 1])
    return out


def held_step(system, x: Tensor, u: Tensor, dt: float) -> Tensor:
    """The sampled-data step map F_Δ(x, u): one RK4 step of ``dt`` (s) with ``u`` held (zero-order
    hold), periodic axes wrapped into the state box.

    This is the env's own one-step map (:meth:`ndclf.systems.task.ControlTask.integrate` is this
    function), and the map the sampled-data minimum time
    (:func:`ndclf.grid_solver.sampled.solve_sampled_time`) and the lookahead controller
    (:func:`ndclf.control.lookahead.lookahead_control`) step with, so the three agree by
    construction. Works on a subsystem view (``system.subsystem(name)``) as on the full system.

    Args:
        system: a ``ControlAffineSystem``; x: states ``(..., n)``; u: controls ``(..., m)`` in
            physical units (not clipped here: the caller's controls are inside the box).
    Returns:
        the states after ``dt``, ``(..., n)``.
    """
    dynamics = lambda state, v: control_affine_rate(system, state, v)  # noqa: E731
    if system.constant_control_matrix:
        # G u is the same at every RK stage: evaluate it once (G at one state suffices)
        G = system.control_matrix(x.reshape(-1, x.shape[-1])[:1])[0]  # (n, m)
        control_term = torch.einsum("nm,...m->...n", G.to(x.dtype), u)
        dynamics = lambda state, _u: system.drift(state) + control_term  # noqa: E731
    nxt = rk4_step(dynamics, x, u, float(dt))
    if any(system.periodic):
        periodic = torch.tensor(system.periodic, device=x.device)
        nxt = wrap_periodic(nxt, periodic, system.state_lo.to(x.device, x.dtype),
                            system.state_hi.to(x.device, x.dtype))
    return nxt


def action_to_control(action: Tensor, control_lo: Tensor, control_hi: Tensor) -> Tensor:
    """Map actions in ``[-1, 1]^m`` affinely onto the box ``[control_lo, control_hi]``.

    Actions outside ``[-1, 1]`` are clipped first. Shapes: ``(..., m)`` and ``(m,)`` bounds.
    """
    return Box.from_bounds(control_lo, control_hi).from_unit(action.clamp(-1.0, 1.0))


def control_to_action(control: Tensor, control_lo: Tensor, control_hi: Tensor) -> Tensor:
    """Inverse of :func:`action_to_control` (for controllers written in physical units)."""
    return Box.from_bounds(control_lo, control_hi).to_unit(control)


def wrap_periodic(x: Tensor, periodic: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Wrap the components flagged in ``periodic`` (bool ``(n,)``) into ``[lo, hi)``."""
    wrapped = torch.remainder(x - lo, hi - lo) + lo
    # remainder of a tiny negative number can round up to the full period in float32
    wrapped = torch.where(wrapped >= hi, wrapped - (hi - lo), wrapped)
    return torch.where(periodic, wrapped, x)
