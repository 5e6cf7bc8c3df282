"""The RL task of a system: start distribution, cost, success, termination — pure torch.

A :class:`ControlTask` turns a :class:`~ndclf.systems.ControlAffineSystem` into an MDP. It is the
public interface a system file implements (beside its model) to get the batched TorchRL env
(:class:`ndclf.rl.envs.SystemEnv`), the Gymnasium env and ``ndclf train``; it needs no torchrl.

A task subclass defines five tensor functions (states ``(..., n)`` in physical units):

* :meth:`~ControlTask.sample_initial_states` ``(count, generator, device, dtype) -> (count, n)``;
* :meth:`~ControlTask.observation` ``(..., n) -> (..., observation_dim)`` (set the class attribute
  ``observation_dim``);
* :meth:`~ControlTask.cost` ``(..., n) -> (...,)``, ℓ(x) >= 0 per step, before ``cost_scale``;
* :meth:`~ControlTask.success` ``(..., n) -> bool (..., 1)``, the goal criterion;
* :meth:`~ControlTask.distance_to_goal` ``(..., n) -> (...,)``, in the units of the position.

and holds a settings dataclass with at least ``dt`` (s), ``max_steps``, ``cost_scale``,
``success_bonus`` and ``exit_penalty`` (None: the bound below) and a ``validate()`` method that
raises ValueError naming the field. The base class supplies the rest of the MDP:

* actions ``a`` in ``[-1, 1]^m`` are clipped and mapped affinely onto the control box;
* one RK4 step of ``dt`` with ``u`` held, periodic axes wrapped (:mod:`ndclf.systems.integration`);
* reward ``r_k = −cost_scale·ℓ(x_k)`` (pre-step state) ``+ success_bonus`` on reaching the goal
  ``− exit_penalty`` on leaving the system's state box (non-periodic axes);
* success and leaving the box terminate (exactly one of ``success`` / ``failure`` holds on every
  termination); ``max_steps`` truncates;
* the default exit penalty is ``cost_scale · ℓ_max · max_steps`` with ℓ_max the cost at the box
  corner of largest |x_i|: leaving never pays, undiscounted or for any discount
  ``γ <= 1 − 1/max_steps``.

:class:`GoalTask` is a ready task for any system with a state box: starts uniform in a box, cost and
success on the (periodic-aware) distance to the goal. A task takes its settings validated: the
config loader parses ``rl.env`` into them (:func:`ndclf.validation.from_dict`), and
:meth:`ndclf.systems.definition.SystemDefinition.settings` does for None, an instance or a mapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

import torch

from ndclf.systems.base import ControlAffineSystem
from ndclf.systems.box import Box
from ndclf.systems.integration import control_affine_rate, held_step, wrap_periodic
from ndclf.validation import check_integer, check_number, check_vector

Tensor = torch.Tensor


class ControlTask:
    """The MDP of one system as pure tensor functions (shared by the TorchRL and Gym envs).

    Subclasses define :meth:`sample_initial_states`, :meth:`observation`, :meth:`cost`,
    :meth:`success` and :meth:`distance_to_goal`. States are ``(..., n)`` tensors in physical
    units; the bounds are cached per (device, dtype).

    Attributes:
        exit_penalty: reward subtracted on leaving the state box (default: module docstring).
    """

    settings: Any
    observation_dim: int

    def __init__(self, system: ControlAffineSystem, settings):
        self.system = system
        self.settings = settings
        self.state_dim = system.state_dim
        self.control_dim = system.control_dim
        self._cache: dict = {}
        bound = torch.maximum(system.state_lo.abs(), system.state_hi.abs())
        bound = torch.where(torch.tensor(system.periodic), torch.zeros_like(bound), bound)
        self._bound_corner = bound  # the state of largest |x_i| per non-periodic axis
        self.exit_penalty = (float(settings.exit_penalty) if settings.exit_penalty is not None
                             else float(settings.cost_scale * self.max_cost() * self.max_steps))

    def _tensors(self, like: Tensor) -> dict:
        key = (like.device, like.dtype)
        if key not in self._cache:
            s = self.system
            self._cache[key] = dict(
                control_lo=s.control_lo.to(like.device, like.dtype),
                control_hi=s.control_hi.to(like.device, like.dtype),
                state_lo=s.state_lo.to(like.device, like.dtype),
                state_hi=s.state_hi.to(like.device, like.dtype),
                periodic=torch.tensor(s.periodic, device=like.device),
            )
            c = self._cache[key]
            c["control_box"] = Box.from_bounds(c["control_lo"], c["control_hi"])
            c["box_centre"] = 0.5 * (c["state_hi"] + c["state_lo"])
            # periodic axes never leave the box: give them an infinite half-width
            c["box_half"] = torch.where(c["periodic"], torch.full_like(c["state_hi"], math.inf),
                                        0.5 * (c["state_hi"] - c["state_lo"]))
        return self._cache[key]

    @property
    def max_steps(self) -> int:
        """Horizon in steps (truncation)."""
        return int(self.settings.max_steps)

    def max_cost(self) -> float:
        """ℓ_max: the largest per-step cost ℓ (before cost_scale) over the state box.

        Evaluated at the box corner of largest |x_i| (periodic axes at 0), which is exact for
        costs that grow with each |x_i|, as the norms used here do.
        """
        return float(self.cost(self._bound_corner.unsqueeze(0)).item())

    def observation_bounds(self) -> tuple[Tensor, Tensor]:
        """Bounds (lo, hi), float64 ``(observation_dim,)``, of every observation an episode yields.

        States stay in the state box until the step that leaves it, which overshoots by one
        step's motion at most; the bounds widen the box by 10% of its span on each side for that.
        """
        s = self.system
        margin = 0.1 * (s.state_hi - s.state_lo)
        return self.observation(s.state_lo - margin), self.observation(s.state_hi + margin)

    def control(self, action: Tensor) -> Tensor:
        """Actions in ``[-1, 1]^m`` -> controls in the system's box, ``(..., m)``."""
        t = self._tensors(action)
        return t["control_box"].from_unit(action.clamp(-1.0, 1.0))

    def dynamics(self, x: Tensor, u: Tensor) -> Tensor:
        """ẋ = f(x) + G(x)u via the system's drift and control matrix, ``(..., n)``."""
        return control_affine_rate(self.system, x, u)

    def integrate(self, x: Tensor, u: Tensor) -> Tensor:
        """The env's step map F_Δ: one RK4 step of ``dt`` with ``u`` held, periodic axes wrapped
        (:func:`ndclf.systems.integration.held_step`), ``(..., n)``."""
        return held_step(self.system, x, u, float(self.settings.dt))

    def out_of_bounds(self, x: Tensor) -> Tensor:
        """True where a non-periodic component leaves the state box, bool ``(..., 1)``."""
        t = self._tensors(x)
        return ((x - t["box_centre"]).abs() > t["box_half"]).any(-1, keepdim=True)

    def step(self, x: Tensor, action: Tensor, steps: Tensor):
        """One transition of the MDP for a batch.

        Args:
            x: states ``(..., n)``; action: ``(..., m)`` in ``[-1, 1]``; steps: int ``(..., 1)``
                steps taken so far in the episode.
        Returns:
            dict with ``state`` (next states), ``control`` (``(..., m)``, physical units),
            ``reward``, ``success``, ``failure`` (left the box), ``terminated``, ``truncated`` and
            ``steps`` (all ``(..., 1)``). Every termination is exactly one of success or failure.
        """
        u = self.control(action.to(x.dtype))
        nxt = self.integrate(x, u)
        steps = steps + 1
        success = self.success(nxt)
        exited = self.out_of_bounds(nxt) & ~success
        terminated = success | exited
        truncated = (steps >= self.max_steps) & ~terminated
        s = self.settings
        reward = (-s.cost_scale) * self.cost(x).unsqueeze(-1)
        if s.success_bonus:
            reward = reward + s.success_bonus * success.to(reward.dtype)
        reward = reward - self.exit_penalty * exited.to(reward.dtype)
        return dict(state=nxt, control=u, reward=reward, success=success, failure=exited,
                    terminated=terminated, truncated=truncated, steps=steps)

    # subclass interface ------------------------------------------------------
    def sample_initial_states(self, count: int, generator: Optional[torch.Generator],
                              device=None, dtype=torch.float32) -> Tensor:
        """``count`` start states ``(count, n)`` from the documented start distribution."""
        raise NotImplementedError

    def observation(self, x: Tensor) -> Tensor:
        """Policy input ``(..., observation_dim)`` from states ``(..., n)``."""
        raise NotImplementedError

    def cost(self, x: Tensor) -> Tensor:
        """Per-step cost ℓ(x) ≥ 0 before ``cost_scale``, ``(...,)``."""
        raise NotImplementedError

    def success(self, x: Tensor) -> Tensor:
        """Goal criterion, bool ``(..., 1)``."""
        raise NotImplementedError

    def distance_to_goal(self, x: Tensor) -> Tensor:
        """Distance of the position to the goal position, m, ``(...,)``."""
        raise NotImplementedError


