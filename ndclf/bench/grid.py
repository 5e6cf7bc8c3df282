"""``ndclf bench grid``: the grid CLVF solver against hj_reachability, in one run.

For each problem (2D Dubins (x₁, θ), 3D Dubins, 4D drone (x, vx, θx, ωx)) and scheme order
(first order + forward Euler = hj "low"; WENO5 + TVD-RK3 = hj "very_high") both solvers march the
same CLVF from V = g for the same number of steps of the same time step (per-node Lax-Friedrichs bounds,
linear-extrapolation boundaries, V ← max(V, g), the same pinned nodes) and we print point-updates
per second (grid points × steps / s), their ratio and the max difference of the two values.

hj_reachability has no CLVF mode: γV is added to its Hamiltonian (a dynamics subclass) and
max(V, g) plus the pins are its value post-processor. Both run on one CPU thread (XLA's thread
pool is switched off before jax is imported) so that the ratio compares implementations, not core
counts. Needs the optional bench extra: ``pip install hj-reachability jax jaxlib``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from pathlib import Path

import torch

PROBLEMS = ("dubins2d", "dubins3d", "drone4d")
SCHEMES = {"first": ("first", 1, "low"), "weno5": ("weno5", 3, "very_high")}
GAMMA = 0.2


def add_arguments(parser) -> None:
    """Arguments of ``ndclf bench grid``."""
    parser.add_argument("--quick", action="store_true", help="smaller grids (a smoke run)")
    parser.add_argument("--json", metavar="PATH", help="also write the rows as a JSON list")
    parser.add_argument("--problems", nargs="+", choices=PROBLEMS, default=list(PROBLEMS))
    parser.add_argument("--schemes", nargs="+", choices=list(SCHEMES), default=list(SCHEMES))
    parser.add_argument("--steps", type=int, default=None,
                        help="time steps to time per solver (default: by problem size)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--no-compile", action="store_true", help="time ndclf eager only")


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


def _time_ndclf(step, V0, active, steps: int) -> tuple[torch.Tensor, float]:
    V, a = step(V0, active)  # warm-up (and compilation)
    V, a = V0, active
    start = time.perf_counter()
    for _ in range(steps):
        V, a = step(V, a)
    return V, time.perf_counter() - start


def run_case(name: str, scheme_key: str, quick: bool, steps: int | None, dtype_name: str,
             compile_: bool) -> dict:
    """Benchmark one problem and scheme; returns the report row."""
    import hj_reachability as hj
    import jax
    import jax.numpy as jnp
    import numpy as np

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
    step = make_step(dyn, grid, g, pinned, GAMMA, dt, threshold, scheme, rk)
    active = (~pinned).to(dtype)
    V_eager, eager_time = _time_ndclf(step, g.clone(), active, steps)
    row_mode, fast_time, V = "eager", eager_time, V_eager
    compile_time = None
    if compile_:
        t0 = time.perf_counter()
        cstep = torch.compile(step, dynamic=False)
        try:
            cstep(g.clone(), active)
            compile_time = time.perf_counter() - t0
            V_c, c_time = _time_ndclf(cstep, g.clone(), active, steps)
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
            "dtype": dtype_name, "bandwidth_bound_pts_per_s": 2e9}


def _print_row(r: dict) -> None:
    print(f"{r['problem']:<9} {r['ndim']}D {r['scheme']:<11} {r['points']:>9d} pts  "
          f"ndclf {r['ndclf_pts_per_s']:.3g}/s ({r['ndclf_mode']}; eager "
          f"{r['ndclf_eager_pts_per_s']:.3g}/s)  hj {r['hj_pts_per_s']:.3g}/s  "
          f"ratio {r['ratio']:.2f}x  max|ΔV| {r['max_abs_diff']:.2e} (range {r['value_range']:.3g})",
          flush=True)


def main(args) -> int:
    """Run the benchmark; print one line per case; optionally write ``--json``."""
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false "
                                       "intra_op_parallelism_threads=1")
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    torch.set_num_threads(1)
    try:
        import hj_reachability  # noqa: F401
        import jax
    except ImportError:
        print("ndclf bench grid needs the bench extra: pip install hj-reachability jax jaxlib")
        return 2
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    rows = []
    for name in args.problems:
        for scheme in args.schemes:
            row = run_case(name, scheme, args.quick, args.steps, args.dtype, not args.no_compile)
            _print_row(row)
            rows.append(row)
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w") as fh:
            json.dump(rows, fh, indent=2)
        os.replace(tmp, path)
    return 0
