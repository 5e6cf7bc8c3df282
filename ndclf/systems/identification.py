"""Identify the planar Lunar Lander model from rollouts of Gymnasium's Box2D env by least squares.

Pipeline: :func:`collect_lunar_lander_rollouts` steps ``LunarLanderContinuous-v3`` with a noisy
version of Gymnasium's own heuristic lander (so that episodes last and every engine fires at every
throttle), and records (state, control, next state) in model units; :func:`fit_lunar_lander`
regresses finite differences of the velocities on the model's regressors;
:func:`one_step_errors` measures the fitted model's one-step prediction on held-out rollouts
against a constant-velocity baseline.

Choices and why:

* transitions with a leg or the body touching the ground (at either end of the step, read from
  Box2D's contact list as well as the observation's leg flags, which miss contacts) or ending the
  episode are excluded: contact forces are not in the model;
* finite differences follow Box2D's integrator: each step applies the engine impulse, then
  advances with semi-implicit Euler (v' = v + dt·v̇, p' = p + dt·v'), so (v' − v)/dt is exactly the
  mean acceleration over the step and the regressors are evaluated at the step's start;
* the one-step prediction uses the same semi-implicit Euler step (:func:`semi_implicit_step`);
* the engine dispersion noise is zero-mean, so least squares averages it out; the remaining
  residual is that noise, which no deterministic model removes.

Gymnasium is imported lazily (only the rollout collector needs it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import torch

from ndclf.systems.base import ControlAffineSystem
from ndclf.systems.lunar_lander import (DT, ENV_ID, LunarLanderParams, STATE_NAMES,
                                        action_to_control, lunar_lander, observation_to_state)

# Position-like state rows of the Lunar Lander (x, y, θ) and the velocity rows that drive them.
LANDER_VELOCITY_ROWS = (2, 3, 5)


@dataclass(frozen=True)
class Transitions:
    """One-step transitions in model units.

    Attributes:
        states: ``(N, 6)`` state at the start of each step.
        controls: ``(N, 2)`` control (u₁, u₂) applied during the step.
        next_states: ``(N, 6)`` state at the end of the step.
        episode: ``(N,)`` index of the episode each step comes from.
        contact: ``(N,)`` bool, a leg touched the ground at the start or end, or the step ended the
            episode (excluded from fits and error reports).
    """

    states: np.ndarray
    controls: np.ndarray
    next_states: np.ndarray
    episode: np.ndarray
    contact: np.ndarray

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def free(self) -> "Transitions":
        """The transitions without contact (the ones the model describes)."""
        keep = ~self.contact
        return Transitions(self.states[keep], self.controls[keep], self.next_states[keep],
                           self.episode[keep], self.contact[keep])


def _touching(env) -> bool:
    """Whether the lander body or a leg touches anything, read from Box2D's contact list.

    The observation's leg flags are not enough: each is a boolean cleared by any EndContact, so a
    leg sliding from one terrain edge onto the next reads as airborne while it rests on the ground.
    """
    lander = env.unwrapped
    return any(edge.contact.touching for body in (lander.lander, *lander.legs)
               for edge in body.contacts)


def collect_lunar_lander_rollouts(episodes: int, seed: int = 0, *, noise: float = 0.4,
                                  random_prob: float = 0.15, max_steps: int = 400,
                                  progress: bool = True) -> Transitions:
    """Roll out ``LunarLanderContinuous-v3`` with a perturbed heuristic policy.

    Args:
        episodes: number of episodes; episode k is reset with seed ``seed + k``.
        seed: base seed of the env resets and of the policy noise (same seed, same data).
        noise: standard deviation of the Gaussian noise added to the heuristic's action.
        random_prob: probability of replacing the action by a uniform random one.
        max_steps: cap on steps per episode.
        progress: show a tqdm progress bar.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    import gymnasium as gym
    from gymnasium.envs.box2d.lunar_lander import heuristic
    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    env = gym.make(ENV_ID)
    rows = {"s": [], "u": [], "s2": [], "ep": [], "c": []}
    try:
        for k in tqdm(range(episodes), desc="lunar_lander rollouts", disable=not progress):
            obs, _ = env.reset(seed=seed + k)
            for _ in range(max_steps):
                if rng.random() < random_prob:
                    action = rng.uniform(-1.0, 1.0, size=2)
                else:
                    action = np.clip(heuristic(env, obs) + noise * rng.standard_normal(2), -1, 1)
                touching_before = _touching(env)
                next_obs, _, terminated, truncated, _ = env.step(action.astype(np.float32))
                rows["s"].append(observation_to_state(obs.astype(np.float64)))
                rows["u"].append(action_to_control(action.astype(np.float32).astype(np.float64)))
                rows["s2"].append(observation_to_state(next_obs.astype(np.float64)))
                rows["ep"].append(k)
                rows["c"].append(bool(obs[6] or obs[7] or next_obs[6] or next_obs[7] or terminated
                                      or touching_before or _touching(env)))
                obs = next_obs
                if terminated or truncated:
                    break
    finally:
        env.close()
    return Transitions(np.array(rows["s"]), np.array(rows["u"]), np.array(rows["s2"]),
                       np.array(rows["ep"]), np.array(rows["c"], dtype=bool))