def check_episode_fields(settings) -> None:
    """Check the episode fields of a goal task's settings: ``dt`` in (0, 1] s, ``max_steps`` >= 1
    and ``goal_radius`` > 0 (ValueError naming the field)."""
    check_number(settings, "dt", 0.0, 1.0, lo_open=True)
    check_integer(settings, "max_steps", 1)
    check_number(settings, "goal_radius", 0.0, lo_open=True)


def check_reward_fields(settings) -> None:
    """Check the reward fields every task's settings share: ``cost_scale`` > 0,
    ``success_bonus`` >= 0 and ``exit_penalty`` None or >= 0 (ValueError naming the field)."""
    check_number(settings, "cost_scale", 0.0, lo_open=True)
    check_number(settings, "success_bonus", 0.0)
    check_number(settings, "exit_penalty", 0.0, allow_none=True)


@dataclass
class GoalTaskSettings:
    """Settings of :class:`GoalTask` (the ``rl.env`` section of a config for such a system).

    Attributes:
        dt: integration step, s (0 < dt <= 1). max_steps: horizon in steps.
        start_lo, start_hi: the box starts are drawn from uniformly, one entry per state (None:
            the middle half of the system's state box around its centre).
        goal_radius: success when the weighted distance to the goal is <= goal_radius.
        cost_weights: per-state weights w of the distance ‖diag(w)(x − goal)‖ (None: all 1);
            differences on periodic axes are wrapped to the shortest angle.
        cost_scale: reward per step is −cost_scale·distance.
        success_bonus: reward added on the step that reaches the goal (>= 0).
        exit_penalty: reward subtracted on leaving the state box (None: the bound in the module
            docstring).
    """

    dt: float = 0.01
    max_steps: int = 300
    start_lo: Optional[tuple[float, ...]] = None
    start_hi: Optional[tuple[float, ...]] = None
    goal_radius: float = 0.1
    cost_weights: Optional[tuple[float, ...]] = None
    cost_scale: float = 1.0
    success_bonus: float = 0.0
    exit_penalty: Optional[float] = None

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (lengths are checked by the task)."""
        check_episode_fields(self)
        check_reward_fields(self)
        for name in ("start_lo", "start_hi", "cost_weights"):
            check_vector(self, name, allow_none=True)
        if self.cost_weights is not None and (any(w < 0 for w in self.cost_weights)
                                              or not any(w > 0 for w in self.cost_weights)):
            raise ValueError(f"cost_weights must be >= 0 and not all 0, got {self.cost_weights!r}")


class GoalTask(ControlTask):
    """Reach the system's goal: starts uniform in a box, cost = weighted distance to the goal.

    Observation: the state with every periodic angle θ replaced by (sin θ, cos θ), so
    ``observation_dim = n + (number of periodic axes)``. Success when the weighted distance
    ‖diag(w)(x − goal)‖ (periodic differences wrapped) is <= ``goal_radius``; ``distance_to_goal``
    is that same distance. The system needs a state box.

    Args:
        system: the model (with ``state_lo``/``state_hi``).
        settings: validated :class:`GoalTaskSettings` (None: the defaults).
    """

    def __init__(self, system: ControlAffineSystem, settings=None):
        if system.state_lo is None or system.state_hi is None:
            raise ValueError(f"GoalTask needs a state box: system {system.name!r} has no "
                             f"state_lo/state_hi")
        s = settings if settings is not None else GoalTaskSettings()
        n = system.state_dim
        for name in ("start_lo", "start_hi", "cost_weights"):
            v = getattr(s, name)
            if v is not None and len(v) != n:
                raise ValueError(f"{name} must have {n} entries (one per state of "
                                 f"{system.name!r}), got {len(v)}")
        centre = 0.5 * (system.state_lo + system.state_hi)
        half = 0.25 * (system.state_hi - system.state_lo)
        lo = (torch.tensor(s.start_lo, dtype=torch.float64) if s.start_lo
              else (centre - half).double())
        hi = (torch.tensor(s.start_hi, dtype=torch.float64) if s.start_hi
              else (centre + half).double())
        if bool((lo > hi).any()):
            raise ValueError(f"start_lo must be <= start_hi in every entry, got {lo.tolist()} and "
                             f"{hi.tolist()}")
        self.start_lo, self.start_hi = lo, hi
        self.weights = torch.tensor(s.cost_weights if s.cost_weights else [1.0] * n,
                                    dtype=torch.float64)
        self.periodic_axes = [i for i, p in enumerate(system.periodic) if p]
        self.observation_dim = n + len(self.periodic_axes)
        super().__init__(system, s)

    def _weighted_offset(self, x: Tensor) -> Tensor:
        s = self.system
        d = x - s.goal.to(x.device, x.dtype)
        for i in self.periodic_axes:
            period = float(s.state_hi[i] - s.state_lo[i])
            d[..., i] = torch.remainder(d[..., i] + 0.5 * period, period) - 0.5 * period
        return d * self.weights.to(x.device, x.dtype)

    def sample_initial_states(self, count, generator, device=None, dtype=torch.float32):
        lo = self.start_lo.to(device, dtype)
        hi = self.start_hi.to(device, dtype)
        r = torch.rand(count, self.state_dim, generator=generator, device=device, dtype=dtype)
        x = lo + (hi - lo) * r
        t = self._tensors(x)
        return wrap_periodic(x, t["periodic"], t["state_lo"], t["state_hi"])

    def observation(self, x):
        if not self.periodic_axes:
            return x.clone()
        parts = [x[..., i:i + 1] for i in range(self.state_dim) if i not in self.periodic_axes]
        for i in self.periodic_axes:
            parts += [torch.sin(x[..., i:i + 1]), torch.cos(x[..., i:i + 1])]
        return torch.cat(parts, -1)

    def observation_bounds(self):
        lo, hi = super().observation_bounds()
        k = len(self.periodic_axes)
        if not k:
            return lo, hi
        keep = [i for i in range(self.state_dim) if i not in self.periodic_axes]
        m = torch.ones(2 * k, dtype=lo.dtype)
        return torch.cat([lo[keep], -m]), torch.cat([hi[keep], m])

    def cost(self, x):
        return torch.linalg.vector_norm(self._weighted_offset(x), dim=-1)

    def success(self, x):
        return (self.distance_to_goal(x) <= self.settings.goal_radius).unsqueeze(-1)

    def distance_to_goal(self, x):
        return torch.linalg.vector_norm(self._weighted_offset(x), dim=-1)
