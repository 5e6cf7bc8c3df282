"""10D near-hover quadrotor (paper §V.C, after its reference [39]).

State (x, y, z, vx, vy, vz, θx, θy, ωx, ωy): positions in m, velocities in m/s, pitch/roll angles
in rad, their rates in rad/s. Controls (u₁, u₂, u₃): desired pitch and roll angles and the vertical
thrust (in m/s², so that u₃ = g/k_T hovers).

    ẋ = vx, ẏ = vy, ż = vz,
    v̇x = g tan θx, v̇y = g tan θy, v̇z = k_T u₃ − g,
    θ̇x = −p₁ θx + ωx, θ̇y = −p₁ θy + ωy,
    ω̇x = −p₀ θx + q₀ u₁, ω̇y = −p₀ θy + q₀ u₂,

with k_T = 1.1, p₀ = 10, p₁ = 8, q₀ = 10, g = 9.81 m/s².

Control bounds: the paper writes u₁, u₂ ∈ [−15, 15] without units. Read as radians the commanded
angle would be far outside the small-angle model (tan θ blows up at ±π/2), so we read them as
degrees: |u₁|, |u₂| ≤ 15° = 0.2618 rad. u₃ ∈ [0, 2g].

The degrees reading matches the family this model comes from: the 10D near-hover quadrotor of
the Berkeley reachability toolbox (helperOC's Quad10D, same d₀ = 10, d₁ = 8, n₀ = 10) is used there
with angle commands of ±20°, written as 20/180·π rad, on grids with θ ∈ ±35°.

State box (for grids and sampling): x, y ∈ [−3, 3] m, z ∈ [−1, 4] m (the goal, the landing point,
is z = 0; starts are 1.5–3 m above it), velocities ∈ [−3, 3] m/s, angles ∈ [−0.35, 0.35] rad,
rates ∈ [−2.8, 2.8] rad/s. The angle box follows from the attitude loop: (θ, ω) obey a stable
linear system driven by u with transfer functions 10/(s² + 8s + 10) to θ and
10(s + 8)/(s² + 8s + 10) to ω, whose impulse responses are positive (real poles −4 ± √6), so from
rest |θ| ≤ |u|max = 0.262 rad and |ω| ≤ 8·|u|max = 2.09 rad/s for any admissible control; the box
adds a third for starts that are not at rest. The angles are not periodic (the model is only valid
near level).

Decomposition (no shared states or controls): (x, vx, θx, ωx) with u₁, (y, vy, θy, ωy) with u₂,
(z, vz) with u₃.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import torch

from ndclf.systems.base import ControlAffineSystem, SubsystemSpec
from ndclf.systems.definition import StateSlice, SystemDefinition
from ndclf.systems.task import ControlTask, check_reward_fields
from ndclf.validation import check_integer, check_number, check_pair

GRAVITY = 9.81
K_T = 1.1
P0 = 10.0
P1 = 8.0
Q0 = 10.0
MAX_TILT_COMMAND = math.radians(15.0)

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "theta_x", "theta_y", "omega_x", "omega_y")
STATE_LO = (-3.0, -3.0, -1.0, -3.0, -3.0, -3.0, -0.35, -0.35, -2.8, -2.8)
STATE_HI = (3.0, 3.0, 4.0, 3.0, 3.0, 3.0, 0.35, 0.35, 2.8, 2.8)


def drone(gravity: float = GRAVITY, k_t: float = K_T, p0: float = P0, p1: float = P1,
          q0: float = Q0, max_tilt_command: float = MAX_TILT_COMMAND) -> ControlAffineSystem:
    """The 10D drone as a control-affine system (parameters as in the module docstring)."""
    for label, value in (("gravity", gravity), ("k_t", k_t), ("q0", q0),
                         ("max_tilt_command", max_tilt_command)):
        if not value > 0:
            raise ValueError(f"{label} must be > 0, got {value}")

    def drift(s: torch.Tensor) -> torch.Tensor:
        vx, vy, vz = s[..., 3], s[..., 4], s[..., 5]
        tx, ty, wx, wy = s[..., 6], s[..., 7], s[..., 8], s[..., 9]
        return torch.stack([
            vx, vy, vz,
            gravity * torch.tan(tx), gravity * torch.tan(ty), torch.full_like(vz, -gravity),
            -p1 * tx + wx, -p1 * ty + wy,
            -p0 * tx, -p0 * ty,
        ], dim=-1)

    def control_matrix(s: torch.Tensor) -> torch.Tensor:
        G = torch.zeros(*s.shape, 3, dtype=s.dtype, device=s.device)
        G[..., 8, 0] = q0
        G[..., 9, 1] = q0
        G[..., 5, 2] = k_t
        return G

    return ControlAffineSystem(
        state_dim=10, control_dim=3, drift=drift, control_matrix=control_matrix,
        control_lo=[-max_tilt_command, -max_tilt_command, 0.0],
        control_hi=[max_tilt_command, max_tilt_command, 2.0 * gravity],
        name="drone", state_names=STATE_NAMES,
        control_names=["pitch_command", "roll_command", "thrust"],
        state_lo=STATE_LO, state_hi=STATE_HI,
        constant_control_matrix=True,
        decomposition=[SubsystemSpec("x_vx_thx_wx", (0, 3, 6, 8), (0,)),
                       SubsystemSpec("y_vy_thy_wy", (1, 4, 7, 9), (1,)),
                       SubsystemSpec("z_vz", (2, 5), (2,))])


# ---------------------------------------------------------------------------- the RL task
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
        cost_scale: reward per step is −cost_scale·‖diag(w) x‖ (Euclidean norm of the weighted
            10D state in its physical units; with w = 1, the CLVF's g): with 0.5, −0.75 … −1.7 at
            the start.
        cost_weights: the 10 weights w (state order as ``STATE_NAMES``, each >= 0, not all 0);
            None: all 1. ``[1, 1, 1, 0, 0, 0, 0, 0, 0, 0]`` charges the distance to the landing
            point only, so that moving towards it costs nothing by itself.
        success_bonus, exit_penalty: as for :class:`DubinsEnvSettings`.
    """

    dt: float = 0.01
    max_steps: int = 500
    start_height: tuple[float, float] = (1.5, 3.0)
    start_xy: float = 1.0
    position_tolerance: float = 0.1
    velocity_tolerance: float = 0.2
    cost_scale: float = 0.5
    cost_weights: Optional[tuple[float, ...]] = None
    success_bonus: float = 0.0
    exit_penalty: Optional[float] = None

    def validate(self) -> None:
        """Raise ValueError naming the first bad field and its allowed values."""
        check_number(self, "dt", 0.0, 1.0, lo_open=True)
        if self.cost_weights is not None:
            w = self.cost_weights
            if (isinstance(w, (str, bytes)) or not hasattr(w, "__len__") or len(w) != 10
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               and math.isfinite(v) and v >= 0 for v in w) or not any(w)):
                raise ValueError(f"cost_weights must be None or 10 finite numbers >= 0 (not all "
                                 f"0), one per state {STATE_NAMES}, got {w!r}")
            self.cost_weights = tuple(float(v) for v in w)
        check_integer(self, "max_steps", 1)
        check_pair(self, "start_height", -1.0, 4.0)
        check_number(self, "start_xy", 0.0, 3.0)
        check_number(self, "position_tolerance", 0.0, lo_open=True)
        check_number(self, "velocity_tolerance", 0.0, lo_open=True)
        if self.start_height[0] <= self.position_tolerance:
            raise ValueError(f"start_height lo must be > position_tolerance = "
                             f"{self.position_tolerance} (starts must not be at the goal), "
                             f"got {self.start_height!r}")
        check_reward_fields(self)


