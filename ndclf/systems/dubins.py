"""Dubins car at constant speed (paper §V.A).

State (x₁, x₂, θ): position in metres and heading in radians; control u = θ̇ in rad/s.

    ẋ₁ = v cos θ,   ẋ₂ = v sin θ,   θ̇ = u,   v = 1 m/s,   u ∈ [−π/4, π/4].

Positions are restricted to [−5, 5] m; θ is periodic on [−π, π). Goal: the origin of the plane
(θ free: the car cannot stop, so the subsystem CLVFs stabilize to their smallest control-invariant
sets). Decomposition: (x₁, θ) and (x₂, θ), sharing θ and the control u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import torch

from ndclf.systems.base import ControlAffineSystem, SubsystemSpec
from ndclf.systems.definition import StateSlice, SystemDefinition
from ndclf.systems.integration import wrap_periodic
from ndclf.systems.task import ControlTask, check_episode_fields, check_reward_fields
from ndclf.validation import check_integer, check_number, check_pair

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


# ---------------------------------------------------------------------------- the RL task
@dataclass
class DubinsEnvSettings:
    """The Dubins car task (v = 1 m/s, |u| ≤ π/4 rad/s, turning radius 4/π ≈ 1.27 m).

    Start distribution: position at distance ``U[start_distance]`` m from the goal in a uniformly
    random direction, heading = bearing to the goal + ``U[−start_heading_offset,
    start_heading_offset]`` rad. With the defaults (1–2 m, ±π/8) the goal lies outside both
    turning circles (it does when ``distance > 2R·sin(offset)`` = 0.97 m), so turning toward it at
    the full rate and then driving straight reaches the 0.2 m ball in at most ~2.5 s < 3 s: success
    is reachable by construction (checked by simulation in tests/rl/test_envs.py).

    Attributes:
        dt: integration step, s. max_steps: horizon (300 steps = 3 s, the paper's epoch).
        goal_radius: success when ‖(x₁, x₂)‖ ≤ goal_radius, m.
        start_distance: (lo, hi) of the start distance to the goal, m.
        start_heading_offset: largest |heading − bearing to goal| at the start, rad.
        cost_scale: reward per step is −cost_scale·‖(x₁, x₂)‖ (per step, not per second): with
            0.5, −0.5 … −1 at the start and −0.1 at the goal, large enough not to drown in SAC's
            entropy term (a cost of ‖p‖·dt, ~0.015 per step, did).
        success_bonus: reward added on the step that reaches the goal.
        exit_penalty: reward subtracted on leaving [−5, 5]² (None: the bound in the module doc).
    """

    dt: float = 0.01
    max_steps: int = 300
    goal_radius: float = 0.2
    start_distance: tuple[float, float] = (1.0, 2.0)
    start_heading_offset: float = math.pi / 8
    cost_scale: float = 0.5
    success_bonus: float = 0.0
    exit_penalty: Optional[float] = None

    def validate(self) -> None:
        """Raise ValueError naming the first bad field and its allowed values."""
        check_episode_fields(self)
        check_pair(self, "start_distance", 0.0, 5.0)
        if self.start_distance[0] <= self.goal_radius:
            raise ValueError(f"start_distance lo must be > goal_radius = {self.goal_radius} "
                             f"(starts must not be at the goal), got {self.start_distance!r}")
        check_number(self, "start_heading_offset", 0.0, math.pi)
        check_reward_fields(self)


class DubinsTask(ControlTask):
    """Dubins car task; observation (x₁, x₂, sin θ, cos θ); cost ℓ = ‖(x₁, x₂)‖ (m).

    Args:
        settings: validated :class:`DubinsEnvSettings` (None: the defaults).
        system: the model (None: :func:`dubins_car` with its defaults).
    """

    observation_dim = 4

    def __init__(self, settings: Optional[DubinsEnvSettings] = None,
                 system: Optional[ControlAffineSystem] = None):
        super().__init__(system if system is not None else dubins_car(),
                         settings if settings is not None else DubinsEnvSettings())

    def sample_initial_states(self, count, generator, device=None, dtype=torch.float32):
        s = self.settings
        r = torch.rand(count, 3, generator=generator, device=device, dtype=dtype)
        lo, hi = s.start_distance
        dist = lo + (hi - lo) * r[:, 0]
        direction = math.pi * (2.0 * r[:, 1] - 1.0)  # of the car as seen from the goal
        heading = direction + math.pi + s.start_heading_offset * (2.0 * r[:, 2] - 1.0)
        x = torch.stack([dist * torch.cos(direction), dist * torch.sin(direction), heading], -1)
        t = self._tensors(x)
        return wrap_periodic(x, t["periodic"], t["state_lo"], t["state_hi"])

    def observation(self, x):
        th = x[..., 2]
        return torch.stack([x[..., 0], x[..., 1], torch.sin(th), torch.cos(th)], -1)

    def observation_bounds(self):
        lo, hi = super().observation_bounds()
        one = torch.ones(2, dtype=lo.dtype)
        return torch.cat([lo[:2], -one]), torch.cat([hi[:2], one])

    def cost(self, x):
        return torch.linalg.vector_norm(x[..., :2], dim=-1)

    def success(self, x):
        return (self.distance_to_goal(x) <= self.settings.goal_radius).unsqueeze(-1)

    def distance_to_goal(self, x):
        return torch.linalg.vector_norm(x[..., :2], dim=-1)


# ---------------------------------------------------------------------------- reach targets
def reach_targets(settings: DubinsEnvSettings) -> dict:
    """The reach targets of the subsystems (x₁, θ) and (x₂, θ): the projection |xᵢ| −
    goal_radius of the goal ball, states ``(B, 2)`` -> ``(B,)`` (≤ 0 on the target; a lower
    bound of the time to the ball: the car cannot stop, so no set around the goal is holdable
    and ``reach.targets`` cannot replace these)."""
    r = float(settings.goal_radius)
    return {"x1_theta": lambda z: z[:, [0]].abs().amax(-1) - r,
            "x2_theta": lambda z: z[:, [0]].abs().amax(-1) - r}


def full_reach_target(settings: DubinsEnvSettings):
    """The full reach target ‖(x₁, x₂)‖ − goal_radius, states ``(B, 3)`` -> ``(B,)`` (≤ 0 on the
    goal ball, the task's success set)."""
    r = float(settings.goal_radius)
    return lambda x: x[:, [0, 1]].norm(dim=-1) - r


def make_system() -> SystemDefinition:
    """The dubins car model with its RL task (DubinsTask, settings DubinsEnvSettings) and reach
    targets; its pictures show the x₁–x₂ plane, W minimized over the heading θ."""
    return SystemDefinition(dubins_car(), task=DubinsTask, env_settings=DubinsEnvSettings,
                            state_slice=StateSlice(axes=(0, 1), minimize=(2,)),
                            reach_targets=reach_targets, full_reach_target=full_reach_target)
