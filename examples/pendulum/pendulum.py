"""Gymnasium's Pendulum-v1 as a control-affine model: a user's own system in one file.

State (θ, ω): angle from upright in rad (periodic on [−π, π)), angular velocity in rad/s.
Control u: torque in N·m, |u| <= 2. With Pendulum-v1's own constants (g = 10 m/s², m = 1 kg,
l = 1 m, gymnasium/envs/classic_control/pendulum.py):

    θ̇ = ω,   ω̇ = 3g/(2l)·sin θ + 3/(m l²)·u = 15 sin θ + 3u.

The env steps this with semi-implicit Euler at dt = 0.05 s and clips |ω| <= 8 rad/s; its
observation is (cos θ, sin θ, ω) (:func:`observation_to_state` inverts it). The goal is upright
at rest, the origin. Two states, one control: no decomposition is needed, so the one "subsystem"
is the whole system. ``make_system()`` also gives the model a task (:class:`ndclf.systems.GoalTask`)
so that ``ndclf train`` can run it on ndclf's batched env; the README's comparison uses the real
Gymnasium env through :func:`ndclf.rl.make_shaped_env`.
"""

import math

import torch

from ndclf.systems import ControlAffineSystem, SubsystemSpec, goal_definition

GRAVITY, MASS, LENGTH = 10.0, 1.0, 1.0
MAX_TORQUE, MAX_SPEED = 2.0, 8.0


def pendulum() -> ControlAffineSystem:
    """The model (module docstring)."""
    a = 3.0 * GRAVITY / (2.0 * LENGTH)
    b = 3.0 / (MASS * LENGTH ** 2)

    def drift(x):
        return torch.stack([x[..., 1], a * torch.sin(x[..., 0])], dim=-1)

    def control_matrix(x):
        G = torch.zeros(*x.shape, 1, dtype=x.dtype, device=x.device)
        G[..., 1, 0] = b
        return G

    return ControlAffineSystem(
        state_dim=2, control_dim=1, drift=drift, control_matrix=control_matrix,
        control_lo=[-MAX_TORQUE], control_hi=[MAX_TORQUE], name="pendulum",
        state_names=["theta", "omega"], control_names=["torque"],
        state_lo=[-math.pi, -MAX_SPEED], state_hi=[math.pi, MAX_SPEED],
        periodic=[True, False], constant_control_matrix=True,
        decomposition=[SubsystemSpec("theta_omega", (0, 1), (0,))])


def make_system():
    """The model with the generic goal-reaching task (for ``ndclf train``)."""
    return goal_definition(pendulum())


def observation_to_state(obs: torch.Tensor) -> torch.Tensor:
    """Pendulum-v1 observations (cos θ, sin θ, ω), ``(..., 3)`` -> states (θ, ω), ``(..., 2)``."""
    return torch.stack([torch.atan2(obs[..., 1], obs[..., 0]), obs[..., 2]], dim=-1)
