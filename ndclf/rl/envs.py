"""Batched TorchRL environments of the Dubins car and the 10D drone, and :func:`make_env`.

One environment object holds ``num_envs`` independent copies of a system in one tensor of shape
``(num_envs, n)`` on any device, and integrates the very ``ControlAffineSystem`` that the grid
solver and the networks use (``ndclf.systems``). The task of each system (start distribution,
goal, costs, termination) is a small :class:`ControlTask` of pure tensor functions, shared with the
single Gymnasium versions in :mod:`ndclf.rl.gym_envs`.

Conventions (the contract of docs/architecture.md):

* actions ``a`` are in ``[-1, 1]^m`` (a ``Bounded`` spec); the env clips them to that box and maps
  them affinely onto the control box, ``u = c + r·a`` with centre ``c`` and half-range ``r``;
* integration: one classical RK4 step of ``ẋ = f(x) + G(x)u`` with ``u`` held over the step,
  ``dt = 0.01`` s by default; periodic axes (the Dubins heading) are wrapped after the step;
* every step writes, under ``"next"``: ``"observation"`` (float32), ``"state"`` (float32,
  ``(N, n)``, physical units, paper state order), ``"success"`` (bool ``(N, 1)``: the goal
  criterion holds at the new state), ``"failure"`` (bool ``(N, 1)``: the new state left the box;
  every termination is exactly one of success or failure), ``"distance"`` (float32 ``(N, 1)``, metres to the goal
  position), ``"episode_step"`` (int64 ``(N, 1)``, steps taken since the reset), ``"reward"``
  (float32 ``(N, 1)``) and bool ``(N, 1)`` ``"done"``, ``"terminated"``, ``"truncated"``;
* reward ``r_k = −cost_scale·ℓ(x_k)`` with ℓ the cost at the pre-step state, plus
  ``success_bonus`` when the new state meets the goal, minus ``exit_penalty`` when it leaves the
  system's state box;
* success and leaving the box terminate (``terminated = True``); reaching ``max_steps`` truncates
  (``truncated = True, terminated = False``, the value should be bootstrapped);
* ``reset`` honours TorchRL's ``"_reset"`` mask (only the flagged copies restart), so collectors
  and ``env.rollout(..., break_when_any_done=False)`` auto-reset finished copies;
* seeding: a ``torch.Generator`` on the env's device draws every start; same seed, same rollout.

The exit penalty defaults to ``cost_scale · ℓ_max · max_steps`` where ℓ_max is the largest cost in
the state box. That bounds the cost the agent avoids by leaving, both undiscounted over the rest of
the episode and discounted over an infinite (bootstrapped) horizon for any RL discount
``γ ≤ 1 − 1/max_steps``, so ending an episode early by leaving never pays.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Union

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ndclf.systems.base import ControlAffineSystem
from ndclf.systems.drone import drone
from ndclf.systems.dubins import dubins_car

Tensor = torch.Tensor

ENV_NAMES = ("dubins", "drone", "lunar_lander")


# ---------------------------------------------------------------------------- pure helpers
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


def action_to_control(action: Tensor, control_lo: Tensor, control_hi: Tensor) -> Tensor:
    """Map actions in ``[-1, 1]^m`` affinely onto the box ``[control_lo, control_hi]``.

    Actions outside ``[-1, 1]`` are clipped first. Shapes: ``(..., m)`` and ``(m,)`` bounds.
    """
    a = action.clamp(-1.0, 1.0)
    centre = 0.5 * (control_hi + control_lo)
    half = 0.5 * (control_hi - control_lo)
    return centre + half * a


def control_to_action(control: Tensor, control_lo: Tensor, control_hi: Tensor) -> Tensor:
    """Inverse of :func:`action_to_control` (for controllers written in physical units)."""
    centre = 0.5 * (control_hi + control_lo)
    half = 0.5 * (control_hi - control_lo)
    return (control - centre) / half


def wrap_periodic(x: Tensor, periodic: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Wrap the components flagged in ``periodic`` (bool ``(n,)``) into ``[lo, hi)``."""
    wrapped = torch.remainder(x - lo, hi - lo) + lo
    # remainder of a tiny negative number can round up to the full period in float32
    wrapped = torch.where(wrapped >= hi, wrapped - (hi - lo), wrapped)
    return torch.where(periodic, wrapped, x)


