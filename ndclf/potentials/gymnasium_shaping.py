"""Gymnasium's own Lunar Lander shaping potential as a kind of W: ``gym_shaping`` (issue 37).

``LunarLanderContinuous-v3``'s reward is, on every step that does not end the episode, the
difference ``shaping(s') − shaping(s)`` of a hand-made potential minus the fuel used
(0.30 per step at full main throttle, 0.03 at full side throttle), with

    shaping(o) = −100 ‖(o₀, o₁)‖ − 100 ‖(o₂, o₃)‖ − 100 |o₄| + 10 o₆ + 10 o₇

on the observation o (position, velocity and angle in the env's own scaled units, o₆ and o₇ the
leg contacts; read from gymnasium/envs/box2d/lunar_lander.py, 1.4.0). As a W (lower is better)
it is W = −shaping. The potential is a function of the observation, not of the model state
alone: the leg contacts are Box2D's. On model states (x, y, vx, vy, θ, ω) (the package's W
contract, ``(B, 6) -> (B,)``) :class:`GymShapingW` maps the state back to the observation
(:func:`ndclf.systems.lunar_lander.state_to_observation`: body origin instead of centre of
mass, the env's scaling) and counts both legs off the ground, so it is −shaping exactly while
the lander is in the air and −shaping + 10 per leg in contact otherwise.
:meth:`GymShapingW.of_observation` is −shaping with the legs, on raw observations.

It reads no file. Its controllers: the lookahead (for Lunar Lander's external Box2D env, the
model-based one of :func:`ndclf.control.lookahead.model_lookahead`), and the greedy and the QP,
which use its gradient (W is not differentiable where a norm is zero: there the gradient of
that norm is taken as 0). It is a potential, not a CLF of the model: the QP's decay rate is the
one ``ndclf control`` asks of the reach kinds (the fitted CLVFs' smallest γ).
"""

from __future__ import annotations

from ndclf.potentials.grids import reach_decay_rate
from ndclf.potentials.registry import PotentialKind, register

#: the system this W is made for
SYSTEM = "lunar_lander"
#: the weights of Gymnasium's shaping: distance, speed, angle (per observation unit) and each leg
DISTANCE_WEIGHT, SPEED_WEIGHT, ANGLE_WEIGHT, LEG_WEIGHT = 100.0, 100.0, 100.0, 10.0


class GymShapingW:
    """W = −shaping of Gymnasium's Lunar Lander (module docstring), on model states.

    Attributes:
        state_dim: 6, the Lunar Lander model's state (x, y, vx, vy, θ, ω) in m, m/s, rad, rad/s.
        system_name: ``"lunar_lander"`` (``ndclf control`` refuses it for another system).
        metadata: ``{"system", "kind"}``.
    """

    state_dim = 6
    system_name = SYSTEM

    def __init__(self):
        self.metadata = {"system": SYSTEM, "kind": "gym_shaping"}

    @staticmethod
    def of_observation(obs):
        """−shaping of Gymnasium observations ``(..., 8)`` (torch), legs included: ``(...,)``,
        in the env's reward units."""
        import torch

        if not isinstance(obs, torch.Tensor) or obs.ndim < 1 or obs.shape[-1] != 8:
            raise ValueError(f"obs must be a torch tensor of shape (..., 8), got "
                             f"{getattr(obs, 'shape', type(obs).__name__)}")
        legs = obs[..., 6] + obs[..., 7]
        return _unlegged(obs[..., :5]) - LEG_WEIGHT * legs

    def __call__(self, x):
        """W at model states ``x`` ``(B, 6)`` (torch, physical units) -> ``(B,)``, the dtype of
        ``x``; legs counted off the ground."""
        from ndclf.systems.lunar_lander import state_to_observation

        _check_states(x)
        return _unlegged(state_to_observation(x)[..., :5])

    def value_and_grad(self, x):
        """``(W(x), ∇W(x))``, shapes ``(B,)`` and ``(B, 6)`` (autograd; the gradient of a norm
        at zero is 0)."""
        import torch

        _check_states(x)
        with torch.enable_grad():
            z = x.detach().clone().requires_grad_(True)
            w = self(z)
            (g,) = torch.autograd.grad(w.sum(), z)
        return w.detach(), g


def _unlegged(o):
    """−shaping without the legs on observation entries ``(..., 5)`` (o₀ … o₄)."""
    import torch

    return (DISTANCE_WEIGHT * torch.linalg.vector_norm(o[..., 0:2], dim=-1)
            + SPEED_WEIGHT * torch.linalg.vector_norm(o[..., 2:4], dim=-1)
            + ANGLE_WEIGHT * o[..., 4].abs())


def _check_states(x) -> None:
    import torch

    if not isinstance(x, torch.Tensor) or x.ndim != 2 or x.shape[1] != 6:
        raise ValueError(f"states must be a (B, 6) torch tensor of Lunar Lander states, got "
                         f"{getattr(x, 'shape', type(x).__name__)}")


def _load(cfg, combine):
    if cfg.system != SYSTEM:
        raise ValueError(f"rl.shaping / --W gym_shaping is Gymnasium's Lunar Lander potential; "
                         f"the config's system is {cfg.system!r}")
    return GymShapingW()


GYM_SHAPING = register(PotentialKind(
    "gym_shaping", combine=None, load=_load, controls=(),
    fix=lambda cfg: "nothing to make (W is Gymnasium's formula)",
    decay_rate=reach_decay_rate))
