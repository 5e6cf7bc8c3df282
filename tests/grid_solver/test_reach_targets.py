"""The drone's and Lunar Lander's reach targets (configs/*.yaml `reach:`), as ``ndclf solve``
builds them: their product implies the task's success, each can be held by its subsystem, and the
drone's z grid matches the state-constrained bang-bang time.

Mutations tried (each fails a test here): the drone's per-axis tolerances without the 1/√3 (the
product's corner has ‖v‖ = 0.34 m/s > 0.2); a box-shaped (axis-aligned) ellipse instead of the
LQR one (holding rate > 0); ``holdable_ellipsoid`` ignoring the holding check; the Lunar Lander
target centred at the origin instead of the model's hover (not an equilibrium: ω̇ = b₁u₁ ≠ 0);
``stay_in_box`` not passed to the solve (z from 3 m: 1.06 s instead of 1.28 s).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
import torch

from ndclf.config import load_config
from ndclf.grid_solver.reach import EllipsoidTarget, holding_rate
from ndclf.systems import get_system

ROOT = Path(__file__).resolve().parents[2]


def _targets(name):
    from ndclf.commands.solve import subsystem_reach_targets
    cfg = load_config(str(ROOT / "configs" / f"{name}.yaml"))
    system = get_system(cfg.system)
    lazy = subsystem_reach_targets(cfg, system)
    return cfg, system, {k: v.get() for k, v in lazy.items()}


@pytest.fixture(scope="module")
def drone_targets():
    return _targets("drone")


@pytest.fixture(scope="module")
def lander_targets():
    return _targets("lunar_lander")


def _extremes(t: EllipsoidTarget) -> list[torch.Tensor]:
    """The points of the ellipsoid farthest along ± each state axis."""
    Minv = torch.linalg.inv(t.matrix)
    out = []
    for i in range(t.dim):
        step = Minv[:, i] / Minv[i, i].sqrt()
        out += [t.centre + step, t.centre - step]
    return out


def test_drone_product_target_implies_success(drone_targets):
    from ndclf.systems.drone import DroneTask

    cfg, system, targets = drone_targets
    task = DroneTask(cfg.env_settings)
    groups = [system.subsystem_spec(n).states for n in targets]
    # every combination of the three subsystems' extreme points (largest |p|, |v|, |θ|, |ω|),
    # plus random boundary points, as float32 states as the env holds them
    points = [_extremes(t) for t in targets.values()]
    gen = torch.Generator().manual_seed(1)
    rand = [t.boundary_points(300, gen) for t in targets.values()]
    states = []
    for combo in itertools.product(*points):
        x = torch.zeros(10, dtype=torch.float64)
        for g, z in zip(groups, combo):
            x[list(g)] = z
        states.append(x)
    x = torch.zeros(300, 10, dtype=torch.float64)
    for g, z in zip(groups, rand):
        x[:, list(g)] = z
    states = torch.cat([torch.stack(states), x]).float()
    for t, z in zip(targets.values(), rand):
        assert float(t.radius(z).max()) == pytest.approx(1.0)
    assert bool(task.success(states).all())
    # the velocity bound binds: the product's corner sits at ‖v‖ just below 0.2 m/s
    speed = math.sqrt(sum(float(t.extents[1]) ** 2 for t in targets.values()))
    assert 0.19 < speed <= task.settings.velocity_tolerance
    # attitude and rates are bounded by the ellipsoid too (no free direction)
    x_target = targets["x_vx_thx_wx"]
    assert 0.0 < float(x_target.extents[2]) < 0.35 and 0.0 < float(x_target.extents[3]) < 2.8


@pytest.mark.parametrize("which", ["drone", "lander"])
def test_targets_can_be_held(which, drone_targets, lander_targets):
    cfg, system, targets = drone_targets if which == "drone" else lander_targets
    for name, t in targets.items():
        sub = system.subsystem(name)
        assert holding_rate(sub, t, samples=20000, seed=7) < 0, name
        # and in simulation: from boundary points, the control that descends r keeps r <= 1
        # over 0.4 s (bang-bang at 0.2 ms: it chatters on the boundary by a step's worth, 6% at
        # 1 ms, 0.5% at 0.3 ms, 0.04% at 0.1 ms on the drone's x axis)
        z = t.boundary_points(200, torch.Generator().manual_seed(3))
        dt, worst = 2e-4, 0.0
        for _ in range(2000):
            grad = (z - t.centre) @ t.matrix
            u = sub.optimal_control(z, grad)
            z = z + dt * sub.dynamics(z, u)
            worst = max(worst, float(t.radius(z).max()))
        assert worst < 1.02, (name, worst)


def test_lunar_lander_targets_are_consistent_with_landing(lander_targets):
    from ndclf.systems.lunar_lander import (LANDING_HEIGHT, LANDING_SPEED, LANDING_SPIN,
                                            LANDING_TILT, hover_equilibrium)

    cfg, system, targets = lander_targets
    env = cfg.env_settings
    theta, u1, u2 = hover_equilibrium()
    full = torch.tensor([[0.0, 0.0, 0.0, 0.0, theta, 0.0]], dtype=torch.float64)
    assert float(system.dynamics(full, torch.tensor([[u1, u2]], dtype=torch.float64)).abs().max()) \
        < 1e-12  # the hover is an exact equilibrium of the identified model
    assert 0.5 < u1 < 0.65 and abs(theta) < 1e-3 and abs(u2) < 1e-3
    tx, ty = targets["x_vx_theta_omega"], targets["y_vy_theta_omega"]
    for t in (tx, ty):
        assert float(t.centre[2]) == pytest.approx(theta)
        ext = t.extents
        assert float(ext[1]) <= LANDING_SPEED + 1e-12
        assert abs(theta) + float(ext[2]) <= LANDING_TILT + 1e-12
        assert float(ext[3]) <= LANDING_SPIN + 1e-12
    assert float(tx.extents[0]) <= env.pad_half_width / 2 and float(ty.extents[0]) <= LANDING_HEIGHT
    # big enough for the grids to resolve (their spacings: 0.5 m, 0.5 m/s, 0.1 rad, 0.2 rad/s)
    assert float(tx.extents[1]) > 0.4 and float(tx.extents[2]) > 0.1 and float(tx.extents[3]) > 0.2


def test_drone_z_grid_matches_the_state_constrained_bang_bang_time(drone_targets, tmp_path):
    # ż = vz, v̇z = k_T u − g with u ∈ [0, 2g]: down at g, braking at 1.2 g, |vz| <= 3 m/s kept
    # (the env terminates beyond): from rest at z0 the time to the origin is the bang-bang
    # (coast at 3 m/s where the peak speed would exceed it)
    from ndclf.commands.solve import solve_reach_one
    from ndclf.grid_solver import ValueGrid

    cfg, system, targets = drone_targets
    assert cfg.reach.stay_in_box
    spec = cfg.reach.grid_for(next(s for s in cfg.subsystems if s.name == "z_vz"))
    row = solve_reach_one(system.subsystem("z_vz"), spec, cfg.solver_for(spec), targets["z_vz"],
                          tmp_path / "reach_z_vz.pt", cfg.reach.horizon, stay_in_box=True)
    assert row["converged"] and row["constrained_fraction"] > 0.1
    vg = ValueGrid.load(tmp_path / "reach_z_vz.pt")
    g = 9.81
    down, up = g, 1.2 * g

    def bang_bang(z0, vmax=3.0):
        a1, a2 = (down, up) if z0 > 0 else (up, down)
        z0 = abs(z0)
        if math.sqrt(2 * z0 * a1 * a2 / (a1 + a2)) <= vmax:
            return math.sqrt(2 * z0 * (a1 + a2) / (a1 * a2))
        return vmax / a1 + vmax / a2 + (z0 - vmax ** 2 / (2 * a1) - vmax ** 2 / (2 * a2)) / vmax

    z0 = torch.tensor([1.5, 2.0, 3.0, -0.5], dtype=torch.float64)
    T = vg(torch.stack([z0, torch.zeros_like(z0)], -1))
    exact = torch.tensor([bang_bang(float(z)) for z in z0], dtype=torch.float64)
    assert float((T - exact).abs().max()) < 0.02, (T, exact)


def test_a_set_that_cannot_be_held_is_refused():
    # the drone's x axis: with cheap control (ρ = 1e-4) the LQR ellipse inside the box is
    # tilted so that on part of its boundary no admissible tilt command points inward (holding
    # rate ≈ +49 /s): refused; with ρ = 1e4 it is held
    from ndclf.grid_solver.reach import holdable_ellipsoid
    from ndclf.systems.drone import reach_targets

    sub = get_system("drone").subsystem("x_vx_thx_wx")
    spec = reach_targets()["x_vx_thx_wx"]
    with pytest.raises(ValueError, match="can be held"):
        holdable_ellipsoid(sub, **spec, weights=(1e-4,))
    held = holdable_ellipsoid(sub, **spec, weights=(1e4,))
    assert held.info["holding_rate"] < 0 and held.info["rho"] == 1e4
    loose = EllipsoidTarget(held.centre, held.matrix)  # same set: the rate is the set's own
    assert holding_rate(sub, loose) == pytest.approx(held.info["holding_rate"])
