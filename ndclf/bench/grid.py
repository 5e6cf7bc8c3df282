"""``ndclf bench grid``: the grid CLVF solver against hj_reachability, in one run.

Two kinds of rows.

**Throughput** (``--problems``). For each problem (2D Dubins (x₁, θ), 3D Dubins, 4D drone
(x, vx, θx, ωx)) and scheme order (first order + forward Euler = hj "low"; WENO5 + TVD-RK3 = hj
"very_high") both solvers march the same CLVF from V = g for the same number of steps of the same
time step (per-node Lax-Friedrichs bounds, linear-extrapolation boundaries, V ← max(V, g), the same
pinned nodes) and we print point-updates per second (grid points × steps / s), their ratio and the
max difference of the two values.

hj_reachability has no CLVF mode: γV is added to its Hamiltonian (a dynamics subclass) and
max(V, g) plus the pins are its value post-processor. Both run on one CPU thread (XLA's thread
pool is switched off before jax is imported) so that the ratio compares implementations, not core
counts. Each row also gives the peak memory of one ndclf step (:func:`step_memory`): the bytes
of the arrays the march holds (V, g, the pins, the dynamics, the time steps) plus the largest
amount allocated at once during the step, in bytes and in grid-sized arrays (bytes / (points ·
itemsize)), eager and compiled. These rows need the optional bench extra: ``pip install
hj-reachability jax jaxlib``; without it they are skipped.

**Convergence** (``--converge``), on ndclf's default settings:

* ``product4d``: two independent double integrators (ẋᵢ = vᵢ, v̇ᵢ = uᵢ, |uᵢ| <= 1, each on
  [−3, 3] × [−2.5, 2.5]) with the target max(‖(x₁, v₁)‖, ‖(x₂, v₂)‖), γ = 0.2, on 31⁴ (17⁴
  with ``--quick``). Its exact CLVF is max(V₂(x₁, v₁), V₂(x₂, v₂)) with V₂ the 2D CLVF, here
  solved on a 2D grid of 4 × 5 times finer spacing whose nodes include the 4D grid's (and on a
  2 × 3 times finer one, to show the reference's own error). Reported: wall and CPU seconds to
  converge, steps per stage, the error against that reference (max, RMS, and max over the nodes
  at least 5 nodes from every box edge, relative to max V), peak memory of a final-grid step;
  and beside it hj_reachability marching the same
  CLVF cold at its ``very_high`` accuracy with the same residual test, up to
  ``--hj-max-seconds``.
* ``product5d``: the same two double integrators and a single integrator ẏ = u, |u| <= 1,
  y ∈ [−3, 3], target max(‖(x₁, v₁)‖, ‖(x₂, v₂)‖, |y|), on 21⁵ (11⁵ with ``--quick``); exact CLVF
  max(V₂, V₂, |y|) (|y| is the single integrator's CLVF while γ|y| <= 1). The 5D feasibility row:
  the same report, without the hj anchor.
* ``di2d``: the double integrator of issue 26 on [−3, 3] × [−2.5, 2.5] at 121 × 101, γ = 0.2
  and 0.5: converged or not, steps, time, the nodes the stall fallback moved to a lower
  scheme, the diverged nodes.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import torch

PROBLEMS = ("dubins2d", "dubins3d", "drone4d")
CONVERGE = ("product4d", "product5d", "di2d")
#: the box of each double integrator of the convergence cases: (x, v) in [−3, 3] × [−2.5, 2.5]
DI_LO, DI_HI = (-3.0, -2.5), (3.0, 2.5)
SCHEMES = {"first": ("first", 1, "low"), "weno5": ("weno5", 3, "very_high")}
GAMMA = 0.2


def add_arguments(parser) -> None:
    """Arguments of ``ndclf bench grid``."""
    parser.add_argument("--quick", action="store_true", help="smaller grids (a smoke run)")
    parser.add_argument("--json", metavar="PATH", help="also write the rows as a JSON list")
    parser.add_argument("--problems", nargs="*", choices=PROBLEMS, default=list(PROBLEMS),
                        help="throughput problems (none: give the flag alone)")
    parser.add_argument("--schemes", nargs="+", choices=list(SCHEMES), default=list(SCHEMES))
    parser.add_argument("--steps", type=int, default=None,
                        help="time steps to time per solver (default: by problem size)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--no-compile", action="store_true", help="time ndclf eager only")
    parser.add_argument("--converge", nargs="*", choices=CONVERGE, default=list(CONVERGE),
                        help="convergence cases on default settings (none: give the flag alone)")
    parser.add_argument("--hj-max-seconds", type=float, default=600.0,
                        help="wall-clock cap of hj_reachability's march on the product case")


def _problem(name: str, quick: bool):
    """(system, Grid, weights of the norm target) of a benchmark problem."""
    from ndclf.grid_solver import Grid
    from ndclf.systems.drone import drone
    from ndclf.systems.dubins import dubins_car

    if name == "dubins2d":
        sub = dubins_car().subsystem("x1_theta")
        n = (51, 36) if quick else (201, 144)
        return sub, Grid([-5.0, -math.pi], [5.0, math.pi], n, [False, True]), [1.0, 0.0]
    if name == "dubins3d":
        n = (31, 31, 24) if quick else (101, 101, 72)
        return (dubins_car(), Grid([-5.0, -5.0, -math.pi], [5.0, 5.0, math.pi], n,
                                   [False, False, True]), [1.0, 1.0, 0.0])
    sub = drone().subsystem("x_vx_thx_wx")
    n = 21 if quick else 51
    return sub, Grid(sub.state_lo.tolist(), sub.state_hi.tolist(), [n] * 4), [1.0] * 4


def _hj_dynamics(name: str, gamma: float):
    import hj_reachability as hj
    import jax.numpy as jnp

    import importlib

    drone_model = importlib.import_module("ndclf.systems.drone")
    dubins_model = importlib.import_module("ndclf.systems.dubins")

    class CLVFDynamics(hj.ControlAndDisturbanceAffineDynamics):
        """Control-affine dynamics whose Hamiltonian carries the CLVF term γV."""

        def __init__(self, f, G, umax, n):
            self._f, self._G, self._n = f, G, n
            super().__init__(control_mode="min", disturbance_mode="max",
                             control_space=hj.sets.Box(-jnp.array(umax), jnp.array(umax)),
                             disturbance_space=hj.sets.Box(jnp.zeros(1), jnp.zeros(1)))

        def open_loop_dynamics(self, state, time):
            return self._f(state)

        def control_jacobian(self, state, time):
            return self._G(state)

        def disturbance_jacobian(self, state, time):
            return jnp.zeros((self._n, 1))

        def hamiltonian(self, state, time, value, grad_value):
            return super().hamiltonian(state, time, value, grad_value) + gamma * value

    if name == "dubins2d":
        v, w = dubins_model.SPEED, dubins_model.MAX_TURN_RATE
        return CLVFDynamics(lambda s: jnp.array([v * jnp.cos(s[1]), 0.0]),
                            lambda s: jnp.array([[0.0], [1.0]]), [w], 2)
    if name == "dubins3d":
        v, w = dubins_model.SPEED, dubins_model.MAX_TURN_RATE
        return CLVFDynamics(lambda s: jnp.array([v * jnp.cos(s[2]), v * jnp.sin(s[2]), 0.0]),
                            lambda s: jnp.array([[0.0], [0.0], [1.0]]), [w], 3)
    gr, p0, p1, q0 = drone_model.GRAVITY, drone_model.P0, drone_model.P1, drone_model.Q0
    return CLVFDynamics(
        lambda s: jnp.array([s[1], gr * jnp.tan(s[2]), -p1 * s[2] + s[3], -p0 * s[2]]),
        lambda s: jnp.array([[0.0], [0.0], [0.0], [q0]]), [drone_model.MAX_TILT_COMMAND], 4)


def _time_ndclf(step, V0, steps: int) -> tuple[torch.Tensor, float]:
    V, _ = step(V0.clone())  # warm-up (and compilation)
    V = V0.clone()
    start = time.perf_counter()
    for _ in range(steps):
        V, _ = step(V)
    return V, time.perf_counter() - start


def allocation_peak(fn) -> int:
    """Largest number of bytes allocated at once, above what was live before, while ``fn()`` runs.

    Read from the torch profiler's allocator events (``profile_memory``), which see every CPU
    (and CUDA) allocation of eager ops and of torch.compile'd kernels alike; the output of
    ``fn`` counts until it is dropped.
    """
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        out = fn()
        del out
    current = peak = 0
    events = sorted((e for e in prof.profiler.kineto_results.events() if e.name() == "[memory]"),
                    key=lambda e: e.start_ns())
    for e in events:
        current += e.nbytes()
        peak = max(peak, current)
    return peak


def held_bytes(tensors) -> int:
    """Bytes of the distinct storages among ``tensors`` (None entries are skipped)."""
    seen, total = set(), 0
    for t in tensors:
        if t is None:
            continue
        key = (t.untyped_storage().data_ptr(), t.device)
        if key not in seen:
            seen.add(key)
            total += t.untyped_storage().nbytes()
    return total


def dynamics_tensors(dyn) -> list:
    """The tensors a :class:`~ndclf.grid_solver.hamiltonian.GridDynamics` holds."""
    out = list(dyn.drift) + list(dyn.alpha)
    for col in list(dyn.gain) + list(dyn.velocities):
        out += list(col)
    return out


def step_memory(step, V: torch.Tensor, held: list) -> dict:
    """Peak memory of one march step ``step(V) -> (V_new, ...)``.

    ``held`` are the arrays the march keeps between steps besides V (g, the pins, the dynamics,
    the time steps). Returns bytes held, the step's allocation peak, their sum, and the sum in
    grid-sized arrays of V's dtype.
    """
    peak = allocation_peak(lambda: step(V))
    kept = held_bytes([V] + list(held))
    array = V.numel() * V.element_size()
    return {"held_bytes": kept, "step_peak_bytes": peak, "peak_bytes": kept + peak,
            "grid_arrays": (kept + peak) / array}


def run_case(name: str, scheme_key: str, quick: bool, steps: int | None, dtype_name: str,
             compile_: bool) -> dict:
    """Benchmark one problem and scheme; returns the report row."""
    import hj_reachability as hj
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ndclf.grid_solver import SolverSettings
    from ndclf.grid_solver.clvf import make_step
    from ndclf.grid_solver.hamiltonian import grid_dynamics
    from ndclf.grid_solver.pinning import pin_mask
    from ndclf.grid_solver.targets import weighted_norm, weighted_norm_on_grid

    scheme, rk, accuracy = SCHEMES[scheme_key]
    system, grid, weights = _problem(name, quick)
    dtype = getattr(torch, dtype_name)
    goal = [0.0] * grid.ndim
    g = weighted_norm_on_grid(grid, goal, weights, dtype)
    pinned, _ = pin_mask(system, grid, g, weighted_norm(grid, goal, weights), 1.5)
    # hj's "global" Lax-Friedrichs takes the costate box globally but evaluates the bound per
    # state; for bounds that do not depend on the costate that is ndclf's "local" dissipation.
    dyn = grid_dynamics(system, grid, dissipation="local", dtype=dtype)
    cfl = 0.75
    dt = cfl / dyn.max_rate(grid.spacing)  # hj's CFL step (no γ term in the bound)
    threshold = 1e6  # no freezing here: hj_reachability has none
    if steps is None:
        work = grid.num_points * (3 if rk == 3 else 1)
        steps = max(2, min(50, int(4e7 / work)))

    # hj_reachability
    hj_grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array(grid.lo), np.array(grid.hi)), grid.shape,
        boundary_conditions=tuple(hj.boundary_conditions.periodic if p else
                                  hj.boundary_conditions.extrapolate for p in grid.periodic))
    jdtype = jnp.float32 if dtype_name == "float32" else jnp.float64
    g_j = jnp.asarray(g.numpy(), dtype=jdtype)
    pin_j = jnp.asarray(pinned.numpy())
    settings = hj.SolverSettings.with_accuracy(
        accuracy, CFL_number=cfl,
        value_postprocessor=lambda t, v: jnp.where(pin_j, g_j, jnp.maximum(v, g_j)))
    dynamics = _hj_dynamics(name, GAMMA)
    target_time = -steps * dt * (1 - 1e-6)  # land on the last step, not one tiny extra
    hj_step = lambda v: hj.step(settings, dynamics, hj_grid, 0.0, v, target_time,  # noqa: E731
                                progress_bar=False)
    jax.block_until_ready(hj_step(g_j))
    start = time.perf_counter()
    hj_values = jax.block_until_ready(hj_step(g_j))
    hj_time = time.perf_counter() - start

    # ndclf
    step_settings = SolverSettings(scheme=scheme, rk_order=rk, boundary="linear")
    step = make_step(dyn, grid, g, pinned, GAMMA, dt, threshold, step_settings)
    V_eager, eager_time = _time_ndclf(step, g, steps)
    row_mode, fast_time, V = "eager", eager_time, V_eager
    held = [g, pinned] + dynamics_tensors(dyn)
    memory = {"eager": step_memory(step, g.clone(), held)}
    compile_time = None
    if compile_:
        t0 = time.perf_counter()
        fused = make_step(dyn, grid, g, pinned, GAMMA, dt, threshold, step_settings,
                          compile="step" if scheme == "first" else "axis")  # as the march does
        cstep = lambda W: fused(W, True)  # noqa: E731 - the march's compiled step, rate included
        try:
            cstep(g.clone())
            compile_time = time.perf_counter() - t0
            V_c, c_time = _time_ndclf(cstep, g, steps)
            memory["compiled"] = step_memory(cstep, g.clone(), held)
            if c_time < eager_time:
                row_mode, fast_time, V = "compiled", c_time, V_c
        except Exception as exc:  # noqa: BLE001 - report and keep the eager figure
            print(f"  torch.compile failed ({type(exc).__name__}: {exc}); eager figures only")
    points = grid.num_points
    nd_rate, hj_rate = points * steps / fast_time, points * steps / hj_time
    diff = float(np.abs(V.double().numpy() - np.asarray(hj_values, dtype=np.float64)).max())
    return {"problem": name, "ndim": grid.ndim, "scheme": f"{scheme}+rk{rk}", "points": points,
            "steps": steps, "ndclf_pts_per_s": nd_rate, "hj_pts_per_s": hj_rate,
            "ratio": nd_rate / hj_rate, "max_abs_diff": diff, "ndclf_mode": row_mode,
            "ndclf_eager_pts_per_s": points * steps / eager_time,
            "compile_seconds": compile_time, "value_range": float(V.max() - V.min()),
            "dtype": dtype_name, "bandwidth_bound_pts_per_s": 2e9, "memory": memory}


def double_integrators(count: int, singles: int = 0):
    """``count`` independent double integrators and ``singles`` single integrators, state
    (x₁, v₁, …, x_c, v_c, y₁, …, y_s): ẋᵢ = vᵢ, v̇ᵢ = uᵢ, ẏⱼ = u_{c+j}, every |u| <= 1
    (a :class:`~ndclf.systems.ControlAffineSystem`; no state shares a control)."""
    from ndclf.systems import ControlAffineSystem

    def drift(x):
        f = torch.zeros_like(x)
        f[..., 0:2 * count:2] = x[..., 1:2 * count:2]
        return f

    def gain(x):
        G = torch.zeros(*x.shape, count + singles, dtype=x.dtype, device=x.device)
        for j in range(count):
            G[..., 2 * j + 1, j] = 1.0
        for j in range(singles):
            G[..., 2 * count + j, count + j] = 1.0
        return G

    name = f"double_integrator_x{count}" + (f"_integrator_x{singles}" if singles else "")
    return ControlAffineSystem(2 * count + singles, count + singles, drift=drift,
                               control_matrix=gain, control_lo=[-1.0] * (count + singles),
                               control_hi=[1.0] * (count + singles), name=name)


def product_target(x: torch.Tensor) -> torch.Tensor:
    """max(‖(x₁, v₁)‖, ‖(x₂, v₂)‖, |y₁|, …) for states ``(batch, 4 + s)`` (two double
    integrators, then s single integrators)."""
    pairs = torch.maximum(x[:, 0:2].norm(dim=-1), x[:, 2:4].norm(dim=-1))
    return torch.maximum(pairs, x[:, 4:].abs().amax(dim=-1)) if x.shape[1] > 4 else pairs


def _cpu_seconds() -> float:
    import resource

    own, kids = (resource.getrusage(resource.RUSAGE_SELF),
                 resource.getrusage(resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(fn):
    wall, cpu = time.perf_counter(), _cpu_seconds()
    out = fn()
    return out, time.perf_counter() - wall, _cpu_seconds() - cpu


def _reference_2d(n: int, factors: tuple[int, int]):
    """The 2D double-integrator CLVF (γ = 0.2, default settings) on a grid ``factors`` times finer
    than ``n`` nodes per axis, and its values at the ``n × n`` subgrid nodes."""
    from ndclf.grid_solver import Grid, solve_clvf

    fine = Grid(DI_LO, DI_HI, [(n - 1) * factors[0] + 1, (n - 1) * factors[1] + 1])
    vg, wall, cpu = _timed(lambda: solve_clvf(double_integrators(1), fine, gamma=GAMMA,
                                              progress=False))
    sub = vg.values[::factors[0], ::factors[1]].double()
    return sub, {"shape": list(fine.shape), "converged": vg.converged, "iterations": vg.iterations,
                 "wall_s": wall, "cpu_s": cpu, "lower_order_nodes": vg.extras["lower_order_nodes"]}


def _final_step_memory(system, grid, vg) -> dict:
    """Peak memory of one step of the solve's final march (its settings and grid, the
    first-order edge band included, a stall fallback's extra masks not), eager and, if that
    march was compiled, compiled."""
    from ndclf.grid_solver import SolverSettings
    from ndclf.grid_solver.clvf import edge_band, make_step, time_steps
    from ndclf.grid_solver.derivatives import GHOST_WIDTH
    from ndclf.grid_solver.hamiltonian import grid_dynamics
    from ndclf.grid_solver.pinning import pin_mask
    from ndclf.grid_solver.targets import target_on_grid

    s = SolverSettings(**vg.settings)
    dtype = getattr(torch, s.dtype)
    g = target_on_grid(product_target, grid, dtype)
    dyn = grid_dynamics(system, grid, dissipation=s.dissipation, dtype=dtype)
    dt, _ = time_steps(dyn, grid, GAMMA, s.cfl, s.time_step, s.max_time)
    pinned, _ = pin_mask(system, grid, g, product_target, s.pin_radius)
    band = edge_band(grid, GHOST_WIDTH[s.scheme]) if s.edge_order == "first" else None
    fallback = [] if band is None else [(band, "first")]
    held = [g, pinned, band, dt if isinstance(dt, torch.Tensor) else None] + dynamics_tensors(dyn)
    V = vg.values.clone()
    out = {}
    for mode in ("eager", "compiled") if vg.extras.get("compiled") else ("eager",):
        compiled = "step" if s.scheme == "first" else "axis"
        step = make_step(dyn, grid, g, pinned, GAMMA, dt, vg.divergence_threshold, s, fallback,
                         compile=mode == "compiled" and compiled)
        step(V.clone(), True)  # compiles
        out[mode] = step_memory(lambda W: step(W, True), V, held)
    return out


def run_product(quick: bool, hj_seconds: float, hj_available: bool, singles: int = 0) -> dict:
    """The product case on default settings (module docstring): ``singles = 0`` is ``product4d``,
    ``singles = 1`` adds a single integrator (``product5d``, 21⁵; no hj anchor); its report row."""
    from ndclf.grid_solver import Grid, solve_clvf

    ndim = 4 + singles
    n = (17 if quick else 31) if singles == 0 else (11 if quick else 21)
    grid = Grid(DI_LO * 2 + (DI_LO[0],) * singles, DI_HI * 2 + (DI_HI[0],) * singles, [n] * ndim)
    system = double_integrators(2, singles)
    vg, wall, cpu = _timed(lambda: solve_clvf(system, grid, gamma=GAMMA, target=product_target,
                                              progress=False))
    ref, ref_info = _reference_2d(n, (4, 5))
    check, check_info = _reference_2d(n, (2, 3))
    exact = torch.maximum(ref[:, :, None, None], ref[None, None, :, :])
    for j in range(singles):
        # ẏ = u, |u| <= 1, target |y|: moving straight to 0 keeps e^{γt}|y(t)| non-increasing while
        # γ|y| <= 1 (|y| <= 3 here, γ = 0.2), so the CLVF is |y| itself
        y = grid.axis(4 + j).abs()
        exact = torch.maximum(exact.unsqueeze(-1), y.view(*([1] * exact.ndim), -1))
    scale = float(exact.max())

    idx = torch.arange(n)
    edge = torch.minimum(idx, n - 1 - idx)
    depth = edge.view(*([1] * (ndim - 1)), n)
    for axis in range(ndim - 1):
        depth = torch.minimum(depth, edge.view(*([1] * axis), n, *([1] * (ndim - 1 - axis))))
    interior = depth.expand(*grid.shape) >= 5  # nodes at least 5 nodes from every box edge

    def errors(values):
        d = (values.double() - exact).abs()
        return {"max_rel": float(d.max()) / scale, "rms_rel": float(d.pow(2).mean().sqrt()) / scale,
                "interior_max_rel": float(d[interior].max()) / scale if interior.any() else None}

    row = {"case": f"product{ndim}d", "shape": list(grid.shape), "points": grid.num_points,
           "gamma": GAMMA, "settings": "default", "converged": vg.converged,
           "residual": vg.residual, "iterations": vg.iterations, "wall_s": wall, "cpu_s": cpu,
           "stages": vg.extras["stages"], "lower_order_nodes": vg.extras["lower_order_nodes"],
           "dtype": str(vg.values.dtype).replace("torch.", ""), "error": errors(vg.values),
           "reference": ref_info, "reference_check": check_info,
           "reference_vs_check_max_rel": float((ref - check).abs().max()) / scale,
           "memory": _final_step_memory(system, grid, vg)}
    if hj_available and singles == 0:
        row["hj"] = _hj_converge(grid, system, hj_seconds, errors)
    return row


def _hj_converge(grid, system, max_seconds: float, errors) -> dict:
    """hj_reachability marching the product case cold to the same residual test (global CFL
    step, WENO5 + TVD-RK3 = its "very_high", float32), capped at ``max_seconds`` wall."""
    import hj_reachability as hj
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ndclf.grid_solver import SolverSettings
    from ndclf.grid_solver.hamiltonian import grid_dynamics
    from ndclf.grid_solver.pinning import pin_mask
    from ndclf.grid_solver.targets import target_on_grid

    s = SolverSettings()
    g = target_on_grid(product_target, grid, torch.float32)
    pinned, _ = pin_mask(system, grid, g, product_target, s.pin_radius)
    dyn = grid_dynamics(system, grid, dtype=torch.float32)
    dt = s.cfl / dyn.max_rate(grid.spacing)
    hj_grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array(grid.lo), np.array(grid.hi)), grid.shape,
        boundary_conditions=(hj.boundary_conditions.extrapolate,) * 4)
    g_j, pin_j = jnp.asarray(g.numpy()), jnp.asarray(pinned.numpy())
    settings = hj.SolverSettings.with_accuracy(
        "very_high", CFL_number=s.cfl,
        value_postprocessor=lambda t, v: jnp.where(pin_j, g_j, jnp.maximum(v, g_j)))
    dynamics = _hj_product_dynamics(GAMMA)

    def advance(v, steps):
        return jax.block_until_ready(hj.step(settings, dynamics, hj_grid, 0.0, v,
                                             -steps * dt * (1 - 1e-6), progress_bar=False))

    advance(g_j, 1)  # compile
    wall, cpu = time.perf_counter(), _cpu_seconds()
    v, steps, residual, free = g_j, 0, math.inf, ~pin_j
    while time.perf_counter() - wall < max_seconds:
        v = advance(v, s.check_interval - 1)
        w = advance(v, 1)
        steps += s.check_interval
        residual = float(jnp.max(jnp.where(free, jnp.abs(w - v), 0.0))) / dt
        v = w
        if residual < s.tol:
            break
    out = {"converged": residual < s.tol, "iterations": steps, "residual": residual,
           "wall_s": time.perf_counter() - wall, "cpu_s": _cpu_seconds() - cpu,
           "max_seconds": max_seconds, "error": errors(torch.from_numpy(np.array(v)))}
    return out


def _hj_product_dynamics(gamma: float):
    import hj_reachability as hj
    import jax.numpy as jnp

    class ProductDynamics(hj.ControlAndDisturbanceAffineDynamics):
        """Two double integrators, |u_i| <= 1, with the CLVF term γV in the Hamiltonian."""

        def __init__(self):
            super().__init__(control_mode="min", disturbance_mode="max",
                             control_space=hj.sets.Box(-jnp.ones(2), jnp.ones(2)),
                             disturbance_space=hj.sets.Box(jnp.zeros(1), jnp.zeros(1)))

        def open_loop_dynamics(self, state, time):
            return jnp.array([state[1], 0.0, state[3], 0.0])

        def control_jacobian(self, state, time):
            return jnp.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])

        def disturbance_jacobian(self, state, time):
            return jnp.zeros((4, 1))

        def hamiltonian(self, state, time, value, grad_value):
            return super().hamiltonian(state, time, value, grad_value) + gamma * value

    return ProductDynamics()


def run_di2d(quick: bool) -> list[dict]:
    """The 2D double integrator of issue 26 at γ = 0.2 and 0.5 on default settings."""
    from ndclf.grid_solver import Grid, solve_clvf

    grid = Grid(DI_LO, DI_HI, [61, 51] if quick else [121, 101])
    rows = []
    for gamma in (0.2, 0.5):
        vg, wall, cpu = _timed(lambda: solve_clvf(double_integrators(1), grid, gamma=gamma,
                                                  progress=False))
        rows.append({"case": "di2d", "shape": list(grid.shape), "gamma": gamma,
                     "settings": "default", "converged": vg.converged, "residual": vg.residual,
                     "iterations": vg.iterations, "wall_s": wall, "cpu_s": cpu,
                     "lower_order_nodes": vg.extras["lower_order_nodes"],
                     "fallback": vg.extras["fallback"],
                     "diverged_nodes": vg.extras["diverged_nodes"],
                     "max_value": float(vg.values.max()),
                     "divergence_threshold": vg.divergence_threshold})
    return rows


def _percent(x) -> str:
    return "n/a" if x is None else f"{100 * x:.2f}%"


def _print_converge(r: dict) -> None:
    head = (f"{r['case']:<9} {'x'.join(map(str, r['shape'])):<12} γ={r['gamma']:g} "
            f"{'converged' if r['converged'] else 'NOT converged'} residual {r['residual']:.2e} "
            f"{r['iterations']} steps  {r['wall_s']:.1f} s wall / {r['cpu_s']:.1f} s CPU  "
            f"lower-order nodes {r['lower_order_nodes']}")
    if r["case"] == "di2d":
        print(f"{head}  diverged nodes {r['diverged_nodes']}", flush=True)
        return
    stages = ", ".join(f"{'x'.join(map(str, st['shape']))} {st['scheme']} {st['iterations']}"
                       for st in r["stages"])
    print(f"{head}\n  stages: {stages}\n  error vs exact: max {100 * r['error']['max_rel']:.2f}%"
          f", rms {100 * r['error']['rms_rel']:.2f}%, max at 5+ nodes from the box edges "
          f"{_percent(r['error']['interior_max_rel'])} of max V (reference "
          f"{r['reference']['shape']}"
          f", its gap to {r['reference_check']['shape']}: "
          f"{100 * r['reference_vs_check_max_rel']:.2f}%)\n  peak memory of a final-grid step: "
          f"{_memory_text(r['memory'])}", flush=True)
    if "hj" in r:
        h = r["hj"]
        print(f"  hj_reachability cold: {'converged' if h['converged'] else 'NOT converged'} "
              f"after {h['iterations']} steps, {h['wall_s']:.1f} s wall / {h['cpu_s']:.1f} s CPU "
              f"(cap {h['max_seconds']:.0f} s), residual {h['residual']:.2e}, error max "
              f"{100 * h['error']['max_rel']:.2f}%", flush=True)


def _print_row(r: dict) -> None:
    print(f"{r['problem']:<9} {r['ndim']}D {r['scheme']:<11} {r['points']:>9d} pts  "
          f"ndclf {r['ndclf_pts_per_s']:.3g}/s ({r['ndclf_mode']}; eager "
          f"{r['ndclf_eager_pts_per_s']:.3g}/s)  hj {r['hj_pts_per_s']:.3g}/s  "
          f"ratio {r['ratio']:.2f}x  max|ΔV| {r['max_abs_diff']:.2e} (range {r['value_range']:.3g})"
          f"  peak memory {_memory_text(r['memory'])}", flush=True)


def _memory_text(memory: dict) -> str:
    return ", ".join(f"{mode} {m['grid_arrays']:.1f} arrays ({m['peak_bytes'] / 2**20:.1f} MiB)"
                     for mode, m in memory.items())


def main(args) -> int:
    """Run the benchmark; print one line per case; optionally write ``--json``."""
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false "
                                       "intra_op_parallelism_threads=1")
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    torch.set_num_threads(1)
    try:
        import hj_reachability  # noqa: F401
        import jax
        hj_available = True
    except ImportError:
        hj_available = False
        print("hj_reachability is not installed (pip install hj-reachability jax jaxlib): "
              "throughput rows and the hj anchor are skipped")
    if hj_available and args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    rows = []
    for name in args.problems if hj_available else []:
        for scheme in args.schemes:
            row = run_case(name, scheme, args.quick, args.steps, args.dtype, not args.no_compile)
            _print_row(row)
            rows.append(row)
    for case in args.converge:
        if case == "di2d":
            found = run_di2d(args.quick)
        else:
            found = [run_product(args.quick, args.hj_max_seconds, hj_available,
                                 singles=int(case[len("product")]) - 4)]
        for row in found:
            _print_converge(row)
            rows.append(row)
    if args.json:
        path = Path(args.json)
        from ndclf.files import atomic_write_text
        from ndclf.provenance import provenance
        prov = provenance()  # a list of rows: each row carries it
        atomic_write_text(path, json.dumps([{**r, "provenance": prov} for r in rows], indent=2))
    return 0
