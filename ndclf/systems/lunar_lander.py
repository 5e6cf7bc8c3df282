"""Planar Lunar Lander (paper §V.B) and the map from Gymnasium's ``LunarLanderContinuous-v3``.

State (x, y, vx, vy, θ, ω), physical units of the Box2D world:

* x: horizontal position of the lander body's centre of mass relative to the pad centre, m
  (+ right);
* y: height of the centre of mass above the height it has when the lander rests level on the pad
  (the observation's zero), m (+ up);
* vx, vy: velocity of the centre of mass, m/s (Box2D reports the centre of mass's velocity but the
  body origin's position; the origin sits 0.1013 m below the centre of mass in the body frame,
  and using the origin would add ω × 0.1 m to ẋ, ẏ: converting to the centre of mass makes
  ẋ = vx hold to 1e-6 m per step on real rollouts instead of 5e-4 m);
* θ: body angle in rad, Box2D convention: counter-clockwise positive, so θ > 0 tilts the top of
  the lander to the *left* (towards −x) and points the main engine's thrust towards −x;
* ω = θ̇ in rad/s (counter-clockwise positive).

Controls: u₁ ∈ [0, 1] is the main-engine throttle as a fraction of full power; u₂ ∈ [−1, 1] the
signed side-engine throttle, u₂ > 0 pushing the lander towards its own +x axis (the env's
``action[1] > 0.5``), u₂ < 0 towards −x. Model (the paper's form, with effective coefficients):

    ẋ = vx,  ẏ = vy,  θ̇ = ω,
    v̇x = −a₁ u₁ sin θ + a₂ u₂ cos θ,
    v̇y = −g + a₁ u₁ cos θ + a₂ u₂ sin θ,
    ω̇ = b₁ u₁ + b₂ u₂ + d ω.

Relation to the paper's m, ℓ₁, ℓ₂, D, I: only ratios are identifiable from motion, so we fit
a₁ = F₁/m and a₂ = F₂/m (m/s² at full throttle; the paper's single 1/m assumes both engines have
the same full-throttle force, which Gymnasium's do not: 13 vs 0.6 impulse units),
b₁ = ℓ₁/I, b₂ = ℓ₂/I (rad/s² at full throttle) and d = D/I (1/s). :func:`paper_parameters`
converts them back with m and I fixed to the Box2D body's mass and inertia.

Gymnasium's action a ∈ [−1, 1]² acts as follows (read from gymnasium/envs/box2d/lunar_lander.py):
the main engine is off for a₀ ≤ 0 and at throttle (clip(a₀, 0, 1) + 1)/2 ∈ [0.5, 1] otherwise; the
side engines fire only for |a₁| > 0.5, at throttle clip(|a₁|, 0.5, 1), on the side sign(a₁) picks.
So the realisable controls are u₁ ∈ {0} ∪ [0.5, 1] and u₂ ∈ [−1, −0.5] ∪ {0} ∪ [0.5, 1]:
:func:`action_to_control` is that map exactly and :func:`control_to_action` its inverse on the
realisable set (rounding a control in a dead zone to the nearest realisable one). Each engine
impulse also carries a uniform random "dispersion" (about ±50 % of the main engine's lever arm,
±25 % of the side engine's), which the model treats as zero-mean noise.

The observation (:func:`observation_to_state`): with SCALE = 30 px/m, VIEWPORT 600 × 400 px and
FPS = 50, the world is W = 20 m wide and H = 13.33 m high; the pad is centred at W/2 at height
H/4, and the observation's zero height is H/4 + LEG_DOWN/SCALE = H/4 + 0.6 m. Hence
x = 10·o₀, y = (20/3)·o₁, vx = 5·o₂, vy = 7.5·o₃, θ = o₄, ω = 2.5·o₅ (o₆, o₇ are the leg-contact
flags, not part of the state), followed by the centre-of-mass shift x −= c sin θ,
y += c (cos θ − 1) with c = :data:`BOX2D_COM_OFFSET`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch

from ndclf.systems.base import ControlAffineSystem, SubsystemSpec
from ndclf.systems.definition import StateSlice, SystemDefinition
from ndclf.validation import check_flag, check_integer, check_number

# --- Gymnasium LunarLander constants (gymnasium 1.4.0, envs/box2d/lunar_lander.py) -------------
ENV_ID = "LunarLanderContinuous-v3"
FPS = 50
DT = 1.0 / FPS  # s, one env step
SCALE = 30.0  # px per m
VIEWPORT_W, VIEWPORT_H = 600, 400  # px
LEG_DOWN = 18  # px
WORLD_W = VIEWPORT_W / SCALE  # 20 m
WORLD_H = VIEWPORT_H / SCALE  # 13.33 m
HELIPAD_Y = WORLD_H / 4  # m
BOX2D_MASS = 4.816666603088379  # kg, lander body (density 5 × polygon area), without legs
BOX2D_INERTIA = 0.8333148956298828  # kg m², lander body about its origin, without legs
# m, lander body's centre of mass above its origin (body frame)
BOX2D_COM_OFFSET = 0.10130719095468521

# Observation component o_i = state_i / OBS_TO_STATE[i] (see module docstring).
OBS_TO_STATE = (
    WORLD_W / 2,  # x: (pos.x − W/2) / (W/2)
    WORLD_H / 2,  # y: (pos.y − (H/4 + LEG_DOWN/SCALE)) / (H/2)
    FPS / (WORLD_W / 2),  # vx: vel.x · (W/2) / FPS
    FPS / (WORLD_H / 2),  # vy: vel.y · (H/2) / FPS
    1.0,  # θ: angle (rad)
    FPS / 20.0,  # ω: 20 · angularVelocity / FPS
)

STATE_NAMES = ("x", "y", "vx", "vy", "theta", "omega")
CONTROL_NAMES = ("main_throttle", "side_throttle")

# State box for grids and sampling. The pad spans x ∈ [−2, 2] m, the env ends an episode at
# |x| ≥ 10 m, and episodes start at y ≈ 9.4 m with |v| ≲ 4 m/s from the random initial push. The
# 0.5 % / 99.5 % percentiles of the contact-free states in `ndclf identify lunar_lander`'s
# rollouts (a noisy heuristic lander) are x ∈ [−7.9, 8.6], y ∈ [−0.5, 10.1], vx ∈ [−3.7, 5.1],
# vy ∈ [−8.1, 2.5], θ ∈ [−0.40, 0.35], ω ∈ [−0.76, 0.87]. The box covers those, with a margin on
# θ and ω for the larger tilts of an exploring RL policy; with 41 points per axis its spacings
# are 0.4 m, 0.3 m, 0.25 m/s, 0.3 m/s, 0.05 rad, 0.1 rad/s (one step of full side thrust changes
# ω by 0.1 rad/s).
STATE_LO = (-8.0, -1.0, -5.0, -8.0, -1.0, -2.0)
STATE_HI = (8.0, 11.0, 5.0, 4.0, 1.0, 2.0)


@dataclass(frozen=True)
class LunarLanderParams:
    """Effective coefficients of the planar model (see the module docstring for the equations).

    Attributes:
        main_accel: a₁, acceleration along the body's up axis at u₁ = 1, m/s².
        side_accel: a₂, acceleration along the body's x axis at u₂ = 1, m/s².
        gravity: g, m/s² (Gymnasium's default world gravity is 10).
        main_ang_accel: b₁ = ℓ₁/I, angular acceleration at u₁ = 1, rad/s².
        side_ang_accel: b₂ = ℓ₂/I, angular acceleration at u₂ = 1, rad/s² (negative: pushing
            towards +x from above the centre of mass turns the lander clockwise).
        damping: d = D/I, 1/s (ω̇ = … + d ω; Box2D applies no damping, so d ≈ 0).
    """

    main_accel: float
    side_accel: float
    gravity: float
    main_ang_accel: float
    side_ang_accel: float
    damping: float

    def to_dict(self) -> dict:
        """The coefficients as a plain dict (for JSON reports)."""
        return asdict(self)


# First-principles values from the env's source: impulse per step / (mass × dt), with the legs'
# mass (2 × 0.0711 kg) added and the side lever arm 14/30 m − 0.10 m (centre of mass offset),
# inertia ≈ 0.90 kg m² with the legs. Used as the starting reference the identification is
# compared against.
PHYSICS_PARAMS = LunarLanderParams(
    main_accel=13.0 * (4 / SCALE) * FPS / (BOX2D_MASS + 2 * 0.0711),
    side_accel=0.6 * (12 / SCALE) * FPS / (BOX2D_MASS + 2 * 0.0711),
    gravity=10.0,
    main_ang_accel=0.0,
    side_ang_accel=-0.6 * (12 / SCALE) * FPS * (14 / SCALE - 0.1013) / 0.90,
    damping=0.0,
)

# Identified by least squares from Box2D rollouts: regenerate with `ndclf identify lunar_lander`
# (defaults: 100 training episodes, 50 held out, seed 0; gymnasium 1.4.0, box2d 2.3.10). That run
# gave, ± OLS standard error: a₁ = 17.518 ± 0.054, a₂ = 2.533 ± 0.044, g = 9.999 ± 0.037,
# b₁ = 0.006 ± 0.009, b₂ = −4.998 ± 0.012, d = −0.025 ± 0.021. b₁ and d are zero within noise, as
# the source predicts: the main-engine impulse points from its application point through the
# body origin, a line that (without dispersion) also holds the centre of mass, and Box2D applies
# no damping. a₂ is 5 % above the rigid-body estimate, probably because the legs hang on motor
# joints rather than rigidly (not investigated). The gains fitted per throttle band agree within
# 1 % (a₁) and 6 % (a₂), which supports the action -> control map. Held-out one-step RMSE over 6255
# contact-free steps of 0.02 s (constant-velocity baseline in brackets): x 7.7e-4 m (1.3e-3),
# y 1.4e-3 m (3.3e-3), vx 0.038 m/s (0.063), vy 0.069 m/s (0.167), θ 3.0e-4 rad (1.1e-3),
# ω 0.015 rad/s (0.055). What remains is the engines' random dispersion (zero-mean impulse noise),
# which no deterministic model removes.
IDENTIFIED_PARAMS = LunarLanderParams(
    main_accel=17.517907381447905,
    side_accel=2.533211148147668,
    gravity=9.998536297378507,
    main_ang_accel=0.005720782478849099,
    side_ang_accel=-4.998323466973478,
    damping=-0.02526041054158077,
)


def lunar_lander(params: LunarLanderParams = IDENTIFIED_PARAMS) -> ControlAffineSystem:
    """The planar Lunar Lander as a control-affine system.

    Args:
        params: effective coefficients (default: the identified ones, :data:`IDENTIFIED_PARAMS`).

    Returns:
        A 6-state, 2-control system named ``"lunar_lander"`` with the state box
        :data:`STATE_LO`/:data:`STATE_HI`, goal at the origin (resting on the pad centre, level,
        at rest) and the paper's decomposition (x, vx, θ, ω) + (y, vy, θ, ω), both using u₁, u₂.
    """
    if not isinstance(params, LunarLanderParams):
        raise TypeError(f"params must be a LunarLanderParams, got {type(params).__name__}")
    for label in ("main_accel", "side_accel", "gravity"):
        value = getattr(params, label)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"params.{label} must be a finite number > 0, got {value}")
    p = params

    def drift(s: torch.Tensor) -> torch.Tensor:
        vx, vy, omega = s[..., 2], s[..., 3], s[..., 5]
        zero = torch.zeros_like(vx)
        return torch.stack([vx, vy, zero, zero - p.gravity, omega, p.damping * omega], dim=-1)

    def control_matrix(s: torch.Tensor) -> torch.Tensor:
        theta = s[..., 4]
        c, sn = torch.cos(theta), torch.sin(theta)
        G = torch.zeros(*s.shape, 2, dtype=s.dtype, device=s.device)
        G[..., 2, 0] = -p.main_accel * sn
        G[..., 2, 1] = p.side_accel * c
        G[..., 3, 0] = p.main_accel * c
        G[..., 3, 1] = p.side_accel * sn
        G[..., 5, 0] = p.main_ang_accel
        G[..., 5, 1] = p.side_ang_accel
        return G

    return ControlAffineSystem(
        state_dim=6, control_dim=2, drift=drift, control_matrix=control_matrix,
        control_lo=[0.0, -1.0], control_hi=[1.0, 1.0], name="lunar_lander",
        state_names=STATE_NAMES, control_names=CONTROL_NAMES,
        state_lo=STATE_LO, state_hi=STATE_HI,
        decomposition=[SubsystemSpec("x_vx_theta_omega", (0, 2, 4, 5), (0, 1)),
                       SubsystemSpec("y_vy_theta_omega", (1, 3, 4, 5), (0, 1))])


# --------------------------------------------------------------------------- the RL env's settings
PAD_HALF_WIDTH = 2.0  # m: Gymnasium's pad spans chunk_x[4] .. chunk_x[6] = 8 .. 12 m, centre 10 m


@dataclass
class LunarLanderEnvSettings:
    """Settings of the Lunar Lander env (the config's ``rl.env``; the success criterion, the env's
    own task otherwise; the env is :func:`ndclf.rl.lunar_lander_env.make_lunar_lander_env`).

    Attributes:
        max_steps: Gymnasium time limit in steps (its default is 1000; 50 steps = 1 s).
        success_speed: largest speed ‖(vx, vy)‖ for ``landed``, m/s (a diagnostic: the
            ``success`` flag is the env's own at-rest landing, see
            :mod:`ndclf.rl.lunar_lander_env`).
        success_angular_speed: largest |ω| for ``landed``, rad/s (diagnostic, as above).
        pad_half_width: largest |x| of a successful landing, m (the pad is 2 m either side).
        enable_wind: Gymnasium's wind and turbulence (off in the paper's setting).
    """

    max_steps: int = 1000
    success_speed: float = 0.1
    success_angular_speed: float = 0.1
    pad_half_width: float = PAD_HALF_WIDTH
    enable_wind: bool = False

    def validate(self) -> None:
        """Raise ValueError naming the first bad field and its allowed values."""
        check_integer(self, "max_steps", 1)
        check_number(self, "success_speed", 0.0, lo_open=True)
        check_number(self, "success_angular_speed", 0.0, lo_open=True)
        check_number(self, "pad_half_width", 0.0, lo_open=True)
        check_flag(self, "enable_wind")


def make_system() -> SystemDefinition:
    """The Lunar Lander model with the identified coefficients, for the registry. Its RL env is
    Gymnasium's Box2D one (``ndclf.rl.lunar_lander_env.make_lunar_lander_env``, named by its
    import path so that this file stays free of torchrl), one step :data:`DT` s, actions mapped
    by Gymnasium's rule (:func:`control_to_action` is its inverse); reach targets
    :func:`reach_targets`; its engine mapping :func:`applied_control` (the sampled-data solve
    and the lookahead use realisable controls only); pictures show the x–y plane (the other
    states at the goal: at rest, level)."""
    return SystemDefinition(lunar_lander(), env_settings=LunarLanderEnvSettings,
                            state_slice=StateSlice(axes=(0, 1)),
                            env_factory="ndclf.rl.lunar_lander_env:make_lunar_lander_env",
                            control_to_action=control_to_action, env_dt=DT,
                            reach_targets=reach_targets, applied_control=applied_control)


def paper_parameters(params: LunarLanderParams = IDENTIFIED_PARAMS, mass: float = BOX2D_MASS,
                     inertia: float = BOX2D_INERTIA) -> dict:
    """The paper's m, ℓ₁, ℓ₂, D, I, g for given effective coefficients.

    The paper's v̇ = u/m has one mass for both engines; with unit-throttle controls that forces the
    two engines to the same full-throttle force, which Gymnasium's lack. We therefore report the
    full-throttle forces F₁ = m a₁, F₂ = m a₂ (N) beside m, with u_i scaled by F_i, and
    ℓ_i = I b_i / F_i (m, lever arms), D = I d (N m s). ``mass`` and ``inertia`` fix the units
    (default: the Box2D lander body's).
    """
    F1, F2 = mass * params.main_accel, mass * params.side_accel
    return {"m": mass, "I": inertia, "g": params.gravity, "F1": F1, "F2": F2,
            "l1": inertia * params.main_ang_accel / F1, "l2": inertia * params.side_ang_accel / F2,
            "D": inertia * params.damping}


# -------------------------------------------------------------------------- observation/action maps
#: the torch scale tensors of :func:`_scale_like`, one per (values, dtype, device): built once,
#: not at every env step (the Lunar Lander transform converts each observation); read only
_SCALES: dict = {}


def _scale_like(x, values):
    if isinstance(x, torch.Tensor):
        dtype = x.dtype if x.is_floating_point() else torch.float64
        key = (values, dtype, x.device)
        scale = _SCALES.get(key)
        if scale is None:
            scale = _SCALES[key] = torch.tensor(values, dtype=dtype, device=x.device)
        return scale
    return np.asarray(values, dtype=np.float64)


def _check_last_dim(name: str, x, allowed: tuple[int, ...]) -> None:
    if not isinstance(x, (torch.Tensor, np.ndarray)):
        raise TypeError(f"{name} must be a torch.Tensor or numpy array, got {type(x).__name__}")
    if x.ndim < 1 or x.shape[-1] not in allowed:
        raise ValueError(f"{name} must have shape (..., {' or '.join(map(str, allowed))}), "
                         f"got {tuple(x.shape)}")


def observation_to_state(obs):
    """Gymnasium observation ``(..., 8)`` (or its first 6 entries) -> model state ``(..., 6)``.

    Works on numpy arrays (returns float64) and torch tensors (keeps a floating dtype). The leg
    contact flags are dropped; θ is not wrapped (Box2D's angle accumulates; a lander that has
    turned past ±π has crashed long before).
    """
    _check_last_dim("obs", obs, (6, 8))
    state = obs[..., :6] * _scale_like(obs, OBS_TO_STATE)
    return _shift_origin_to_com(state, +1.0)


def state_to_observation(state):
    """Model state ``(..., 6)`` -> the first 6 observation entries ``(..., 6)`` (inverse map)."""
    _check_last_dim("state", state, (6,))
    return _shift_origin_to_com(state, -1.0) / _scale_like(state, OBS_TO_STATE)


def _shift_origin_to_com(state, sign: float):
    """Move (x, y) between the body origin (sign −1 result) and the centre of mass (sign +1)."""
    lib = torch if isinstance(state, torch.Tensor) else np
    theta = state[..., 4]
    out = state.clone() if lib is torch else np.array(state, dtype=np.float64, copy=True)
    out[..., 0] = state[..., 0] - sign * BOX2D_COM_OFFSET * lib.sin(theta)
    out[..., 1] = state[..., 1] + sign * BOX2D_COM_OFFSET * (lib.cos(theta) - 1.0)
    return out


def action_to_control(action):
    """Env action ``(..., 2)`` in [−1, 1]² -> the controls (u₁, u₂) the env applies, ``(..., 2)``.

    u₁ = 0 if a₀ ≤ 0 else (clip(a₀, 0, 1) + 1)/2; u₂ = 0 if |a₁| ≤ 0.5 else
    sign(a₁)·clip(|a₁|, 0.5, 1). Actions are first clipped to [−1, 1] as the env does.
    """
    _check_last_dim("action", action, (2,))
    if isinstance(action, torch.Tensor):
        a = action.to(torch.float64 if not action.is_floating_point()
                      else action.dtype).clamp(-1, 1)
        a0, a1 = a[..., 0], a[..., 1]
        u1 = torch.where(a0 > 0, (a0.clamp(0, 1) + 1) / 2, torch.zeros_like(a0))
        u2 = torch.where(a1.abs() > 0.5, torch.sign(a1) * a1.abs().clamp(0.5, 1),
                         torch.zeros_like(a1))
        return torch.stack([u1, u2], dim=-1)
    a = np.clip(np.asarray(action, dtype=np.float64), -1, 1)
    a0, a1 = a[..., 0], a[..., 1]
    u1 = np.where(a0 > 0, (np.clip(a0, 0, 1) + 1) / 2, 0.0)
    u2 = np.where(np.abs(a1) > 0.5, np.sign(a1) * np.clip(np.abs(a1), 0.5, 1), 0.0)
    return np.stack([u1, u2], axis=-1)


# An action just above the env's engine thresholds (0 for the main engine, 0.5 for the side
# engines): representable in float32, so the env sees the engine on at its lowest throttle.
_ON_MARGIN = 1e-6


def control_to_action(control):
    """Controls ``(..., 2)`` -> an env action ``(..., 2)`` whose applied control is the nearest
    realisable one (exact for u₁ ∈ {0} ∪ [0.5, 1], u₂ ∈ [−1, −0.5] ∪ {0} ∪ [0.5, 1]).

    Dead zones round to the nearer end: u₁ < 0.25 -> engine off, 0.25 ≤ u₁ < 0.5 -> half throttle;
    |u₂| < 0.25 -> off, 0.25 ≤ |u₂| < 0.5 -> half throttle on that side. Controls are clipped to
    the box first.
    """
    _check_last_dim("control", control, (2,))
    lib = torch if isinstance(control, torch.Tensor) else np
    if lib is torch:
        u = control.to(torch.float64 if not control.is_floating_point() else control.dtype)
        u1, u2 = u[..., 0].clamp(0, 1), u[..., 1].clamp(-1, 1)
        where, absf, sign, full = torch.where, torch.abs, torch.sign, torch.full_like
    else:
        u = np.asarray(control, dtype=np.float64)
        u1, u2 = np.clip(u[..., 0], 0, 1), np.clip(u[..., 1], -1, 1)
        where, absf, sign = np.where, np.abs, np.sign
        full = np.full_like
    a0 = where(u1 >= 0.5, 2 * u1 - 1, where(u1 >= 0.25, full(u1, _ON_MARGIN), full(u1, -1.0)))
    m2 = absf(u2)
    a1 = where(m2 >= 0.5, u2, where(m2 >= 0.25, sign(u2) * (0.5 + _ON_MARGIN), full(u2, 0.0)))
    a0 = where(u1 == 0.5, full(u1, _ON_MARGIN), a0)
    a1 = where(m2 == 0.5, sign(u2) * (0.5 + _ON_MARGIN), a1)
    return lib.stack([a0, a1], -1) if lib is torch else np.stack([a0, a1], axis=-1)


def applied_control(control):
    """Controls ``(..., 2)`` -> the controls the env applies when asked for them through
    :func:`control_to_action` (Gymnasium's engine mapping: dead zones rounded to the nearer
    realisable throttle), ``(..., 2)``; the identity on u₁ ∈ {0} ∪ [0.5, 1],
    u₂ ∈ [−1, −0.5] ∪ {0} ∪ [0.5, 1]."""
    return action_to_control(control_to_action(control))


# --------------------------------------------------------------------------- reach targets
#: the gentle touchdown the reach targets ask for (see :func:`reach_targets`): height above the
#: rest height, m; speed per axis, m/s; tilt, rad; turn rate, rad/s. Chosen, not measured against
#: Box2D: a lander this low, slow and level drops onto its legs (0.6 m springs) without touching
#: the ground with its body and comes to rest. Smaller sets fall inside one grid cell (the 4D
#: grids' spacings are 0.5 m, 0.5 m/s, 0.1 rad, 0.2 rad/s), where the reach front does not start.
LANDING_HEIGHT = 0.3
LANDING_SPEED = 0.5
LANDING_TILT = 0.2
LANDING_SPIN = 0.5


def hover_equilibrium(params: LunarLanderParams = IDENTIFIED_PARAMS) -> tuple[float, float, float]:
    """``(θ*, u₁*, u₂*)``: the hover of the model, v̇x = v̇y = ω̇ = 0 at ω = 0 (rad, throttles).

    ω̇ = b₁u₁ + b₂u₂ = 0 gives u₂ = κu₁ with κ = −b₁/b₂; v̇x = 0 then gives tan θ* = a₂κ/a₁, and
    v̇y = 0 gives u₁* = g/(a₁ cos θ* + a₂κ sin θ*). With the identified b₁ ≈ 0.006 (zero within
    noise) θ* = 1.7e-4 rad and u₂* = 6.5e-4: the hover is level to within a hundredth of a
    degree, but only this point is an exact equilibrium of the model.
    """
    p = params
    kappa = -p.main_ang_accel / p.side_ang_accel
    theta = math.atan2(p.side_accel * kappa, p.main_accel)
    u1 = p.gravity / (p.main_accel * math.cos(theta) + p.side_accel * kappa * math.sin(theta))
    return theta, u1, kappa * u1


def reach_targets(settings, params: LunarLanderParams = IDENTIFIED_PARAMS) -> dict:
    """Reach targets of the two subsystems, consistent with the env's success (at rest on the
    pad): ``{name: {"half_widths": [...], "centre": [...], "control": [u₁, u₂]}}``, in the
    subsystem's state order (x, vx, θ, ω) and (y, vy, θ, ω).

    Both are boxes of half-widths around the hover (:func:`hover_equilibrium`), inside which
    ``ndclf.grid_solver.reach.holdable_ellipsoid`` builds the set each subsystem can hold:
    |x| ≤ pad_half_width/2 (the body over the pad's middle half, its feet 0.67 m either side on
    the pad), |y| ≤ :data:`LANDING_HEIGHT`, |vx|, |vy| ≤ :data:`LANDING_SPEED`,
    |θ| ≤ :data:`LANDING_TILT`, |ω| ≤ :data:`LANDING_SPIN`: a gentle touchdown over the pad, not
    a guarantee of Box2D's at-rest flag. The model has no ground, so "landed" is "hovering at the
    rest height"; the subsystems share θ, ω and both controls, so the max of their times to
    reach is a lower bound of the time to the product.

    Args:
        settings: validated :class:`LunarLanderEnvSettings` (uses ``pad_half_width``, m).
        params: the model coefficients (the equilibrium's).
    """
    theta, u1, u2 = hover_equilibrium(params)
    centre = [0.0, 0.0, theta, 0.0]
    return {
        "x_vx_theta_omega": {"half_widths": [0.5 * float(settings.pad_half_width), LANDING_SPEED,
                                             LANDING_TILT, LANDING_SPIN],
                             "centre": centre, "control": [u1, u2]},
        "y_vy_theta_omega": {"half_widths": [LANDING_HEIGHT, LANDING_SPEED, LANDING_TILT,
                                             LANDING_SPIN],
                             "centre": centre, "control": [u1, u2]},
    }
