"""The grid CLVF solve: march max{g − V, min_u ∇V·f + γV} = 0 backward to convergence.

With τ the time to go (s), the march is

    V(·, 0) = g,   ∂V/∂τ = Ĥ(x, ∇⁻V, ∇⁺V) + γV,   then V ← max(V, g) after every step,

where Ĥ is the Lax-Friedrichs numerical Hamiltonian of min_u ∇V·f (``hamiltonian.py``) on upwind
derivatives (``derivatives.py``), stepped with TVD Runge-Kutta at a CFL time step
dt = cfl / (max_x Σ_i α_i/h_i + γ). Per step, after the projection:

* nodes pinned by ``pinning.pin_mask`` are reset to V = g;
* nodes reaching the divergence threshold are clamped to it and frozen (∂V/∂τ = 0 from then on):
  they lie outside the region stabilizable at rate γ, where the true V is +∞;
* every ``check_interval`` steps the residual max |ΔV|/dt over the non-frozen, non-pinned nodes is
  measured; the solve has converged when it is below ``tol``.

The dynamics are evaluated once (they are time-invariant) on broadcastable sub-grids
(``broadcast_fields.py``), so the states are never materialized.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Callable, Optional

import torch
from ndclf.progress import progress_bar

from ndclf.grid_solver.derivatives import GHOST_WIDTH, upwind_derivatives
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.hamiltonian import (GridDynamics, accumulate, axis_fields, axis_terms,
                                          column_split, grid_dynamics, lax_friedrichs, subtract_abs)
from ndclf.grid_solver.pinning import pin_mask
from ndclf.grid_solver.scis import scis_level
from ndclf.grid_solver.settings import SolverSettings
from ndclf.grid_solver.targets import (default_weights, target_on_grid, weighted_norm,
                                       weighted_norm_on_grid)
from ndclf.grid_solver.value_grid import ValueGrid
from ndclf.grid_solver.time_stepping import tvd_rk_increment
from ndclf.grid_solver.warm import coarse_grids, prolong

Tensor = torch.Tensor


def resolve_settings(settings: Optional[SolverSettings], gamma: Optional[float],
                     overrides: dict, ndim: Optional[int] = None) -> SolverSettings:
    """``settings`` (default :class:`SolverSettings`) with ``gamma`` and keyword overrides applied,
    and its "auto" choices made for a grid of ``ndim`` axes (:meth:`SolverSettings.resolved`;
    without ``ndim`` only ``dtype`` "auto", as float64)."""
    if settings is None:
        settings = SolverSettings()
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a SolverSettings, got {type(settings).__name__}")
    if gamma is not None:
        overrides = dict(overrides, gamma=gamma)
    settings = settings.replace(**overrides)
    return settings.resolved(ndim) if ndim is not None or settings.dtype == "auto" else settings


def _check_inputs(system, grid: Grid) -> None:
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be an ndclf.grid_solver.Grid, got {type(grid).__name__}")
    n = getattr(system, "state_dim", None)
    if n is None:
        raise TypeError(f"system must be a ControlAffineSystem or FiniteControlSystem, got "
                        f"{type(system).__name__}")
    if n != grid.ndim:
        raise ValueError(f"system {getattr(system, 'name', '')!r} has state_dim = {n} but the grid "
                         f"has {grid.ndim} dimensions")
    periodic = tuple(getattr(system, "periodic", ()) or ())
    if periodic and periodic != grid.periodic:
        warnings.warn(f"grid periodic axes {grid.periodic} differ from the system's {periodic}",
                      RuntimeWarning)


#: a stall with the residual below NEAR · tol is near convergence: every node still above tol
#: counts as stuck (far from it, only the oscillating ones; a transient has many nodes above tol)
NEAR = 100.0
#: the scheme a stalled node falls back to (``SolverSettings.stall_fallback``)
LOWER_SCHEME = {"weno5": "weno3", "weno3": "first", "eno2": "first", "first": None}


def scheme_chain(scheme: str) -> list[str]:
    """``scheme`` and the schemes its stalled nodes fall back to, highest order first."""
    chain = [scheme]
    while LOWER_SCHEME[chain[-1]] is not None:
        chain.append(LOWER_SCHEME[chain[-1]])
    return chain


def time_steps(dyn: GridDynamics, grid: Grid, gamma: float, cfl: float, mode: str,
               max_time: float) -> tuple[float | Tensor, float]:
    """The CFL time step(s) of the march, in s: ``(dt, dt_min)``.

    ``mode`` "global": one dt = cfl / (max_x Σ_i α_i(x)/h_i + γ) (a float); "local": per node
    dt(x) = cfl / (Σ_i α_i(x)/h_i + γ), a tensor that broadcasts against the grid (nodes with no
    dynamics and γ = 0, where V never moves, get the global step). ``dt_min`` is the smallest
    step, the time every node has marched per step. Without any rate (no dynamics, γ = 0) both
    are ``max_time``.
    """
    total = None
    for a, h in zip(dyn.alpha, grid.spacing):
        total = a / h if total is None else total + a / h
    local = total + gamma
    rate = float(local.max())
    if rate <= 0:
        return max_time, max_time
    dt_min = cfl / rate
    if mode == "global":
        return dt_min, dt_min
    dt = cfl / torch.where(local > 0, local, torch.full_like(local, rate))
    return dt, dt_min


def make_step(dyn: GridDynamics, grid: Grid, g: Tensor, pinned: Tensor, gamma: float,
              dt: float | Tensor, threshold: float, settings: SolverSettings,
              fallback: Optional[list[tuple[Tensor, str]]] = None, compile: bool | str = False,
              cache: Optional[dict] = None, slabs: int | str = "auto") -> Callable:
    """One full march step ``step(V, with_rate=False) -> (V_new, rate)``.

    Args:
        dyn, grid: the dynamics on the grid and the grid.
        g: the target on the grid; pinned: boolean mask of the pinned nodes (V = g).
        gamma: decay rate γ (1/s) of this march (a warm-start stage may march another γ than
            ``settings.gamma``); dt: the time step in s, a float or a tensor broadcastable to
            the grid (local time steps); threshold: divergence threshold (nodes at or above it
            are frozen).
        settings: the solver settings; the step reads their ``scheme`` (derivatives),
            ``rk_order`` (TVD-RK order) and ``boundary`` (the ghost-cell rule of non-periodic
            axes, ``derivatives.BOUNDARIES``; ``"auto"`` is resolved for this grid).
        fallback: ``[(mask, lower_scheme), ...]``: nodes of ``mask`` use ``lower_scheme``'s
            derivatives instead (later entries win where masks overlap).
        compile: ``False``, ``"step"`` or ``"axis"`` (``True`` = ``"axis"``), with
            ``torch.compile`` (on the first call). ``"step"`` fuses the whole step into one graph
            (the rate always computed): fastest for first order, whose step is a few passes over
            memory. ``"axis"`` fuses each axis's share of the Hamiltonian (its derivatives, the
            fallback choice and its Lax-Friedrichs terms), one graph per axis, and leaves the
            Runge-Kutta combination eager: the compiler's buffers then cover one axis at a time
            (about 6 grid-sized arrays at the peak of a 4D WENO5 step instead of about 40), a
            third of the graph is compiled (the three stages share it), and the masks of
            ``fallback`` are graph inputs, so ``cache`` (a dict kept by the caller) lets a later
            step with other masks of the same lower schemes reuse the graphs.
        slabs: control-affine systems (not with ``compile="step"``): each axis's share is
            computed on this many slabs of the grid along another axis (:func:`slab_plan`;
            ``"auto"``: 4 on grids of 3+ axes and 1e5+ points), so that its derivative and WENO
            temporaries cover a slab at a time. Axis i's derivatives read no neighbour across the
            slab axis, so the values are bit for bit those of one whole-grid pass.
    Returns:
        ``step``: with ``with_rate`` the second output is the projected update rate ∂V/∂τ per
        node (V_new − V = dt·rate up to rounding, 0 on pinned and frozen nodes), computed from
        the Runge-Kutta increments and not from V_new − V, so in float32 it resolves rates far
        below ulp(V)/dt; without it, None.

    The active nodes (neither pinned nor frozen) are ``~pinned & (V < threshold)``: a frozen node
    holds V = threshold exactly. The Runge-Kutta stages are
    :func:`~ndclf.grid_solver.time_stepping.tvd_rk_increment` (V_new = V + dt·R): one stage
    value and the increment R are held, never every stage.
    """
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"make_step takes the solver settings (a SolverSettings with the scheme, "
                        f"rk_order and boundary), got {type(settings).__name__} {settings!r}")
    if settings.boundary == "auto":
        settings = settings.resolved(grid.ndim)
    scheme, rk_order, boundary = settings.scheme, settings.rk_order, settings.boundary
    spacing, periodic = grid.spacing, grid.periodic
    free = ~pinned
    fallback = list(fallback or [])
    masks = tuple(m for m, _ in fallback)
    lows = tuple(low for _, low in fallback)

    def pair(W: Tensor, i: int, masks: tuple) -> tuple[Tensor, Tensor]:
        pm, pp = upwind_derivatives(W, i, spacing[i], periodic[i], scheme, boundary)
        for mask, low in zip(masks, lows):
            lm, lp = upwind_derivatives(W, i, spacing[i], periodic[i], low, boundary)
            pm, pp = torch.where(mask, lm, pm), torch.where(mask, lp, pp)
            del lm, lp
        return pm, pp

    affine = dyn.kind == "affine"
    if affine:
        single, coupled = column_split(dyn)

        def axis_share(W: Tensor, i: int, masks: tuple, fields: tuple):
            pm, pp = pair(W, i, masks)
            return axis_terms(pm, pp, fields)
    else:
        def axis_share(W: Tensor, i: int, masks: tuple, fields: tuple):
            return pair(W, i, masks)
    if compile is True:
        compile = "axis"
    by_axis = compile == "axis"
    if by_axis and cache is not None and lows in cache:
        compiled_shares = cache[lows]
    else:
        compiled_shares = [(lambda W, m, f, i=i: axis_share(W, i, m, f)) for i in range(grid.ndim)]
        if by_axis:
            compiled_shares = [_compiled_share(f) for f in compiled_shares]
            if cache is not None:
                cache[lows] = compiled_shares
    # Each axis's share of the affine Hamiltonian, slab by slab along another axis (its
    # derivatives read no neighbour across that axis, so the values are those of one whole-grid
    # pass): the derivative and WENO temporaries then cover a slab, not the grid.
    plan = slab_plan(grid, slabs if affine and compile != "step" else 1)
    pieces = []  # per axis: [(slab axis, start, length, masks, fields)]
    for i in range(grid.ndim):
        fields = axis_fields(dyn, i, single[i], coupled) if affine else ()
        j, cuts = plan[i]
        pieces.append([(j, a, n, tuple(_narrow(m, j, a, n) for m in masks),
                        _narrow_fields(fields, j, a, n)) for a, n in cuts])

    def hamiltonian(W: Tensor) -> Tensor:
        if not affine:
            pm, pp = zip(*(f(W, masks, ()) for f in compiled_shares))
            return lax_friedrichs(dyn, list(pm), list(pp))
        H, sums = None, [None] * len(coupled)
        for i, f in enumerate(compiled_shares):
            whole = len(pieces[i]) == 1
            for j, a, n, m, fields in pieces[i]:
                term, parts = f(W if whole else W.narrow(j, a, n), m, fields)
                if whole:
                    H = term if H is None else H.add_(term)
                    sums = accumulate(sums, list(parts))
                    del term, parts  # not held while the next axis computes its share
                    continue
                if H is None:
                    H = torch.empty_like(W)
                (H.narrow(j, a, n).copy_ if i == 0 else H.narrow(j, a, n).add_)(term)
                for c, part in enumerate(parts):
                    if part is not None:
                        if sums[c] is None:
                            sums[c] = torch.zeros_like(W)
                        sums[c].narrow(j, a, n).add_(part)
                del term, parts
        return subtract_abs(H, sums)

    def rhs(W: Tensor, active: Tensor) -> Tensor:
        H = hamiltonian(W)
        H = H.add_(W, alpha=gamma) if gamma else H
        return H.masked_fill_(~active, 0.0)

    def step(V: Tensor, with_rate: bool = False) -> tuple[Tensor, Optional[Tensor]]:
        # in-place where it saves a grid-sized array (V + dt·R is computed as dt·R + V: the same
        # rounding); one stage value and the increment R are held, never every stage
        active = free & (V < threshold)
        R = tvd_rk_increment(lambda W: rhs(W, active), V, dt, rk_order)
        Vn = torch.mul(R, dt).add_(V)
        Vn = torch.maximum(Vn, g, out=Vn)
        Vn = torch.where(pinned, g, Vn, out=Vn).clamp_(max=threshold)
        if not with_rate:
            return Vn, None
        rate = torch.sub(g, V).div_(dt)
        rate = torch.maximum(R, rate, out=rate)
        del R
        ceiling = torch.rsub(V, threshold).div_(dt)
        rate = torch.minimum(rate, ceiling, out=rate)
        del ceiling
        return Vn, rate.masked_fill_(~active, 0.0)

    if compile == "step":
        fused = _compiled_share(lambda V, _: step(V, True))
        return lambda V, with_rate=False: fused(V, ())
    return step


#: slabs of each axis's Hamiltonian share on grids of 3+ axes and at least
#: :data:`SLAB_MIN_POINTS` points (``slabs="auto"``): 7.4 grid-sized arrays at the peak of the 31⁴
#: product case's compiled WENO5 + RK3 step (``ndclf bench grid --converge product4d``; 10.0 as
#: one whole-grid pass); more slabs hold less, but each is a separate call of the compiled share
AUTO_SLABS = 4
SLAB_MIN_POINTS = 100_000


def slab_plan(grid: Grid, slabs: int | str = "auto") -> list[tuple[int, list[tuple[int, int]]]]:
    """Per axis i: the axis j != i the share of axis i is cut along, and ``(start, length)`` of
    each of (at most) ``slabs`` slabs. ``"auto"``: :data:`AUTO_SLABS` on grids of 3+ axes and
    :data:`SLAB_MIN_POINTS`+ points, else one (on small grids the pieces only add overhead)."""
    if slabs == "auto":
        slabs = AUTO_SLABS if grid.ndim >= 3 and grid.num_points >= SLAB_MIN_POINTS else 1
    if isinstance(slabs, bool) or not isinstance(slabs, int) or slabs < 1:
        raise ValueError(f"slabs must be 'auto' or an integer >= 1, got {slabs!r}")
    plan = []
    for i in range(grid.ndim):
        j = 0 if i != 0 else min(1, grid.ndim - 1)
        n = grid.shape[j]
        size = math.ceil(n / (min(slabs, n) if grid.ndim > 1 else 1))
        plan.append((j, [(a, min(size, n - a)) for a in range(0, n, size)]))
    return plan


def _narrow(t: Optional[Tensor], j: int, a: int, n: int) -> Optional[Tensor]:
    """``t`` on the slab [a, a + n) of axis j, for a tensor broadcastable to the grid (a size-1 or
    0-dim tensor is kept whole)."""
    if t is None or t.ndim == 0 or t.shape[j] == 1:
        return t
    return t.narrow(j, a, n)


def _narrow_fields(fields, j: int, a: int, n: int):
    if isinstance(fields, tuple):
        return tuple(_narrow_fields(f, j, a, n) for f in fields)
    return _narrow(fields, j, a, n)


#: compiled graphs allowed per code object: every axis of every march compiles the same lambda
#: (torch.compile's default of 8 would silently send the ninth to eager)
RECOMPILE_LIMIT = 512


def _compiled_share(fn: Callable) -> Callable:
    """``torch.compile(fn)`` for ``fn(W, masks, *rest)``, called with the recompile limit raised
    to :data:`RECOMPILE_LIMIT`."""
    import torch._dynamo

    fused = torch.compile(fn, dynamic=False)
    limits = {"recompile_limit": RECOMPILE_LIMIT,
              "accumulated_recompile_limit": 4 * RECOMPILE_LIMIT}

    def call(W: Tensor, masks: tuple, *rest):
        with torch._dynamo.config.patch(**limits):
            return fused(W, masks, *rest)

    return call


def _compiling(settings: SolverSettings, grid: Grid) -> bool:
    """Whether a march on ``grid`` compiles its step (``settings.compile``, large enough)."""
    return settings.compile and grid.num_points >= settings.compile_min_points


def edge_band(grid: Grid, width: int, device=None) -> Optional[Tensor]:
    """Nodes within ``width`` nodes of a non-periodic end of any axis (where a stencil of that
    half-width would read ghost cells); None if the grid has no such node."""
    band = None
    for i in range(grid.ndim):
        n = grid.shape[i]
        if grid.periodic[i]:
            continue
        idx = torch.arange(n, device=device)
        view = [1] * grid.ndim
        view[i] = n
        near = ((idx < width) | (idx >= n - width)).reshape(view)
        band = near if band is None else band | near
    return None if band is None else band.expand(grid.shape).clone()


def _dilate_box(mask: Tensor, grid: Grid, width: int) -> Tensor:
    """Nodes within ``width`` nodes of a True node along every axis (a box; periodic axes wrap)."""
    out = mask
    for axis in range(grid.ndim):
        grown = out.clone()
        n = grid.shape[axis]
        for o in range(1, min(width, n - 1) + 1):
            for shift in (o, -o):
                rolled = torch.roll(out, shift, dims=axis)
                if not grid.periodic[axis]:
                    index = [slice(None)] * grid.ndim
                    index[axis] = slice(0, shift) if shift > 0 else slice(shift, None)
                    rolled[tuple(index)] = False
                grown |= rolled
        out = grown
    return out


class _Stall:
    """Stall watch of one march: residual history and per-node sign changes of ∂V/∂τ.

    A stall is ``window`` steps without the residual dropping below 0.9 times its value at the
    last drop. Oscillating nodes are those whose rate changed sign at least :data:`FLIPS` times
    between checks since that last drop, each time above ``tol`` in magnitude: a node on a
    limit cycle flips every half period, while a transient (a front passing, a node growing to
    the divergence threshold) flips once or twice and is followed by a drop.
    """

    FLIPS = 4

    def __init__(self, shape, device, tol: float, window: int, track_signs: bool):
        self.tol, self.window = tol, window
        self.ref, self.ref_step = math.inf, 0
        self.sign = torch.zeros(shape, dtype=torch.int8, device=device) if track_signs else None
        self.flips = torch.zeros(shape, dtype=torch.int16, device=device) if track_signs else None

    def observe(self, step: int, residual: float, rate: Tensor) -> bool:
        """Record one check; True if the march has stalled."""
        if residual < 0.9 * self.ref:
            self.reset(step, residual)
        if self.sign is not None:
            s = (rate > self.tol).to(torch.int8) - (rate < -self.tol).to(torch.int8)
            self.flips += ((s * self.sign) < 0).to(torch.int16)
            self.sign = torch.where(s != 0, s, self.sign)
        return step - self.ref_step >= self.window

    def oscillating(self) -> Optional[Tensor]:
        """Nodes that flipped at least :data:`FLIPS` times since the last drop (None: untracked)."""
        return None if self.flips is None else self.flips >= self.FLIPS

    def reset(self, step: int, residual: float) -> None:
        self.ref, self.ref_step = residual, step
        if self.flips is not None:
            self.flips.zero_()


def march(system, grid: Grid, g: Tensor, target: Callable[[Tensor], Tensor], gamma: float,
          settings: SolverSettings, dyn: Optional[GridDynamics] = None, label: str = "CLVF", *,
          on_residual: Optional[Callable[[int, float, float], None]] = None,
          initial: Optional[Tensor] = None, stop_on_stall: bool = False,
          step_offset: int = 0, time_offset: float = 0.0) -> ValueGrid:
    """March one CLVF (decay rate ``gamma`` in 1/s) to convergence; returns the :class:`ValueGrid`.

    Args:
        system, grid, g, target, gamma: the problem (``g`` the target on the grid, ``target`` the
            same as a callable, for the pinning check).
        settings: resolved :class:`SolverSettings` (no "auto" left: see
            :meth:`SolverSettings.resolved`); its ``scheme``, ``rk_order``, ``cfl``, ``tol``,
            ``time_step``, ``stall_fallback`` … are used here, its warm-start fields are not.
        dyn: the dynamics on the grid (evaluated here if None).
        initial: values to start from (default V = g); they are projected to
            max(initial, g), pinned nodes set to g and values at or above the threshold frozen.
        stop_on_stall: end at the first stall instead of falling back (warm-start stages).
        step_offset, time_offset: added to the step count and marched time passed to
            ``on_residual`` (the final grid's earlier stages).
        on_residual: ``on_residual(step, residual, marched_time)`` at every residual check
            (every ``settings.check_interval`` steps), e.g. to log the residual per step.

    ``extras`` of the result: ``marched_time`` (s, in steps of the smallest dt), ``dt`` (the
    smallest step, s), ``time_step``, ``fallback`` (the stall events: step, nodes moved to each
    lower scheme), ``lower_order_nodes`` (nodes marched below ``scheme`` at the end), and, when
    not converged, ``unconverged`` (nodes above tol, oscillating nodes, the worst node's state).
    """
    start = time.perf_counter()
    settings = settings.resolved(grid.ndim)
    dtype = getattr(torch, settings.dtype)
    device = torch.device(settings.device)
    if dyn is None:
        dyn = grid_dynamics(system, grid, dissipation=settings.dissipation, dtype=dtype,
                            device=device)
    dt, dt_min = time_steps(dyn, grid, gamma, settings.cfl, settings.time_step, settings.max_time)
    gmax = float(g.max())
    threshold = (settings.divergence_threshold if settings.divergence_threshold is not None
                 else settings.divergence_factor * max(gmax, 1e-12))
    if threshold <= gmax:
        raise ValueError(f"divergence_threshold = {threshold} must exceed the largest target value "
                         f"on the grid ({gmax})")
    pinned, pin_info = pin_mask(system, grid, g, target, settings.pin_radius)
    if initial is None:
        V = g.clone()
    else:
        V = torch.where(pinned, g, torch.maximum(initial.to(dtype=dtype, device=device), g))
        V = V.clamp_(max=threshold)
    chain = scheme_chain(settings.scheme)
    level = None  # per node: index into chain (0 = settings.scheme), once a fallback happened
    fallback_events: list[dict] = []
    edge_nodes = 0
    if settings.edge_order == "first" and len(chain) > 1:
        band = edge_band(grid, GHOST_WIDTH[settings.scheme], device)
        if band is not None:
            level = torch.where(band, len(chain) - 1, 0).to(torch.int8)
            edge_nodes = int(band.sum())

    compiled = _compiling(settings, grid)
    graphs: dict = {}  # compiled per-axis graphs of this march, by the lower schemes they use

    def build():
        masks = [] if level is None else [(level == k, chain[k]) for k in range(1, len(chain))
                                          if bool((level == k).any())]
        mode = False if not compiled else ("step" if settings.scheme == "first" else "axis")
        return make_step(dyn, grid, g, pinned, gamma, dt, threshold, settings, masks,
                         compile=mode, cache=graphs)

    step = build()
    track = settings.stall_fallback and len(chain) > 1 and not stop_on_stall
    stall = _Stall(grid.shape, device, settings.tol, settings.stall_window, track)

    iterations, residual, converged, marched, stalled = 0, math.inf, False, 0.0, False
    rate = None
    # tqdm on a terminal, plain lines (no carriage returns) in a log file: ndclf.progress
    bar = progress_bar(desc=f"{label} {getattr(system, 'name', '')} γ={gamma:g} "
                            f"{'x'.join(map(str, grid.shape))} {settings.scheme}",
                       unit="step", disable=not settings.progress, leave=False)
    try:
        while iterations < settings.max_iterations and marched < settings.max_time:
            if (settings.max_wall_time is not None
                    and time.perf_counter() - start > settings.max_wall_time):
                break
            check = (iterations + 1) % settings.check_interval == 0
            try:
                V_new, rate = step(V, check)
            except Exception as exc:  # noqa: BLE001 - compile errors surface on the first call
                if not compiled:
                    raise
                warnings.warn(f"torch.compile failed ({type(exc).__name__}: {exc}); running eager",
                              RuntimeWarning)
                compiled = False
                step = build()
                V_new, rate = step(V, check)
            V = V_new
            iterations += 1
            marched += dt_min
            bar.update(1)
            if not check:
                continue
            residual = float(rate.abs().max())
            bar.set_postfix(residual=f"{residual:.2e}", t=f"{marched:.2f}s")
            if on_residual is not None:
                on_residual(step_offset + iterations, residual, time_offset + marched)
            if residual < settings.tol:
                converged = True
                break
            if not stall.observe(iterations, residual, rate):
                continue
            if stop_on_stall:
                stalled = True
                break
            osc = stall.oscillating()
            if osc is not None and bool(osc.any()):
                if level is None:
                    level = torch.zeros(grid.shape, dtype=torch.int8, device=device)
                width = max(GHOST_WIDTH[s] for s in chain)
                stuck = osc | (rate.abs() > settings.tol) if residual < NEAR * settings.tol else osc
                region = _dilate_box(stuck, grid, width) & (level < len(chain) - 1)
                if bool(region.any()):
                    level = torch.where(region, level + 1, level)
                    fallback_events.append(
                        {"step": iterations, "residual": residual,
                         "oscillating_nodes": int(osc.sum()), "box": _state_box(grid, osc),
                         "nodes": {chain[k]: int((level == k).sum())
                                   for k in range(1, len(chain))}})
                    step = build()
            stall.reset(iterations, residual)
    finally:
        bar.close()
    if rate is None or not math.isfinite(residual):
        _, rate = step(V, True)
        residual = float(rate.abs().max())
    frozen = (V >= threshold) & ~pinned
    if bool(frozen.all()):
        converged = False  # nothing finite is left: not a CLVF, whatever the residual says
        warnings.warn(f"every node of {getattr(system, 'name', '')!r} diverged: no state is "
                      f"stabilizable at rate γ = {gamma:g} to the target's minimum (a system that "
                      f"cannot stop there needs its SCIS level m: a target such as g − m)",
                      RuntimeWarning)
    extras = {"marched_time": marched, "dt": dt_min, "time_step": settings.time_step,
              "threshold_source":
              "setting" if settings.divergence_threshold is not None else "factor",
              "diverged_fraction": float(frozen.to(torch.float64).mean()),
              "diverged_nodes": int(frozen.sum()),
              "pinning": pin_info, "compiled": compiled,
              "dynamics": {"fallback_full_grid": dyn.info.get("fallback_full_grid", False),
                           "stored_values": dyn.info.get("stored_values"),
                           "full_values": dyn.info.get("full_values")},
              "points": grid.num_points, "scheme": settings.scheme,
              "fallback": fallback_events,
              "lower_order_nodes": 0 if level is None else int((level > 0).sum()),
              "edge_first_order_nodes": edge_nodes,
              "stalled": stalled}
    if not converged and not bool(frozen.all()):
        extras["unconverged"] = _unconverged_report(grid, V, rate, settings, stall, dt_min,
                                                    system, gamma)
    return ValueGrid(V, grid, gamma=gamma, converged=converged, residual=residual,
                     iterations=iterations, wall_time=time.perf_counter() - start,
                     settings=settings.to_dict(), system_name=getattr(system, "name", ""),
                     divergence_threshold=threshold, extras=extras)


def _state_box(grid: Grid, mask: Tensor) -> list[list[float]]:
    """``[lo, hi]``: the smallest box of states holding every node of ``mask``."""
    idx = torch.nonzero(mask)
    lo, hi = idx.min(0).values.tolist(), idx.max(0).values.tolist()
    return [[float(grid.axis(k)[i]) for k, i in enumerate(lo)],
            [float(grid.axis(k)[i]) for k, i in enumerate(hi)]]


def _unconverged_report(grid: Grid, V: Tensor, rate: Tensor, settings: SolverSettings,
                        stall: _Stall, dt_min: float, system, gamma: float) -> dict:
    """Where an unconverged march still moves: counts, the worst node, float32 resolution."""
    above = rate.abs() > settings.tol
    worst = int(rate.abs().argmax())
    index = [int(v) for v in torch.unravel_index(torch.tensor(worst), grid.shape)]
    state = [float(grid.axis(k)[i]) for k, i in enumerate(index)]
    osc = stall.oscillating()
    report = {"nodes_above_tol": int(above.sum()),
              "oscillating_nodes": None if osc is None else int((osc & above).sum()),
              "growing_nodes": int((rate > settings.tol).sum()),
              "worst_state": state, "worst_rate": float(rate.flatten()[worst]),
              "worst_value": float(V.flatten()[worst])}
    if V.dtype == torch.float32:
        # the smallest rate a float32 V can take at the largest moving value
        vmax = float(V[above].max()) if bool(above.any()) else float(V.max())
        report["float32_rate_resolution"] = 0.5 * vmax * 2.0 ** -23 / dt_min
    return report


def _offset_target(target: Callable[[Tensor], Tensor], offset: float) -> Callable[[Tensor], Tensor]:
    """g ← max(g − offset, 0) as a callable."""
    return lambda x: (target(x) - offset).clamp_min(0)


def solve_clvf(system, grid: Grid, gamma: Optional[float] = None,
               target: Optional[Callable[[Tensor], Tensor]] = None,
               settings: Optional[SolverSettings] = None, *,
               on_residual: Optional[Callable[[int, float, float], None]] = None,
               **overrides) -> ValueGrid:
    """Solve the CLVF of ``system`` on ``grid`` to convergence.

    Args:
        system: a :class:`~ndclf.systems.ControlAffineSystem` (analytic bang-bang minimum over its
            control box) or :class:`~ndclf.systems.FiniteControlSystem`, with ``state_dim ==
            grid.ndim``.
        grid: the :class:`Grid`; periodic axes should match the system's angles.
        gamma: decay rate γ >= 0 in 1/s (default ``settings.gamma``).
        target: g, a callable from states ``(batch, n)`` to ``(batch,)``; default the weighted norm
            of :mod:`ndclf.grid_solver.targets` (``settings.target_weights``).
        settings: :class:`SolverSettings`; ``**overrides`` replace single fields
            (``scheme="first"``).
        on_residual: called as ``on_residual(step, residual, marched_time)`` at every residual
            check of the march (see :func:`march`).
    Returns:
        the :class:`ValueGrid`; with ``settings.scis`` its ``scis_level`` is the level m of the
        smallest control-invariant set {V₀ <= m}, computed by the min-max path pass of
        :mod:`ndclf.grid_solver.scis` (which converges exactly; ``extras["scis"]`` says how);
        a γ = 0 solve without ``scis`` records the minimum of its marched V₀, which numerical
        dissipation lifts the longer it marches.
    Raises:
        ValueError: mismatched dimensions, a bad setting (γ < 0 …) or a target of the wrong shape.
    """
    settings = resolve_settings(settings, gamma, overrides, ndim=getattr(grid, "ndim", None))
    _check_inputs(system, grid)
    start = time.perf_counter()
    dtype = getattr(torch, settings.dtype)
    device = torch.device(settings.device)
    goal = getattr(system, "goal", None)
    goal = [0.0] * grid.ndim if goal is None else [float(v) for v in goal]
    if target is not None and not callable(target):
        raise TypeError("target must be a callable (batch, n) -> (batch,)")
    weights = default_weights(grid, settings.target_weights) if target is None else None

    def problem(on: Grid):
        """The target as a callable and on the nodes of ``on``."""
        if target is None:
            fn, values = (weighted_norm(on, goal, weights),
                          weighted_norm_on_grid(on, goal, weights, dtype, device))
        else:
            fn, values = target, target_on_grid(target, on, dtype, device)
        if settings.target_offset > 0:
            fn = _offset_target(fn, settings.target_offset)
            values = (values - settings.target_offset).clamp_min(0)
        return fn, values

    target_fn, g = problem(grid)
    dyn = grid_dynamics(system, grid, dissipation=settings.dissipation, dtype=dtype, device=device)
    scis_m, scis_info = None, None  # the SCIS level m (ValueGrid.scis_level) and its report
    if settings.scis:
        scis_m, _, scis_info = scis_level(system, grid, g)
    stages = stage_plan(settings, grid, goal)
    records, values, previous = [], None, None
    steps_here, time_here = 0, 0.0
    for k, (on, scheme, rk) in enumerate(stages):
        final = k == len(stages) - 1
        stage_settings = settings.replace(scheme=scheme, rk_order=rk)
        if settings.max_wall_time is not None:
            left = settings.max_wall_time - (time.perf_counter() - start)
            stage_settings = stage_settings.replace(max_wall_time=max(left, 1e-3))
        if on is grid:
            fn, g_on, dyn_on = target_fn, g, dyn
        else:
            fn, g_on = problem(on)
            dyn_on = grid_dynamics(system, on, dissipation=settings.dissipation, dtype=dtype,
                                   device=device)
        if values is not None and previous is not on:
            values = prolong(values, previous, on)
        result = march(system, on, g_on, fn, settings.gamma, stage_settings, dyn_on,
                       on_residual=on_residual if on is grid else None, initial=values,
                       stop_on_stall=not final, step_offset=steps_here, time_offset=time_here)
        records.append({"shape": list(on.shape), "scheme": scheme, "rk_order": rk,
                        "iterations": result.iterations, "residual": result.residual,
                        "converged": result.converged, "stalled": result.extras["stalled"],
                        "wall_time": result.wall_time})
        if on is grid:
            steps_here += result.iterations
            time_here += result.extras["marched_time"]
        values, previous = result.values, on
    result.iterations = steps_here
    result.extras["marched_time"] = time_here
    result.extras["warm_start"] = settings.warm_start
    result.extras["stages"] = records
    result.wall_time = time.perf_counter() - start
    if settings.gamma == 0 and not settings.scis:
        scis_m = result.min_value  # the marched V₀'s minimum (creeps upward: see scis.py)
    result.scis_level = scis_m
    if scis_info is not None:
        result.extras["scis"] = scis_info
    return result


def stage_plan(settings: SolverSettings, grid: Grid, goal) -> list[tuple[Grid, str, int]]:
    """The marches of a solve, in order: ``(grid, scheme, rk_order)``; the last is the result.

    ``settings.warm_start`` (resolved): "none" → the final grid at ``scheme``; "order" → first
    order (forward Euler) on the final grid, then ``scheme``; "grid" → ``scheme`` on each of
    :func:`~ndclf.grid_solver.warm.coarse_grids` (coarsest first), then on the final grid;
    "both" → first order on each coarse grid and on the final grid, then ``scheme`` on the final
    grid. Each march starts from the previous one's values (prolongated between grids). With a
    first-order ``scheme`` the first-order warm stages on the final grid are skipped.
    """
    mode, scheme, rk = settings.warm_start, settings.scheme, settings.rk_order
    if mode == "auto":
        mode = settings.resolved(grid.ndim).warm_start
    coarse = coarse_grids(grid, settings.warm_levels, goal) if mode in ("grid", "both") else []
    if mode == "grid":
        plan = [(c, scheme, rk) for c in coarse]
    elif mode == "both":
        plan = [(c, "first", 1) for c in coarse]
    else:
        plan = []
    if mode in ("order", "both") and scheme != "first":
        plan.append((grid, "first", 1))
    return plan + [(grid, scheme, rk)]