def regressors(states: np.ndarray, controls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear-in-parameters form of the model's accelerations.

    Returns:
        ``A_lin (2N, 3)`` for the unknowns (a₁, a₂, g): rows 2k, 2k+1 give v̇x, v̇y of sample k;
        ``A_ang (N, 3)`` for the unknowns (b₁, b₂, d) of ω̇.
    """
    th, om = states[:, 4], states[:, 5]
    u1, u2 = controls[:, 0], controls[:, 1]
    n = states.shape[0]
    A_lin = np.zeros((2 * n, 3))
    A_lin[0::2, 0], A_lin[0::2, 1] = -u1 * np.sin(th), u2 * np.cos(th)
    A_lin[1::2, 0], A_lin[1::2, 1], A_lin[1::2, 2] = u1 * np.cos(th), u2 * np.sin(th), -1.0
    A_ang = np.stack([u1, u2, om], axis=1)
    return A_lin, A_ang


def fit_lunar_lander(data: Transitions, dt: float = DT) -> LunarLanderParams:
    """Least-squares fit of the effective coefficients on the contact-free transitions of ``data``.

    The targets are (v' − v)/dt for vx, vy (one stacked problem, the two share a₁, a₂) and
    (ω' − ω)/dt for ω; see :func:`regressors`.

    Raises:
        ValueError: fewer than 10 contact-free transitions, or the controls do not excite every
            coefficient (rank-deficient regression).
    """
    return fit_lunar_lander_with_errors(data, dt)[0]


def fit_lunar_lander_with_errors(data: Transitions, dt: float = DT
                                 ) -> tuple[LunarLanderParams, LunarLanderParams]:
    """:func:`fit_lunar_lander` plus each coefficient's ordinary least-squares standard error.

    The standard errors take the residuals as independent with one variance per regression (the
    engine noise actually grows with throttle), so read them as a scale, not an exact interval.

    Returns:
        ``(params, standard_errors)``, the second in the same units as the first.
    """
    free = data.free()
    if len(free) < 10:
        raise ValueError(f"need at least 10 contact-free transitions to fit, got {len(free)}")
    A_lin, A_ang = regressors(free.states, free.controls)
    acc = (free.next_states - free.states) / dt
    b_lin = np.empty(2 * len(free))
    b_lin[0::2], b_lin[1::2] = acc[:, 2], acc[:, 3]
    out, err = [], []
    for A, b, what in ((A_lin, b_lin, "(main_accel, side_accel, gravity)"),
                       (A_ang, acc[:, 5], "(main_ang_accel, side_ang_accel, damping)")):
        coef, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
        if rank < A.shape[1]:
            raise ValueError(f"the data do not determine {what}: regression rank {rank} < "
                             f"{A.shape[1]} (do the rollouts fire every engine?)")
        resid = b - A @ coef
        sigma2 = float(resid @ resid) / max(A.shape[0] - A.shape[1], 1)
        out.extend(float(c) for c in coef)
        err.extend(float(e) for e in np.sqrt(sigma2 * np.diag(np.linalg.inv(A.T @ A))))
    names = ("main_accel", "side_accel", "gravity", "main_ang_accel", "side_ang_accel", "damping")
    return (LunarLanderParams(**dict(zip(names, out))), LunarLanderParams(**dict(zip(names, err))))


def throttle_gains(params: LunarLanderParams, data: Transitions, dt: float = DT,
                   edges: Sequence[float] = (0.5, 2 / 3, 5 / 6, 1.0)) -> dict:
    """Check the action -> control map from data: the engine gains fitted per throttle band.

    With every other coefficient held at ``params``, a₁ is re-fitted on the contact-free steps
    whose main throttle u₁ falls in each band ``[edges[k], edges[k+1]]`` (and likewise a₂, b₂ for
    |u₂|). If the map of :func:`~ndclf.systems.lunar_lander.action_to_control` is right, thrust
    is linear in u and every band gives the same gain; a wrong offset or scale in the map shows
    as a trend across bands.

    Returns:
        ``{"edges": [...], "main_accel": [...], "side_accel": [...], "side_ang_accel": [...]}``
        (``nan`` for a band without samples).
    """
    free = data.free()
    acc = (free.next_states - free.states) / dt
    th, om = free.states[:, 4], free.states[:, 5]
    u1, u2 = free.controls[:, 0], free.controls[:, 1]
    p = params
    # Each target minus the model's other terms, leaving gain × regressor.
    main_x = acc[:, 2] - p.side_accel * u2 * np.cos(th)
    main_y = acc[:, 3] + p.gravity - p.side_accel * u2 * np.sin(th)
    side_x = acc[:, 2] + p.main_accel * u1 * np.sin(th)
    side_y = acc[:, 3] + p.gravity - p.main_accel * u1 * np.cos(th)
    side_w = acc[:, 5] - p.main_ang_accel * u1 - p.damping * om

    def gain(mask, pairs):
        num = sum(float((t[mask] * r[mask]).sum()) for t, r in pairs)
        den = sum(float((r[mask] ** 2).sum()) for _, r in pairs)
        return num / den if den > 0 else float("nan")

    out = {"edges": list(edges), "main_accel": [], "side_accel": [], "side_ang_accel": []}
    for lo, hi in zip(edges[:-1], edges[1:]):
        m1 = (u1 >= lo) & (u1 <= hi)
        m2 = (np.abs(u2) >= lo) & (np.abs(u2) <= hi)
        out["main_accel"].append(gain(m1, [(main_x, -u1 * np.sin(th)), (main_y, u1 * np.cos(th))]))
        out["side_accel"].append(gain(m2, [(side_x, u2 * np.cos(th)), (side_y, u2 * np.sin(th))]))
        out["side_ang_accel"].append(gain(m2, [(side_w, u2)]))
    return out


def semi_implicit_step(system: ControlAffineSystem, x: torch.Tensor, u: torch.Tensor, dt: float,
                       velocity_rows: Sequence[int] = LANDER_VELOCITY_ROWS) -> torch.Tensor:
    """One semi-implicit Euler step: velocity rows first, then the others with the new velocities.

    Args:
        system: the model; x: states ``(..., n)``; u: controls ``(..., m)``; dt: step in s.
        velocity_rows: the state rows advanced first (default: the Lunar Lander's vx, vy, ω).

    Returns:
        Next states ``(..., n)``.
    """
    vel = list(velocity_rows)
    f = system.dynamics(x, u)
    mid = x.clone()
    mid[..., vel] = x[..., vel] + dt * f[..., vel]
    f_mid = system.dynamics(mid, u)
    out = x + dt * f_mid
    out[..., vel] = mid[..., vel]
    return out


def constant_velocity_step(x: torch.Tensor, dt: float) -> torch.Tensor:
    """Baseline one-step prediction for (x, y, vx, vy, θ, ω): velocities kept, positions
    advanced."""
    out = x.clone()
    out[..., [0, 1, 4]] = x[..., [0, 1, 4]] + dt * x[..., [2, 3, 5]]
    return out


def one_step_errors(params: LunarLanderParams, data: Transitions, dt: float = DT) -> dict:
    """Per-component RMSE of the one-step prediction on the contact-free transitions of ``data``.

    Returns:
        ``{"model": {name: rmse}, "constant_velocity": {name: rmse}, "transitions": N}``, RMSE in
        the state's units (m, m/s, rad, rad/s) over one env step of ``dt`` s.
    """
    free = data.free()
    system = lunar_lander(params)
    x = torch.as_tensor(free.states, dtype=torch.float64)
    u = torch.as_tensor(free.controls, dtype=torch.float64)
    target = torch.as_tensor(free.next_states, dtype=torch.float64)
    preds = {"model": semi_implicit_step(system, x, u, dt),
             "constant_velocity": constant_velocity_step(x, dt)}
    report = {}
    for label, pred in preds.items():
        rmse = ((pred - target) ** 2).mean(0).sqrt()
        report[label] = {name: float(v) for name, v in zip(STATE_NAMES, rmse)}
    report["transitions"] = len(free)
    return report


def simulate_transitions(params: LunarLanderParams, count: int, seed: int = 0, dt: float = DT,
                         accel_noise: float = 0.0, lo: Optional[Sequence[float]] = None,
                         hi: Optional[Sequence[float]] = None) -> Transitions:
    """Transitions generated by the model itself (for checking the fit): random states of the box,
    random realisable controls, one semi-implicit step, optional Gaussian acceleration noise
    (standard deviation ``accel_noise`` in m/s² and rad/s², applied to the velocity rows)."""
    system = lunar_lander(params)
    gen = torch.Generator().manual_seed(seed)
    lo_t = system.state_lo if lo is None else torch.as_tensor(lo, dtype=torch.float64)
    hi_t = system.state_hi if hi is None else torch.as_tensor(hi, dtype=torch.float64)
    x = lo_t + torch.rand(count, 6, generator=gen, dtype=torch.float64) * (hi_t - lo_t)
    a = 2 * torch.rand(count, 2, generator=gen, dtype=torch.float64) - 1
    u = action_to_control(a)
    x2 = semi_implicit_step(system, x, u, dt)
    if accel_noise > 0:
        kick = accel_noise * dt * torch.randn(count, 3, generator=gen, dtype=torch.float64)
        x2[:, list(LANDER_VELOCITY_ROWS)] += kick
        x2[:, [0, 1, 4]] += dt * kick
    return Transitions(x.numpy(), u.numpy(), x2.numpy(), np.zeros(count, dtype=int),
                       np.zeros(count, dtype=bool))


def identify_lunar_lander(train_episodes: int = 100, test_episodes: int = 50, seed: int = 0,
                          progress: bool = True) -> dict:
    """Collect training and held-out rollouts, fit, and report coefficients and one-step errors.

    Held-out episodes use reset seeds ``seed + 10_000 + k`` (disjoint from the training seeds)
    and a different policy-noise stream.

    Returns:
        A JSON-ready dict: ``params`` (fitted), ``params_stderr``, ``physics_params``
        (first-principles reference), ``paper_parameters``, ``errors`` (held-out RMSE of the fitted
        model, of the physics model and of the constant-velocity baseline), ``throttle_gains``
        (:func:`throttle_gains` on the training data), transition counts, the settings used, and the
        0.5 % / 99.5 % percentiles of the contact-free states (the basis of the state box).
    """
    from ndclf.systems.lunar_lander import PHYSICS_PARAMS, paper_parameters

    train = collect_lunar_lander_rollouts(train_episodes, seed, progress=progress)
    test = collect_lunar_lander_rollouts(test_episodes, seed + 10_000, progress=progress)
    params, stderr = fit_lunar_lander_with_errors(train)
    fitted = one_step_errors(params, test)
    physics = one_step_errors(PHYSICS_PARAMS, test)
    train_err = one_step_errors(params, train)
    bands = throttle_gains(params, train)
    seen = np.concatenate([train.free().states, test.free().states])
    lo, hi = np.percentile(seen, [0.5, 99.5], axis=0)
    return {
        "env": ENV_ID, "dt": DT, "seed": seed,
        "train_episodes": train_episodes, "test_episodes": test_episodes,
        "train_transitions": len(train), "train_contact_free": len(train.free()),
        "test_transitions": len(test), "test_contact_free": len(test.free()),
        "params": params.to_dict(), "params_stderr": stderr.to_dict(),
        "physics_params": PHYSICS_PARAMS.to_dict(),
        "paper_parameters": paper_parameters(params),
        "errors": {"fitted_model": fitted["model"], "physics_model": physics["model"],
                   "constant_velocity": fitted["constant_velocity"],
                   "fitted_model_train": train_err["model"]},
        "throttle_gains": bands,
        "state_percentile_0.5": dict(zip(STATE_NAMES, lo.tolist())),
        "state_percentile_99.5": dict(zip(STATE_NAMES, hi.tolist())),
    }