def settings_from(cls, settings: Union[None, Mapping[str, Any], Any], where: str = "rl.env"):
    """A settings dataclass ``cls`` from ``None`` (defaults), an instance, or a plain mapping.

    Mapping keys must be fields of ``cls``: an unknown key raises ValueError naming it and the
    allowed keys. Lists are accepted for tuple fields. ``validate()`` is called on the result.
    """
    if settings is None:
        obj = cls()
    elif isinstance(settings, cls):
        obj = settings
    elif isinstance(settings, Mapping):
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(settings) - set(names))
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} for "
                             f"{cls.__name__}; allowed keys: {', '.join(names)}")
        hints = typing.get_type_hints(cls)
        kwargs = {}
        for key, value in settings.items():
            if typing.get_origin(hints[key]) is tuple and isinstance(value, list):
                value = tuple(value)
            kwargs[key] = value
        obj = cls(**kwargs)
    else:
        raise TypeError(f"{where}: expected a {cls.__name__}, a mapping of its fields or None, "
                        f"got {type(settings).__name__}")
    obj.validate()
    return obj


def _check_number(name: str, value, *, low: float = -math.inf, high: float = math.inf,
                  low_open: bool = False, integer: bool = False) -> None:
    kind = "an integer" if integer else "a number"
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type or (not integer and math.isnan(value)):
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    if value < low or (low_open and value == low) or value > high:
        left = "(" if low_open else "["
        raise ValueError(f"{name} must be in {left}{low}, {high}], got {value!r}")