class DroneTask(ControlTask):
    """10D drone landing task; observation = the state; cost ℓ = ‖diag(w) x‖ (w = 1 default).

    Args:
        settings: validated :class:`DroneEnvSettings` (None: the defaults).
        system: the model (None: :func:`drone` with its defaults).
    """

    observation_dim = 10

    def __init__(self, settings: Optional[DroneEnvSettings] = None,
                 system: Optional[ControlAffineSystem] = None):
        super().__init__(system if system is not None else drone(),
                         settings if settings is not None else DroneEnvSettings())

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
        w = self.settings.cost_weights
        if w is not None:
            x = x * torch.tensor(w, dtype=x.dtype, device=x.device)
        return torch.linalg.vector_norm(x, dim=-1)

    def success(self, x):
        s = self.settings
        near = torch.linalg.vector_norm(x[..., 0:3], dim=-1) <= s.position_tolerance
        slow = torch.linalg.vector_norm(x[..., 3:6], dim=-1) <= s.velocity_tolerance
        return (near & slow).unsqueeze(-1)

    def distance_to_goal(self, x):
        return torch.linalg.vector_norm(x[..., 0:3], dim=-1)


def make_system() -> SystemDefinition:
    """The drone model with its RL task (DroneTask, settings DroneEnvSettings); its pictures
    show the x–z plane (the other states at the goal: y, velocities, angles and rates 0)."""
    return SystemDefinition(drone(), task=DroneTask, env_settings=DroneEnvSettings,
                            state_slice=StateSlice(axes=(0, 2)), reach_targets=reach_targets)


# ---------------------------------------------------------------------------- reach targets
#: fraction of the success tolerances the per-axis reach targets use (float32 rounding of a
#: state on the product target's corner must not leave the success set)
REACH_TARGET_MARGIN = 0.99


def reach_targets(settings: Optional[DroneEnvSettings] = None) -> dict:
    """Per-subsystem reach targets whose product implies the landing task's success.

    Returns ``{name: {"half_widths": [...], "centre": [...], "control": [...]}}`` in each
    subsystem's state order, (x, vx, θx, ωx), (y, vy, θy, ωy), (z, vz): every axis gets
    |p| ≤ μ·position_tolerance/√3 and |v| ≤ μ·velocity_tolerance/√3 (μ =
    :data:`REACH_TARGET_MARGIN`), so a state with all three axes inside has
    ‖(x, y, z)‖ ≤ position_tolerance and ‖(vx, vy, vz)‖ ≤ velocity_tolerance
    (:meth:`DroneTask.success`). Attitude and rates are left free (None): the holdable set built
    inside the box (``ndclf.grid_solver.reach.holdable_ellipsoid``) bounds them as its
    Lyapunov shape dictates. Centre: the hover, every state 0, held by zero tilt commands and
    thrust u₃ = g/k_T. The subsystems share no states or controls, so with targets they can hold
    the minimum time to the product is exactly the max of theirs.

    Args:
        settings: validated task settings (None: :class:`DroneEnvSettings` defaults); uses
            ``position_tolerance`` (m) and ``velocity_tolerance`` (m/s).
    """
    s = settings if settings is not None else DroneEnvSettings()
    p = REACH_TARGET_MARGIN * float(s.position_tolerance) / math.sqrt(3.0)
    v = REACH_TARGET_MARGIN * float(s.velocity_tolerance) / math.sqrt(3.0)
    tilt = {"half_widths": [p, v, None, None], "centre": [0.0] * 4, "control": [0.0]}
    return {"x_vx_thx_wx": dict(tilt), "y_vy_thy_wy": dict(tilt),
            "z_vz": {"half_widths": [p, v], "centre": [0.0, 0.0],
                     "control": [GRAVITY / K_T]}}
