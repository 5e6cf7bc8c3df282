"""The one-step lookahead controller of any W: u = argmin over control samples of W(F_Δ(x, u)).

F_Δ is the env's own step map (:func:`ndclf.systems.integration.held_step`: RK4 over one control
period with the control held), so this is the controller consistent with a sampled-data value:
for W = T_Δ (:mod:`ndclf.grid_solver.sampled`) it is the optimal policy of the task the agent
faces. For any other W it is W's sampled-data greedy, which, unlike the continuous greedy
(bang-bang on ∇W·G), knows the period it acts at.

Termination is the task's: a sample whose landing state meets the task's success scores −∞ (it
ends the episode at once), one that leaves the state box scores +∞ (a failure). Ties (common for
W = maxᵢ Wᵢ, where only the slowest subsystem matters) are broken by the sum of the components
when W has ``subsystem_values``, so every subsystem keeps descending, then by the first sample.

A system whose env is external (Lunar Lander: Gymnasium's Box2D env) has no step map of ndclf's
own. :func:`model_lookahead` is then the *model-based* lookahead: the one-step predictor is the
identified model's F_Δ (the same ``held_step`` at the env's period), the real env is only
evaluated on. The model cannot predict the env's success (Lunar Lander's has no ground, so no
landing): a landing state counts as a success (−∞) only in a set the caller gives (for a time to
reach, its own targets, where W is 0 by construction), as a failure (+∞) when it leaves the
model's state box; the samples are ordered by effort, so a tie goes to the least fuel.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import torch

Tensor = torch.Tensor


def lookahead_scores(W: Callable[[Tensor], Tensor], step: Callable[[Tensor, Tensor], Tensor],
                     x: Tensor, controls: Tensor,
                     success: Optional[Callable[[Tensor], Tensor]] = None,
                     failure: Optional[Callable[[Tensor], Tensor]] = None,
                     chunk: int = 1 << 17) -> tuple[Tensor, Optional[Tensor]]:
    """W at every landing state, ``(B, K)``, and the tie-break key (sum of W's components) or None.

    Args:
        W: ``(N, n) -> (N,)``. step: F_Δ, ``(N, n), (N, m) -> (N, n)``.
        x: states ``(B, n)``; controls: samples ``(K, m)`` in physical units.
        success, failure: ``(N, n) -> bool (N,)`` or ``(N, 1)`` (the task's); None: never.
        chunk: landing states per call of W.
    """
    B, K = x.shape[0], controls.shape[0]
    xs = x.unsqueeze(1).expand(B, K, x.shape[1]).reshape(B * K, -1)
    us = controls.to(x).unsqueeze(0).expand(B, K, controls.shape[1]).reshape(B * K, -1)
    y = step(xs, us)
    parts = hasattr(W, "subsystem_values")
    score = torch.empty(B * K, dtype=torch.float64, device=x.device)
    key = torch.empty(B * K, dtype=torch.float64, device=x.device) if parts else None
    for a in range(0, B * K, chunk):
        ya = y[a:a + chunk]
        if parts:
            v = W.subsystem_values(ya).to(torch.float64)
            key[a:a + chunk] = v.sum(0)
        score[a:a + chunk] = W(ya).to(torch.float64).reshape(-1)
    if success is not None:
        score = torch.where(success(y).reshape(-1).to(torch.bool),
                            torch.full_like(score, -math.inf), score)
    if failure is not None:
        score = torch.where(failure(y).reshape(-1).to(torch.bool),
                            torch.full_like(score, math.inf), score)
    return score.reshape(B, K), (None if key is None else key.reshape(B, K))


def lookahead_control(W: Callable[[Tensor], Tensor], step: Callable[[Tensor, Tensor], Tensor],
                      x: Tensor, controls: Tensor,
                      success: Optional[Callable[[Tensor], Tensor]] = None,
                      failure: Optional[Callable[[Tensor], Tensor]] = None,
                      tie_tol: float = 1e-9) -> Tensor:
    """Controls ``(B, m)``: for each state the sample minimizing W(F_Δ(x, u)) (module docstring).

    Args:
        W, step, x, controls, success, failure: as :func:`lookahead_scores`.
        tie_tol: samples within ``tie_tol`` of the best score count as tied (absolute, W's
            units); among them the smallest sum of components wins.
    Returns:
        the chosen samples, ``(B, m)``, dtype of ``x``.
    """
    if x.ndim != 2:
        raise ValueError(f"x must be (B, n) states, got shape {tuple(x.shape)}")
    if controls.ndim != 2 or controls.shape[0] < 1:
        raise ValueError(f"controls must be (K, m) samples, got shape {tuple(controls.shape)}")
    score, key = lookahead_scores(W, step, x, controls, success, failure)
    best = score.min(1, keepdim=True).values
    if key is None:
        pick = score.argmin(1)
    else:
        tied = score <= best + tie_tol  # ±inf + tol is ±inf: a row of failures is all tied
        pick = torch.where(tied, key, torch.full_like(key, math.inf)).argmin(1)
    return controls.to(x)[pick]


def equilibrium_samples(system, per_axis: int, u_ref=None) -> Tensor:
    """The lookahead's control samples on ``system``: ``per_axis`` values per control axis, the
    box's vertices included (:func:`ndclf.grid_solver.sampled.control_samples`), and on each axis
    the value of the equilibrium control ``u_ref`` (default
    :func:`ndclf.control.decrease.equilibrium_control`: the drone's hover thrust), so the
    controller can hold the goal. ``(K, m)`` float64."""
    from ndclf.control.decrease import equilibrium_control
    from ndclf.grid_solver.sampled import add_axis_values, control_samples

    if u_ref is None:
        u_ref = equilibrium_control(system)
    return add_axis_values(control_samples(system.control_lo, system.control_hi, per_axis), u_ref)


def task_lookahead(W, task, controls: Tensor) -> Callable[[Tensor], Tensor]:
    """The lookahead controller of ``W`` on a :class:`~ndclf.systems.task.ControlTask`: its step
    map (``task.integrate``), success and box exit; states ``(B, n)`` -> controls ``(B, m)``."""
    def failure(y: Tensor) -> Tensor:
        return task.out_of_bounds(y) & ~task.success(y)

    return lambda x: lookahead_control(W, task.integrate, x, controls, success=task.success,
                                       failure=failure)


def effort_order(controls: Tensor) -> Tensor:
    """``controls`` ``(K, m)`` sorted by effort Σⱼ|uⱼ| (stable: equal efforts keep their order),
    so that a tie of the lookahead goes to the smallest throttle."""
    order = torch.sort(controls.abs().sum(-1), stable=True).indices
    return controls[order]


def model_lookahead(W, system, dt: float, controls: Tensor,
                    success: Optional[Callable[[Tensor], Tensor]] = None
                    ) -> Callable[[Tensor], Tensor]:
    """The model-based lookahead controller of ``W`` (module docstring): states ``(B, n)`` ->
    controls ``(B, m)``, the sample minimizing W(F_Δ(x, u)) with F_Δ the model's
    :func:`~ndclf.systems.integration.held_step` of ``dt`` s; a landing state in ``success``
    (``(N, n) -> bool (N,)``; None: never) scores −∞, one outside ``system``'s state box +∞;
    ``controls`` ``(K, m)`` (physical units, realisable by the env) are tried in
    :func:`effort_order`."""
    from ndclf.grid_solver.sampled import box_membership
    from ndclf.systems.integration import held_step

    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt (the env's control period) must be a number of seconds > 0, got "
                         f"{dt!r}")
    in_box = box_membership(system)
    ordered = effort_order(torch.as_tensor(controls, dtype=torch.float64))

    def step(x: Tensor, u: Tensor) -> Tensor:
        return held_step(system, x, u, float(dt))

    def failure(y: Tensor) -> Tensor:
        return ~in_box(y)

    return lambda x: lookahead_control(W, step, x, ordered, success=success, failure=failure)