def _check_range(name: str, value, *, low: float, high: float = math.inf) -> None:
    if (not isinstance(value, tuple) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ValueError(f"{name} must be a pair (lo, hi) of numbers, got {value!r}")
    if not low <= value[0] <= value[1] <= high:
        raise ValueError(f"{name} must satisfy {low} <= lo <= hi <= {high}, got {value!r}")


# ---------------------------------------------------------------------------- settings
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
        _check_number("dt", self.dt, low=0.0, high=1.0, low_open=True)
        _check_number("max_steps", self.max_steps, low=1, integer=True)
        _check_number("goal_radius", self.goal_radius, low=0.0, low_open=True)
        _check_range("start_distance", self.start_distance, low=0.0, high=5.0)
        if self.start_distance[0] <= self.goal_radius:
            raise ValueError(f"start_distance lo must be > goal_radius = {self.goal_radius} "
                             f"(starts must not be at the goal), got {self.start_distance!r}")
        _check_number("start_heading_offset", self.start_heading_offset, low=0.0, high=math.pi)
        _check_number("cost_scale", self.cost_scale, low=0.0, low_open=True)
        _check_number("success_bonus", self.success_bonus, low=0.0)
        if self.exit_penalty is not None:
            _check_number("exit_penalty", self.exit_penalty, low=0.0)


@dataclass
class DroneEnvSettings:
    """The 10D drone landing task (goal: every state 0, i.e. at rest on the landing point).

    Start distribution (paper §V.C): z ∈ U[start_height] m (1.5–3 m above the landing point),
    x, y ∈ U[−start_xy, start_xy] m, zero velocities, angles and rates. Success when the position
    is within ``position_tolerance`` m of the origin and the speed below ``velocity_tolerance``
    m/s. Leaving the drone's state box (``ndclf.systems.drone``: |x|, |y| ≤ 3 m, z ∈ [−1, 4] m,
    |v| ≤ 3 m/s per axis, |θ| ≤ 0.6 rad, |ω| ≤ 6 rad/s) terminates. The model has no ground: z < 0
    is allowed down to the box. The default horizon, 500 steps = 5 s, is checked reachable from
    the corners of the start box with a saturated LQR controller in tests/rl/test_envs.py.

    Attributes:
        dt: integration step, s. max_steps: horizon in steps.
        start_height: (lo, hi) of the start height z, m. start_xy: half-width of the x, y start, m.
        position_tolerance: m. velocity_tolerance: m/s.
        cost_scale: reward per step is −cost_scale·‖x‖ (Euclidean norm of the 10D state in its
            physical units, the CLVF's g): with 0.5, −0.75 … −1.7 at the start.
        success_bonus, exit_penalty: as for :class:`DubinsEnvSettings`.
    """

    dt: float = 0.01
    max_steps: int = 500
    start_height: tuple[float, float] = (1.5, 3.0)
    start_xy: float = 1.0
    position_tolerance: float = 0.1
    velocity_tolerance: float = 0.2
    cost_scale: float = 0.5
    success_bonus: float = 0.0
    exit_penalty: Optional[float] = None

    def validate(self) -> None:
        """Raise ValueError naming the first bad field and its allowed values."""
        _check_number("dt", self.dt, low=0.0, high=1.0, low_open=True)
        _check_number("max_steps", self.max_steps, low=1, integer=True)
        _check_range("start_height", self.start_height, low=-1.0, high=4.0)
        _check_number("start_xy", self.start_xy, low=0.0, high=3.0)
        _check_number("position_tolerance", self.position_tolerance, low=0.0, low_open=True)
        _check_number("velocity_tolerance", self.velocity_tolerance, low=0.0, low_open=True)
        if self.start_height[0] <= self.position_tolerance:
            raise ValueError(f"start_height lo must be > position_tolerance = "
                             f"{self.position_tolerance} (starts must not be at the goal), "
                             f"got {self.start_height!r}")
        _check_number("cost_scale", self.cost_scale, low=0.0, low_open=True)
        _check_number("success_bonus", self.success_bonus, low=0.0)
        if self.exit_penalty is not None:
            _check_number("exit_penalty", self.exit_penalty, low=0.0)


# ---------------------------------------------------------------------------- tasks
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
            c["control_centre"] = 0.5 * (c["control_hi"] + c["control_lo"])
            c["control_half"] = 0.5 * (c["control_hi"] - c["control_lo"])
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
        return t["control_centre"] + t["control_half"] * action.clamp(-1.0, 1.0)

    def dynamics(self, x: Tensor, u: Tensor) -> Tensor:
        """ẋ = f(x) + G(x)u via the system's drift and control matrix, ``(..., n)``."""
        G = self.system.control_matrix(x)
        out = self.system.drift(x)
        # m <= 3 here: summing the columns one by one beats a batched (n, m) @ (m,) product or a
        # broadcast-and-reduce on CPU by 2-3x at batch 4096.
        for j in range(self.control_dim):
            out = torch.addcmul(out, G[..., j], u[..., j:j + 1])
        return out

    def integrate(self, x: Tensor, u: Tensor) -> Tensor:
        """One RK4 step of ``dt`` with ``u`` held, periodic axes wrapped: ``(..., n)``."""
        t = self._tensors(x)
        dynamics = self.dynamics
        if self.system.constant_control_matrix:
            # G u is the same at every RK stage: evaluate it once (G at one state suffices)
            G = self.system.control_matrix(x.reshape(-1, x.shape[-1])[:1])[0]  # (n, m)
            control_term = torch.einsum("nm,...m->...n", G, u)
            dynamics = lambda state, _u: self.system.drift(state) + control_term  # noqa: E731
        nxt = rk4_step(dynamics, x, u, float(self.settings.dt))
        if any(self.system.periodic):
            nxt = wrap_periodic(nxt, t["periodic"], t["state_lo"], t["state_hi"])
        return nxt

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


class DubinsTask(ControlTask):
    """Dubins car task; observation (x₁, x₂, sin θ, cos θ); cost ℓ = ‖(x₁, x₂)‖ (m)."""

    observation_dim = 4

    def __init__(self, settings: Optional[DubinsEnvSettings] = None):
        super().__init__(dubins_car(), settings_from(DubinsEnvSettings, settings))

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


class DroneTask(ControlTask):
    """10D drone landing task; observation = the state; cost ℓ = ‖x‖ (10D, physical units)."""

    observation_dim = 10

    def __init__(self, settings: Optional[DroneEnvSettings] = None):
        super().__init__(drone(), settings_from(DroneEnvSettings, settings))

    def sample_initial_states(self, count, generator, device=None, dtype=torch.float32):
        s = self.settings
        r = torch.rand(count, 3, generator=generator, device=device, dtype=dtype)
        lo, hi = s.start_height
        position = torch.stack([s.start_xy * (2.0 * r[:, 0] - 1.0),
                                s.start_xy * (2.0 * r[:, 1] - 1.0), lo + (hi - lo) * r[:, 2]], -1)
        return torch.cat([position, position.new_zeros(count, 7)], -1)

    def observation(self, x):
        return x.clone()  # not a view of "state": in-place observation transforms stay local

    def cost(self, x):
        return torch.linalg.vector_norm(x, dim=-1)

    def success(self, x):
        s = self.settings
        near = torch.linalg.vector_norm(x[..., 0:3], dim=-1) <= s.position_tolerance
        slow = torch.linalg.vector_norm(x[..., 3:6], dim=-1) <= s.velocity_tolerance
        return (near & slow).unsqueeze(-1)

    def distance_to_goal(self, x):
        return torch.linalg.vector_norm(x[..., 0:3], dim=-1)


# ---------------------------------------------------------------------------- the TorchRL env
class SystemEnv(EnvBase):
    """A batch of ``num_envs`` independent copies of a :class:`ControlTask` (see module docstring).

    The whole MDP state travels in the tensordict (``"state"``, ``"episode_step"``), so the env
    holds no per-copy state besides its random generator.

    Args:
        task: the task (system, settings).
        num_envs: N, the batch size (the env's ``batch_size`` is ``(N,)``).
        device: where states live and are integrated.
        seed: seed of the start-state generator (None: drawn from torch's global generator).
        compile: run the transition through ``torch.compile`` (fuses the RK4 step into a few
            kernels: ~3x faster at batch 4096 on CPU, after a one-off compile of 15-60 s; results
            agree with eager to float32 rounding).
    """

    _batch_locked = True

    def __init__(self, task: ControlTask, num_envs: int = 1, device="cpu",
                 seed: Optional[int] = None, compile: bool = False):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        if not isinstance(compile, bool):
            raise ValueError(f"compile must be True or False, got {compile!r}")
        self.task = task
        self.num_envs = num_envs
        self._transition = torch.compile(task.step, dynamic=False) if compile else task.step
        self._make_specs()
        self.rng: Optional[torch.Generator] = None
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)

    @property
    def settings(self):
        """The task's settings dataclass."""
        return self.task.settings

    @property
    def system(self) -> ControlAffineSystem:
        """The integrated model (the same object the solver and networks use)."""
        return self.task.system

    def _make_specs(self) -> None:
        N, n, m, dev = self.num_envs, self.task.state_dim, self.task.control_dim, self.device
        flag = lambda: Categorical(2, shape=(N, 1), dtype=torch.bool, device=dev)  # noqa: E731
        self.observation_spec = Composite(
            observation=Unbounded(shape=(N, self.task.observation_dim), dtype=torch.float32,
                                  device=dev),
            state=Unbounded(shape=(N, n), dtype=torch.float32, device=dev),
            success=flag(),
            failure=flag(),
            distance=Unbounded(shape=(N, 1), dtype=torch.float32, device=dev),
            episode_step=Unbounded(shape=(N, 1), dtype=torch.int64, device=dev),
            shape=(N,), device=dev)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(N, m), dtype=torch.float32,
                                   device=dev)
        self.reward_spec = Unbounded(shape=(N, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(N,),
                                   device=dev)

    def _set_seed(self, seed: Optional[int]) -> None:
        rng = torch.Generator(device=self.device)
        rng.manual_seed(int(seed) if seed is not None else 0)
        self.rng = rng

    def distance_to_goal(self, state: Tensor) -> Tensor:
        """Distance of the position to the goal position, m: states ``(..., n)`` -> ``(...,)``."""
        return self.task.distance_to_goal(state)

    def _out(self, state, success, failure, steps, terminated, truncated,
             reward=None) -> TensorDict:
        out = {
            "observation": self.task.observation(state),
            "state": state,
            "success": success,
            "failure": failure,
            "distance": self.task.distance_to_goal(state).unsqueeze(-1),
            "episode_step": steps,
            "terminated": terminated,
            "truncated": truncated,
            "done": terminated | truncated,
        }
        if reward is not None:
            out["reward"] = reward
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        # Fresh starts are drawn for every copy, whatever the "_reset" mask: EnvBase.reset keeps
        # the copies that were not flagged, and a fixed draw per reset keeps seeding simple.
        N = self.num_envs
        state = self.task.sample_initial_states(N, self.rng, device=self.device)
        false = torch.zeros(N, 1, dtype=torch.bool, device=self.device)
        steps = torch.zeros(N, 1, dtype=torch.int64, device=self.device)
        return self._out(state, self.task.success(state), false.clone(), steps, false,
                         false.clone())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        r = self._transition(tensordict.get("state"), tensordict.get("action"),
                             tensordict.get("episode_step"))
        return self._out(r["state"], r["success"], r["failure"], r["steps"], r["terminated"],
                         r["truncated"], r["reward"])


class DubinsEnv(SystemEnv):
    """Batched Dubins car env (:class:`DubinsEnvSettings`); observation (x₁, x₂, sin θ, cos θ)."""

    def __init__(self, num_envs: int = 1, settings=None, device="cpu", seed: Optional[int] = None,
                 compile: bool = False):
        super().__init__(DubinsTask(settings_from(DubinsEnvSettings, settings)), num_envs,
                         device, seed, compile)


class DroneEnv(SystemEnv):
    """Batched 10D drone landing env (:class:`DroneEnvSettings`); observation = state."""

    def __init__(self, num_envs: int = 1, settings=None, device="cpu", seed: Optional[int] = None,
                 compile: bool = False):
        super().__init__(DroneTask(settings_from(DroneEnvSettings, settings)), num_envs,
                         device, seed, compile)


def env_settings_class(name: str) -> type:
    """The settings dataclass of env ``name`` (``"dubins"`` | ``"drone"`` | ``"lunar_lander"``)."""
    if name == "dubins":
        return DubinsEnvSettings
    if name == "drone":
        return DroneEnvSettings
    if name == "lunar_lander":
        from ndclf.rl.lunar_lander_env import LunarLanderEnvSettings
        return LunarLanderEnvSettings
    raise ValueError(f"unknown env name {name!r}; allowed: {', '.join(map(repr, ENV_NAMES))}")


def make_env_settings(name: str, settings=None, where: str = "rl.env"):
    """Validated settings of env ``name`` from None, its dataclass or a mapping of its fields
    (for checking a config's ``rl.env`` section before any env is built)."""
    return settings_from(env_settings_class(name), settings, where)


def make_env(name: str, num_envs: int = 1, settings=None, device="cpu",
             seed: Optional[int] = None, compile: bool = False) -> EnvBase:
    """The environment ``name`` with ``num_envs`` copies.

    Args:
        name: ``"dubins"`` | ``"drone"`` | ``"lunar_lander"``.
        num_envs: batch size N (Lunar Lander: N > 1 is Gymnasium's vector env in one process).
        settings: the env's settings dataclass, a mapping of its fields, or None (defaults).
        device: torch device of the states (Lunar Lander: of the returned tensors; Box2D runs on
            the CPU).
        seed: start-state seed (None: drawn from torch's global generator).
        compile: ``torch.compile`` the transition of the batched envs (see :class:`SystemEnv`);
            ignored for Lunar Lander, whose physics is Box2D.
    Raises:
        ValueError: unknown name (lists the allowed ones), bad settings or num_envs.
    """
    env_settings_class(name)  # rejects unknown names before any work
    if name == "dubins":
        return DubinsEnv(num_envs, settings, device, seed, compile)
    if name == "drone":
        return DroneEnv(num_envs, settings, device, seed, compile)
    from ndclf.rl.lunar_lander_env import make_lunar_lander_env
    return make_lunar_lander_env(num_envs, settings, device, seed)
