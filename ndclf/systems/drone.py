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
linear system driven by u with transfer functions 10/(s² + 8s + 10) to θ and 10(s + 8)/(s² + 8s + 10)
to ω, whose impulse responses are positive (real poles −4 ± √6), so from rest |θ| ≤ |u|max =
0.262 rad and |ω| ≤ 8·|u|max = 2.09 rad/s for any admissible control; the box adds a third
for starts that are not at rest. The angles are not periodic (the model is only valid near level).

Decomposition (no shared states or controls): (x, vx, θx, ωx) with u₁, (y, vy, θy, ωy) with u₂,
(z, vz) with u₃.
"""

from __future__ import annotations

import math

import torch

from ndclf.systems.base import ControlAffineSystem, SubsystemSpec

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
