"""Minimum time to reach a target set, from the same grid machinery as the CLVF solve.

T(x) = inf over admissible controls of the first time t with target(x(t)) ≤ 0 (s). It is read off
the backward reachable tube: with τ the time to go,

    V(·, 0) = target,   ∂V/∂τ = min(0, Ĥ(x, ∇⁻V, ∇⁺V)),

where Ĥ is the Lax-Friedrichs Hamiltonian of min_u ∇V·f (``hamiltonian.py``) on upwind
derivatives, stepped with TVD Runge-Kutta at the CFL time step. V(x, τ) ≤ 0 exactly when x can
reach the target within τ (V is not floored at 0: a flat floor stalls the Lax-Friedrichs front;
the kink that the target's minimum leaves inside the tube diffuses outward and delays the front
by O(h) at first order, ~3% of the distance on ẋ = u at h = 0.05, 1e-4 with WENO5), so T(x) is the
first τ at which V(x, τ) crosses 0, found per node by linear interpolation between the two steps
that bracket the crossing (sub-step accuracy; for a target that is a signed distance the error is
that of the scheme, not of dt). Nodes with target ≤ 0 have T = 0. Nodes not reached within
``horizon`` get T = horizon and are counted in ``extras["unreached_fraction"]`` (their true value is
larger, possibly +∞).

With a ``constraint`` c (≤ 0 where the state may go) the tube is the reach-avoid one,
V ← max(V, c) after each step: T is then the minimum time to reach without leaving {c ≤ 0}.

Targets a (sub)system can hold (:func:`holdable_ellipsoid`) make the decomposition exact: for
subsystems that share no states or controls, the minimum time to the product of their targets is
maxᵢ Tᵢ (each can wait in its own target for the slowest); with shared controls or a target
that cannot be held it is only a lower bound.

The march stops when every node is reached, when V has stopped moving (max |ΔV|/dt < tol over
the unreached nodes: the rest is unreachable on this grid), or at the horizon.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Optional

import torch

from ndclf.grid_solver.clvf import _check_inputs, resolve_settings
from ndclf.grid_solver.derivatives import upwind_derivatives
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.hamiltonian import grid_dynamics, lax_friedrichs
from ndclf.grid_solver.settings import SolverSettings
from ndclf.grid_solver.time_stepping import tvd_rk_step
from ndclf.grid_solver.value_grid import ValueGrid

Tensor = torch.Tensor


def signed_target_on_grid(target: Callable[[Tensor], Tensor], grid: Grid, dtype, device,
                          name: str = "target") -> Tensor:
    """The reach target (or constraint, ``name``) on every node, ``grid.shape`` (negative inside
    the goal set, unlike a CLVF target); raises ValueError unless it gives one finite value per
    state."""
    x = grid.states(torch.float64).reshape(-1, grid.ndim)
    val = target(x)
    if not isinstance(val, torch.Tensor) or tuple(val.shape) != (x.shape[0],):
        shape = tuple(val.shape) if isinstance(val, torch.Tensor) else type(val).__name__
        raise ValueError(f"{name} must map states (batch, {grid.ndim}) to (batch,), got {shape}")
    if not bool(torch.isfinite(val).all()):
        raise ValueError(f"{name} returned non-finite values on the grid")
    return val.to(torch.float64).reshape(grid.shape).to(dtype=dtype, device=device)


def solve_reach_time(system, grid: Grid, *, target: Callable[[Tensor], Tensor],
                     horizon: Optional[float] = None, settings: Optional[SolverSettings] = None,
                     constraint: Optional[Callable[[Tensor], Tensor]] = None,
                     **overrides) -> ValueGrid:
    """The minimum time to reach {target(x) ≤ 0} on ``grid`` (module docstring), in s.

    Args:
        system: a ControlAffineSystem or FiniteControlSystem with ``state_dim == grid.ndim``.
        grid: the :class:`Grid`.
        target: callable from states ``(batch, n)`` to ``(batch,)``; the goal set is where it is
            ≤ 0 (best a signed distance to the set, in state units).
        horizon: largest time to march, s (default ``settings.max_time``).
        constraint: optional callable like ``target``: the state must keep constraint(x) ≤ 0
            on the way (reach-avoid: V ← max(V, constraint) after every step, so nodes with
            constraint > 0 are never reached and paths through them do not count). For a box
            constraint give the grid a box larger than the constraint's, else every node is
            inside it and it changes nothing.
        settings: :class:`SolverSettings` (``scheme``, ``rk_order``, ``cfl``, ``tol``,
            ``dissipation``, ``dtype``, ``device``, ``max_iterations``, ``max_wall_time``,
            ``check_interval`` are used; ``gamma`` is ignored); ``**overrides`` replace fields.
    Returns:
        a :class:`ValueGrid` of T (``gamma = 0``, ``extras["kind"] = "reach_time"``) whose
        ``converged`` says the march ended because every node was reached or V stopped moving.
    Raises:
        TypeError/ValueError: bad grid, system, target or horizon.
    """
    settings = resolve_settings(settings, None, overrides)
    _check_inputs(system, grid)
    if not callable(target):
        raise TypeError("target must be a callable (batch, n) -> (batch,)")
    horizon = settings.max_time if horizon is None else float(horizon)
    if not (horizon > 0 and math.isfinite(horizon)):
        raise ValueError(f"horizon must be a finite number of seconds > 0, got {horizon!r}")
    start = time.perf_counter()
    dtype, device = getattr(torch, settings.dtype), torch.device(settings.device)
    g = signed_target_on_grid(target, grid, dtype, device)
    if constraint is not None:
        if not callable(constraint):
            raise TypeError("constraint must be a callable (batch, n) -> (batch,)")
        c = signed_target_on_grid(constraint, grid, dtype, device, name="constraint")
        g = torch.maximum(g, c)
    else:
        c = None
    dyn = grid_dynamics(system, grid, dissipation=settings.dissipation, dtype=dtype, device=device)
    rate = dyn.max_rate(grid.spacing)
    dt = settings.cfl / rate if rate > 0 else horizon
    spacing, periodic = grid.spacing, grid.periodic

    def rhs(V: Tensor) -> Tensor:
        pm, pp = [], []
        for i in range(grid.ndim):
            a, b = upwind_derivatives(V, i, spacing[i], periodic[i], settings.scheme)
            pm.append(a)
            pp.append(b)
        return torch.clamp(lax_friedrichs(dyn, pm, pp), max=0.0)

    V = g.clone()
    T = torch.where(g <= 0, torch.zeros_like(g), torch.full_like(g, math.inf))
    tau, iterations, residual, converged = 0.0, 0, math.inf, False
    while iterations < settings.max_iterations and tau < horizon:
        if (settings.max_wall_time is not None
                and time.perf_counter() - start > settings.max_wall_time):
            break
        Vn = torch.minimum(tvd_rk_step(rhs, V, dt, settings.rk_order), V)  # the tube only grows
        if c is not None:
            Vn = torch.maximum(Vn, c)
        crossed = (Vn <= 0) & torch.isinf(T)
        if bool(crossed.any()):
            frac = (V / (V - Vn).clamp_min(1e-300)).clamp(0.0, 1.0)
            T = torch.where(crossed, tau + frac * dt, T)
        iterations += 1
        tau += dt
        unreached = torch.isinf(T)
        if not bool(unreached.any()):
            residual, converged, V = 0.0, True, Vn
            break
        if iterations % settings.check_interval == 0:
            residual = float(((V - Vn).abs() * unreached).max()) / dt
            if residual < settings.tol:
                converged, V = True, Vn
                break
        V = Vn
    unreached = torch.isinf(T)
    values = torch.where(unreached, torch.full_like(T, min(tau, horizon)), T)
    extras = {"kind": "reach_time", "horizon": horizon, "marched_time": tau, "dt": dt,
              "unreached_fraction": float(unreached.to(torch.float64).mean()),
              "target_fraction": float((g <= 0).to(torch.float64).mean()),
              "constrained_fraction": (None if c is None else
                                       float((c > 0).to(torch.float64).mean())),
              "points": grid.num_points}
    return ValueGrid(values, grid, gamma=0.0, converged=converged, residual=residual,
                     iterations=iterations, wall_time=time.perf_counter() - start,
                     settings=settings.to_dict(), system_name=getattr(system, "name", ""),
                     extras=extras)


# ---------------------------------------------------------------------------- holdable targets
class EllipsoidTarget:
    """The reach target {z : (z − c)ᵀ M (z − c) ≤ 1} of one (sub)system, as a callable.

    ``target(z) = scale · (r(z) − 1)`` with r(z) = √((z − c)ᵀ M (z − c)) (dimensionless: 1 on the
    boundary), so that it is ≤ 0 exactly on the set and behaves like a distance in the units of
    ``scale`` near it (what :func:`solve_reach_time` wants).

    Args:
        centre: c, ``(k,)`` in the subsystem's state units (an equilibrium it can stay at).
        matrix: M, ``(k, k)``, symmetric positive definite.
        scale: the units of the returned value (default 1).
        info: free-form facts about how the set was built (:func:`holdable_ellipsoid` records
            the LQR weight, the holding rate, the bounding box), copied into :meth:`to_dict`.
    """

    def __init__(self, centre, matrix, scale: float = 1.0, info: Optional[dict] = None):
        self.centre = torch.as_tensor(centre, dtype=torch.float64).reshape(-1)
        self.matrix = torch.as_tensor(matrix, dtype=torch.float64)
        k = self.centre.numel()
        if tuple(self.matrix.shape) != (k, k):
            raise ValueError(f"matrix must be ({k}, {k}) for a centre of {k} entries, got "
                             f"{tuple(self.matrix.shape)}")
        self.matrix = 0.5 * (self.matrix + self.matrix.T)
        if not bool(torch.linalg.eigvalsh(self.matrix).min() > 0):
            raise ValueError("matrix must be symmetric positive definite")
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
        self.scale = float(scale)
        self.info = dict(info or {})

    @property
    def dim(self) -> int:
        """k, the number of states."""
        return self.centre.numel()

    @property
    def extents(self) -> Tensor:
        """Half-extent of the set along each state axis, ``(k,)``: max |zᵢ − cᵢ| = √(M⁻¹)ᵢᵢ."""
        return torch.linalg.inv(self.matrix).diagonal().sqrt()

    def radius(self, z: Tensor) -> Tensor:
        """r(z) = √((z − c)ᵀ M (z − c)), ``(batch, k) -> (batch,)`` (1 on the boundary)."""
        d = z - self.centre.to(z)
        return ((d @ self.matrix.to(z)) * d).sum(-1).clamp_min(0).sqrt()

    def __call__(self, z: Tensor) -> Tensor:
        return self.scale * (self.radius(z) - 1.0)

    def boundary_points(self, count: int, generator: Optional[torch.Generator] = None) -> Tensor:
        """``count`` points on the boundary r = 1, ``(count, k)`` (uniform directions in the
        whitened coordinates), float64."""
        w = torch.randn(count, self.dim, generator=generator, dtype=torch.float64)
        w = w / w.norm(dim=1, keepdim=True)
        chol = torch.linalg.cholesky(self.matrix)  # M = L Lᵀ, z − c = L⁻ᵀ w has r = ‖w‖
        return self.centre + torch.linalg.solve_triangular(chol.T, w.T, upper=True).T

    def to_dict(self) -> dict:
        """Centre, matrix, scale, extents and ``info`` as plain lists/floats (reports)."""
        return {"kind": "ellipsoid", "centre": self.centre.tolist(), "matrix": self.matrix.tolist(),
                "scale": self.scale, "extents": self.extents.tolist(), **self.info}


def holding_rate(system, target: EllipsoidTarget, samples: int = 4000, seed: int = 0) -> float:
    """max over ``samples`` boundary points z of min_u ṙ(z) = min_u ∇r·(f(z) + G(z)u), in 1/s.

    Negative means that on every sampled boundary point some admissible control points the state
    strictly into the set (Nagumo's condition, sampled): the (sub)system can stay in the target
    once there. ``system`` needs ``hamiltonian`` (a ControlAffineSystem or FiniteControlSystem of
    ``target.dim`` states).
    """
    z = target.boundary_points(samples, torch.Generator().manual_seed(seed))
    grad = z.sub(target.centre) @ target.matrix  # ∇r = M(z − c)/r with r = 1
    return float(system.hamiltonian(z, grad).max())


def _linearize(system, z0: Tensor, u0: Tensor):
    A = torch.autograd.functional.jacobian(lambda z: system.dynamics(z[None], u0[None])[0], z0)
    B = torch.autograd.functional.jacobian(lambda u: system.dynamics(z0[None], u[None])[0], u0)
    return A.numpy(), B.numpy()


#: LQR control weights ρ tried by :func:`holdable_ellipsoid` (R = ρ·diag(1/margin²))
LQR_WEIGHTS = tuple(10.0 ** (k / 4) for k in range(-16, 17))


def holdable_ellipsoid(system, centre, control, half_widths, *, scales=None,
                       weights=LQR_WEIGHTS, samples: int = 4000, seed: int = 0,
                       equilibrium_tol: float = 1e-6) -> EllipsoidTarget:
    """The largest LQR sublevel set inside a box that the (sub)system can hold: a reach target
    whose points can stay in it (what makes maxᵢ Tᵢ the exact minimum time to a product target).

    For each control weight ρ in ``weights``: P solves the continuous Riccati equation of the
    linearization (A, B) at (``centre``, ``control``) with Q = diag(1/sᵢ²) (sᵢ the half-width, or
    ``scales[i]`` where the half-width is None) and R = ρ·diag(1/mⱼ²) (mⱼ the control's distance
    to its nearer bound); the level c is the largest with every constrained extent inside the box,
    |cᵢ| + √(c·(P⁻¹)ᵢᵢ) ≤ half_widths[i]; the set {(z − centre)ᵀ P (z − centre) ≤ c} counts if its
    :func:`holding_rate` on the *nonlinear* dynamics and the full control box is < 0. The ρ whose
    set is largest (Σ log of the extent / available half-width over the constrained states) wins.

    Args:
        system: the (sub)system, a ControlAffineSystem with ``state_dim = k``.
        centre: the equilibrium, ``k`` numbers (f(centre, control) = 0 within ``equilibrium_tol``).
        control: the control holding it, one per control, strictly inside the control box.
        half_widths: ``k`` entries, the largest |zᵢ| the set may reach (state units), or None for
            a state the set may extend along freely (its extent then follows from the others);
            at least one must be a number.
        scales: the LQR state scale of the free states (default: the state box's half-range, or 1).
        weights, samples, seed: the ρ tried; the boundary points of the holding check.
    Returns:
        an :class:`EllipsoidTarget` (scale: the extent along the first constrained state, so the
        target reads as a distance in that state's units) whose ``info`` holds ``rho``,
        ``holding_rate`` (1/s, < 0), ``half_widths`` and ``control``.
    Raises:
        ValueError: bad shapes, not an equilibrium, control on a bound, no holdable set.
    """
    import numpy as np
    import scipy.linalg

    k, m = system.state_dim, system.control_dim
    c0 = torch.as_tensor(centre, dtype=torch.float64).reshape(-1)
    u0 = torch.as_tensor(control, dtype=torch.float64).reshape(-1)
    if c0.numel() != k:
        raise ValueError(f"centre needs {k} entries (one per state of {system.name}), got "
                         f"{c0.numel()}")
    if u0.numel() != m:
        raise ValueError(f"control needs {m} entries (one per control of {system.name}), got "
                         f"{u0.numel()}")
    widths = list(half_widths)
    if len(widths) != k:
        raise ValueError(f"half_widths needs {k} entries (one per state of {system.name}), got "
                         f"{len(widths)}")
    cons = [i for i, h in enumerate(widths) if h is not None]
    if not cons:
        raise ValueError("half_widths: at least one entry must be a number (a state the target "
                         "bounds)")
    room = []
    for i in cons:
        h = float(widths[i])
        if not (math.isfinite(h) and h > abs(float(c0[i]))):
            raise ValueError(f"half_widths[{i}] must be a finite number > |centre[{i}]| = "
                             f"{abs(float(c0[i]))}, got {widths[i]!r}")
        room.append(h - abs(float(c0[i])))
    margin = torch.minimum(u0 - system.control_lo, system.control_hi - u0)
    if not bool((margin > 0).all()):
        raise ValueError(f"control {u0.tolist()} must lie strictly inside the control box "
                         f"[{system.control_lo.tolist()}, {system.control_hi.tolist()}]")
    drift = system.dynamics(c0[None], u0[None])[0]
    if float(drift.abs().max()) > equilibrium_tol:
        raise ValueError(f"centre is not an equilibrium of {system.name} under control "
                         f"{u0.tolist()}: f = {drift.tolist()}")
    if scales is None:
        if system.state_lo is not None and system.state_hi is not None:
            scales = (0.5 * (system.state_hi - system.state_lo)).tolist()
        else:
            scales = [1.0] * k
    s = [float(widths[i]) if widths[i] is not None else float(scales[i]) for i in range(k)]
    A, B = _linearize(system, c0, u0)
    Q = np.diag([1.0 / v ** 2 for v in s])
    best = None
    for rho in weights:
        R = np.diag(rho / margin.numpy() ** 2)
        try:
            P = scipy.linalg.solve_continuous_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError):
            continue
        Pinv = np.linalg.inv(P)
        level = min(r ** 2 / Pinv[i, i] for i, r in zip(cons, room))
        target = EllipsoidTarget(c0, torch.from_numpy(P / level))
        rate = holding_rate(system, target, samples=samples, seed=seed)
        ext = target.extents
        score = sum(math.log(float(ext[i]) / r) for i, r in zip(cons, room))
        if rate < 0 and (best is None or score > best[0]):
            best = (score, rho, rate, target)
    if best is None:
        raise ValueError(f"no LQR ellipsoid inside half_widths {widths} around {c0.tolist()} can "
                         f"be held by {system.name} (holding rate >= 0 for every ρ tried): widen "
                         f"the half-widths or check the equilibrium control")
    _, rho, rate, target = best
    scale = float(target.extents[cons[0]])
    return EllipsoidTarget(c0, target.matrix, scale=scale,
                           info={"rho": rho, "holding_rate": rate, "half_widths": widths,
                                 "control": u0.tolist()})


def box_constraint(system) -> Callable[[Tensor], Tensor]:
    """The (sub)system's state box as a reach-avoid ``constraint``: z ↦ maxᵢ(|zᵢ − mᵢ| − hᵢ)
    over the non-periodic axes (m, h: the box's centre and half-widths), ≤ 0 inside the box, in
    state units. Raises ValueError for a system without a state box."""
    if system.state_lo is None or system.state_hi is None:
        raise ValueError(f"{system.name} has no state box to stay in")
    axes = [i for i, p in enumerate(system.periodic) if not p]
    if not axes:
        raise ValueError(f"{system.name} has only periodic axes: no box to stay in")
    mid = (0.5 * (system.state_hi + system.state_lo))[axes]
    half = (0.5 * (system.state_hi - system.state_lo))[axes]

    def constraint(z: Tensor) -> Tensor:
        return ((z[:, axes] - mid.to(z)).abs() - half.to(z)).amax(-1)

    return constraint


def product_target(targets, groups) -> Callable[[Tensor], Tensor]:
    """The product of subsystem targets on full states: x ↦ maxᵢ targetᵢ(x[:, groupᵢ]), ≤ 0
    exactly when every subsystem is in its own target (``groups``: the full-state indices of
    each target's states)."""
    groups = [list(g) for g in groups]

    def target(x: Tensor) -> Tensor:
        return torch.stack([t(x[:, g]) for t, g in zip(targets, groups)]).amax(0)

    return target
