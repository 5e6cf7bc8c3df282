"""Settings of the grid CLVF solver (the ``solver:`` section of an experiment config)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional

from ndclf.validation import (check_choice, check_device, check_flag, check_integer, check_number,
                              replace_validated)

SCHEMES = ("first", "eno2", "weno3", "weno5")
DISSIPATIONS = ("global", "local")
DTYPES = ("auto", "float32", "float64")
WARM_STARTS = ("auto", "none", "order", "grid", "both")
TIME_STEPS = ("auto", "global", "local")
BOUNDARIES = ("auto", "linear", "nondecreasing")
EDGE_ORDERS = ("auto", "scheme", "first")
#: grids with at least this many axes get the "auto" choices of the large-grid column below
LARGE_GRID_DIM = 4


@dataclass
class SolverSettings:
    """How :func:`ndclf.grid_solver.solve_clvf` marches the CLVF variational inequality.

    Attributes:
        gamma: decay rate γ of the CLVF in 1/s (>= 0); γ = 0 gives V₀ (SCIS level).
        scheme: spatial derivative scheme: ``"first"`` (first-order upwind), ``"eno2"``,
            ``"weno3"`` or ``"weno5"``.
        rk_order: order of the TVD Runge-Kutta time stepping (1, 2 or 3).
        cfl: Courant number in (0, 1]; dt = cfl / max_x Σ_i α_i / dx_i.
        tol: convergence tolerance on max |ΔV|/dt over the cells that have not diverged
            (1/s·units of V).
        max_iterations: most time steps (>= 1).
        max_time: most backward time to march, in s (> 0).
        max_wall_time: most wall-clock seconds to spend (None: no limit).
        divergence_threshold: cells whose value exceeds it are frozen (treated as outside the
            stabilizable region). None: ``divergence_factor`` times the largest target value on the
            grid.
        divergence_factor: see ``divergence_threshold`` (> 1).
        pin_radius: V = g is pinned on cells within this many cell widths of the target's zero set,
            but only where the grid's one-step check says the zero set can be held (0 disables).
        dissipation: Lax-Friedrichs dissipation coefficients α_i ≥ max_u |ẋ_i|: ``"local"`` (the
            bound at each node; what hj_reachability calls global LF, since our bound does not
            depend on the costate) or ``"global"`` (its grid-wide maximum per axis; more diffusive).
        dtype: ``"float32"``, ``"float64"`` or ``"auto"`` (default): float32 on grids of 4 or more
            axes (half the memory and bandwidth; the residual is computed from the update rate, not
            from differences of rounded values, so it is not limited by float32 rounding of V),
            float64 below. ``solve_reach_time`` and any solve that does not know its grid read
            ``"auto"`` as float64.
        warm_start: how the march starts (``solve_clvf``); ``"none"``: from V = g on the final
            grid; ``"order"``: a first-order march on the final grid, then ``scheme`` from its
            result; ``"grid"``: the same march on ``warm_levels`` coarser grids first, each
            result prolongated multilinearly to the next grid; ``"both"``: first order on each
            coarser grid and then on the final grid, then ``scheme`` on the final grid;
            ``"auto"`` (default): ``"order"`` on grids of 4 or more axes, ``"none"`` below (on
            the benchmark's product case a coarse grid's first-order solution does not shorten
            the final grid's first-order march, and WENO on a coarse 4D grid does not settle).
            Whatever the start, the result is the final grid's march, stopped by its residual
            (``tol``) as a cold start is.
        warm_levels: number of coarser grids of the ``"grid"``/``"both"`` warm starts (>= 1); each
            has about half the cells of the next along every axis (``warm.coarse_grids``).
        time_step: ``"global"``: one dt = cfl / (max_x Σ_i α_i/h_i + γ) for every node;
            ``"local"``: each node marches with its own CFL step dt(x) = cfl / (Σ_i α_i(x)/h_i +
            γ) (local time stepping: the steady state, the residual max |∂V/∂τ| and the
            convergence test are the same, nodes where the dynamics are slow take larger steps);
            ``"auto"`` (default): local on grids of 4 or more axes, global below.
        stall_fallback: when the residual stops falling (no 10% drop in ``stall_window`` steps)
            while some nodes keep oscillating above ``tol`` (their update changes sign at least
            4 times), march those nodes (and, once the residual is below 100·tol, every node
            still above ``tol``) and their stencil neighbours at the next lower scheme (weno5 →
            weno3 → first, eno2 → first) and go on; ``extras["fallback"]`` says how many nodes,
            where and when.
            First order is monotone and does not oscillate. Nodes that grow without oscillating
            are not touched (they are the diverging ones, frozen at the threshold).
        stall_window: steps without a 10% drop of the residual that count as a stall (>= 1;
            checked every ``check_interval`` steps).
        boundary: ghost cells of non-periodic axes (``derivatives.py``): ``"linear"``
            extrapolation, or ``"nondecreasing"``: linear but never below the edge node's value,
            so that leaving the box is never cheaper than its edge (with a max of subsystem
            targets, linear extrapolation of V = max(V₁, V₂) along an axis where the other
            subsystem's value is the larger one lets edge values collapse towards g); ``"auto"``
            (default): nondecreasing on grids of 4 or more axes, linear below.
        edge_order: ``"first"``: nodes within the scheme's stencil half-width (3 for WENO5) of a
            non-periodic end of any axis march at first order, so that no high-order stencil
            reads ghost cells (on 4D product grids the WENO stencils there do not settle);
            ``"scheme"``: every node at ``scheme``; ``"auto"`` (default): first on grids of 4 or
            more axes, scheme below.
        device: a torch device string (``"cpu"``, ``"cuda"``, ``"cuda:1"``).
        compile: fuse the first-order step with ``torch.compile`` when the grid has at least
            ``compile_min_points`` points (falls back to eager with a warning if compiling fails).
        compile_min_points: see ``compile``.
        progress: show a tqdm progress bar.
        target_weights: per-state weights w of the default target g(x) = ‖diag(w)(x − goal)‖₂
            (None: all ones).
        target_offset: m >= 0 subtracted from the target, g ← max(g − m, 0): for a system that
            cannot stop at the goal (the constant-speed Dubins car) the CLVF is finite only for a
            target whose zero set is control-invariant, e.g. g − m with m the SCIS level.
        scis: also run the γ = 0 pass and record its minimum m (the SCIS level) in the result.
        check_interval: test convergence every this many steps (>= 1).
    """

    gamma: float = 1.0
    scheme: str = "weno5"
    rk_order: int = 3
    cfl: float = 0.75
    tol: float = 1e-3
    max_iterations: int = 100_000
    max_time: float = 100.0
    max_wall_time: Optional[float] = None
    divergence_threshold: Optional[float] = None
    divergence_factor: float = 50.0
    pin_radius: float = 1.5
    dissipation: str = "local"
    dtype: str = "auto"
    device: str = "cpu"
    compile: bool = True
    compile_min_points: int = 200_000
    progress: bool = True
    target_weights: Optional[list[float]] = None
    target_offset: float = 0.0
    scis: bool = False
    check_interval: int = 10
    warm_start: str = "auto"
    warm_levels: int = 1
    time_step: str = "auto"
    stall_fallback: bool = True
    stall_window: int = 150
    boundary: str = "auto"
    edge_order: str = "auto"

    def validate(self) -> "SolverSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""

        def number(name, lo, hi=math.inf, **kw):
            check_number(self, name, lo, hi, **kw)

        def choice(name, allowed):
            check_choice(self, name, allowed)

        number("gamma", 0.0)
        if not math.isfinite(self.gamma):
            raise ValueError(f"gamma must be finite, got {self.gamma!r}")
        choice("scheme", SCHEMES)
        choice("rk_order", (1, 2, 3))
        number("cfl", 0.0, 1.0, lo_open=True)
        number("tol", 0.0, lo_open=True)
        check_integer(self, "max_iterations", 1)
        number("max_time", 0.0, lo_open=True)
        number("max_wall_time", 0.0, lo_open=True, allow_none=True)
        number("divergence_threshold", 0.0, lo_open=True, allow_none=True)
        number("divergence_factor", 1.0, lo_open=True)
        number("pin_radius", 0.0)
        number("target_offset", 0.0)
        if not math.isfinite(self.target_offset):
            raise ValueError(f"target_offset must be finite, got {self.target_offset!r}")
        choice("dissipation", DISSIPATIONS)
        choice("dtype", DTYPES)
        check_device(self, "device")
        for name in ("compile", "progress", "scis", "stall_fallback"):
            check_flag(self, name)
        check_integer(self, "compile_min_points", 0)
        check_integer(self, "check_interval", 1)
        choice("warm_start", WARM_STARTS)
        check_integer(self, "warm_levels", 1)
        choice("time_step", TIME_STEPS)
        check_integer(self, "stall_window", 1)
        choice("boundary", BOUNDARIES)
        choice("edge_order", EDGE_ORDERS)
        if self.target_weights is not None:
            w = list(self.target_weights)
            if not w or any(isinstance(x, bool) or not isinstance(x, (int, float))
                            or not math.isfinite(x) or x < 0
                            for x in w) or not any(x > 0 for x in w):
                raise ValueError(f"target_weights must be a list of finite numbers >= 0 "
                                 f"(not all 0), got {self.target_weights!r}")
        return self

    def resolved(self, ndim: Optional[int] = None) -> "SolverSettings":
        """A copy with every ``"auto"`` choice made for a grid of ``ndim`` axes.

        ``dtype``, ``warm_start``, ``time_step``, ``boundary``, ``edge_order``: the large-grid
        choice (float32, "order", "local", "nondecreasing", "first") when ``ndim >= 4``, else
        float64, "none", "global", "linear", "scheme" (what a solve did before these settings
        existed). With ``ndim`` None (a caller that does not know its grid) ``dtype`` "auto" is
        float64 and the others stay as they are.
        """
        large = ndim is not None and ndim >= LARGE_GRID_DIM
        out = {}
        if self.dtype == "auto":
            out["dtype"] = "float32" if large else "float64"
        if ndim is not None:
            if self.warm_start == "auto":
                out["warm_start"] = "order" if large else "none"
            if self.time_step == "auto":
                out["time_step"] = "local" if large else "global"
            if self.boundary == "auto":
                out["boundary"] = "nondecreasing" if large else "linear"
            if self.edge_order == "auto":
                out["edge_order"] = "first" if large else "scheme"
        return self.replace(**out) if out else self

    def replace(self, **overrides) -> "SolverSettings":
        """A validated copy with some fields changed; unknown names raise ValueError."""
        return replace_validated(self, "solver", **overrides)

    def to_dict(self) -> dict:
        """JSON-serializable copy of the fields."""
        return asdict(self)
