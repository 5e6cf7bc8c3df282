"""Dubins car at constant speed (paper §V.A).

State (x₁, x₂, θ): position in metres and heading in radians; control u = θ̇ in rad/s.

    ẋ₁ = v cos θ,   ẋ₂ = v sin θ,   θ̇ = u,   v = 1 m/s,   u ∈ [−π/4, π/4].

Positions are restricted to [−5, 5] m; θ is periodic on [−π, π). Goal: the origin of the plane
(θ free: the car cannot stop, so the subsystem CLVFs stabilize to their smallest control-invariant
sets). Decomposition: (x₁, θ) and (x₂, θ), sharing θ and the control u.
"""

from __future__ import annotations

import math

import torch

from ndclf.systems.base import ControlAffineSystem, SubsystemSpec

SPEED = 1.0
MAX_TURN_RATE = math.pi / 4
POSITION_BOUND = 5.0


def dubins_car(speed: float = SPEED, max_turn_rate: float = MAX_TURN_RATE) -> ControlAffineSystem:
    """The Dubins car as a control-affine system.

    Args:
        speed: v, forward speed in m/s (> 0).
        max_turn_rate: bound on |u| = |θ̇| in rad/s (> 0).
    """
    if not speed > 0:
        raise ValueError(f"speed must be > 0 m/s, got {speed}")
    if not max_turn_rate > 0:
        raise ValueError(f"max_turn_rate must be > 0 rad/s, got {max_turn_rate}")

    def drift(x: torch.Tensor) -> torch.Tensor:
        theta = x[..., 2]
        return torch.stack([speed * torch.cos(theta), speed * torch.sin(theta),
                            torch.zeros_like(theta)], dim=-1)

    def control_matrix(x: torch.Tensor) -> torch.Tensor:
        G = torch.zeros(*x.shape, 1, dtype=x.dtype, device=x.device)
        G[..., 2, 0] = 1.0
        return G

    return ControlAffineSystem(
        state_dim=3, control_dim=1, drift=drift, control_matrix=control_matrix,
        control_lo=[-max_turn_rate], control_hi=[max_turn_rate], name="dubins",
        state_names=["x1", "x2", "theta"], control_names=["turn_rate"],
        state_lo=[-POSITION_BOUND, -POSITION_BOUND, -math.pi],
        state_hi=[POSITION_BOUND, POSITION_BOUND, math.pi],
        periodic=[False, False, True],
        constant_control_matrix=True,
        decomposition=[SubsystemSpec("x1_theta", (0, 2), (0,)),
                       SubsystemSpec("x2_theta", (1, 2), (0,))])
