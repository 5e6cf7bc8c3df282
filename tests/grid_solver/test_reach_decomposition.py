"""Minimum time under decomposition: maxᵢ Tᵢ against the full grid's T (facts §9).

For subsystems that share no states or controls and targets each can hold, the minimum time to the
product of the targets is exactly maxᵢ Tᵢ; with a shared control, or a target that cannot be
held, it is only a lower bound. Checked through the pipeline a user runs: a system file, a config
with a ``reach:`` section (``targets`` for every subsystem, ``full: true``), ``ndclf solve
--reach-only``, and the potentials ``rl.shaping: reach`` (maxᵢ Tᵢ) and ``reach_full`` (the full T)
as :func:`ndclf.rl.potentials.load_potential` loads them.

Mutations tried (each fails a test here): ``load_potential``'s reach combination ``max`` replaced
by ``sum`` (W is then up to 2x the full T); the subsystem targets replaced by ones that cannot be
held (discs around a moving point, vᵢ = 0.5: the full T exceeds the max by up to the horizon);
``holdable_ellipsoid`` accepting a set whose holding rate is ≥ 0; the reach-avoid line
``V ← max(V, c)`` dropped (the constrained time 3.05 s read as the free 1.67 s); ``--reach-only``
also solving the CLVF grids; the product target taking the min instead of the max.
"""

from __future__ import annotations

import argparse
import json
import math
import textwrap

import pytest
import torch
import yaml

from ndclf.grid_solver import Grid, solve_reach_time
from ndclf.grid_solver.reach import (EllipsoidTarget, box_constraint, holdable_ellipsoid,
                                     holding_rate, product_target)
from ndclf.systems import ControlAffineSystem, SubsystemSpec

FAST = {"progress": False, "compile": False}

# Two double integrators, (x1, v1) with u1 and (x2, v2) with u2, |u| <= 1: no shared controls.
DECOUPLED = '''
import torch
from ndclf.systems import ControlAffineSystem, SubsystemSpec

def make_system():
    def drift(x):
        return torch.stack([x[..., 1], torch.zeros_like(x[..., 0]), x[..., 3],
                            torch.zeros_like(x[..., 0])], -1)
    def control_matrix(x):
        G = torch.zeros(*x.shape, 2, dtype=x.dtype)
        G[..., 1, 0] = 1.0
        G[..., 3, 1] = 1.0
        return G
    return ControlAffineSystem(
        state_dim=4, control_dim=2, drift=drift, control_matrix=control_matrix,
        control_lo=[-1.0, -1.0], control_hi=[1.0, 1.0], name="two_double_integrators",
        state_lo=[-1.0] * 4, state_hi=[1.0] * 4,
        decomposition=[SubsystemSpec("a", (0, 1), (0,)), SubsystemSpec("b", (2, 3), (1,))])
'''

# Two single integrators driven by one control: ẋ1 = ẋ2 = u (x1 − x2 never changes).
SHARED = '''
import torch
from ndclf.systems import ControlAffineSystem, SubsystemSpec

def make_system():
    return ControlAffineSystem(
        state_dim=2, control_dim=1, drift=lambda x: torch.zeros_like(x),
        control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
        control_lo=[-1.0], control_hi=[1.0], name="shared_control",
        state_lo=[-1.5, -1.5], state_hi=[1.5, 1.5],
        decomposition=[SubsystemSpec("a", (0,), (0,)), SubsystemSpec("b", (1,), (0,))])
'''


def _solve(argv):
    from ndclf.commands import solve
    parser = argparse.ArgumentParser()
    solve.add_arguments(parser)
    return solve.main(parser.parse_args(argv))


def _pipeline(tmp_path, source, subsystems, full_shape, targets, horizon, solver):
    """Write the system file and config, ``ndclf solve --reach-only``, and return
    ``(max_i T_i, full T)`` as ``load_potential`` builds them, plus the report."""
    from ndclf.config import load_config
    from ndclf.rl.potentials import load_potential
    from ndclf.systems import get_system

    (tmp_path / "system.py").write_text(textwrap.dedent(source))
    spec = f"{tmp_path / 'system.py'}:make_system"
    system = get_system(spec)
    data = {"experiment": "decomposed", "system": spec, "output_dir": str(tmp_path / "out"),
            "checkpoint_dir": str(tmp_path / "ckpt"),
            "subsystems": subsystems, "full_grid": {"name": "full", "shape": full_shape},
            "solver": {**solver, **FAST},
            "reach": {"subsystems": True, "full": True, "horizon": horizon,
                      "targets": targets}}
    path = tmp_path / "decomposed.yaml"
    path.write_text(yaml.safe_dump(data))
    # `rl.shaping: reach` reads the subsystem names and states from the fitted networks'
    # metadata; no network is needed for the reach potential itself
    (tmp_path / "ckpt").mkdir()
    (tmp_path / "ckpt" / "dclf.json").write_text(json.dumps({
        "state_dim": system.state_dim,
        "subsystems": [{"name": s["name"], "states": list(system.subsystem_spec(s["name"]).states)}
                       for s in subsystems]}))
    assert _solve([str(path), "--reach-only"]) == 0
    grids = sorted(p.name for p in (tmp_path / "out" / "grids").iterdir())
    assert grids == sorted([f"reach_{s['name']}.pt" for s in subsystems] + ["reach_full.pt"])
    W = load_potential(load_config(path, ["rl.shaping=reach"]))
    T = load_potential(load_config(path, ["rl.shaping=reach_full"]))
    report = json.loads((tmp_path / "out" / "solve_report.json").read_text())
    return W, T, report


def test_decoupled_max_equals_full_time(tmp_path):
    # 2 x 2D double integrators, each target an LQR ellipse it can hold; the 4D grid of the
    # product target against the max of the two 2D grids on the same nodes, and both against a
    # fine 2D reference (101² WENO5) of each subsystem's time
    from ndclf.systems import get_system
    n = 17
    targets = [{"name": "a", "half_widths": [0.3, 0.3], "control": [0.0]},
               {"name": "b", "half_widths": [0.3, 0.3], "control": [0.0]}]
    W, T, report = _pipeline(tmp_path, DECOUPLED,
                             [{"name": "a", "shape": [n, n]}, {"name": "b", "shape": [n, n]}],
                             [n] * 4, targets, horizon=4.0,
                             solver={"scheme": "eno2", "rk_order": 2})
    rows = {r["name"]: r for r in report["grids"]}
    for name in ("reach_a", "reach_b"):
        target = rows[name]["target"]
        assert target["kind"] == "ellipsoid" and target["holding_rate"] < 0
        assert max(target["extents"]) <= 0.3 + 1e-9
    x = Grid(lo=[-1.0] * 4, hi=[1.0] * 4, shape=[n] * 4).states().reshape(-1, 4)
    # states whose optimal paths stay well inside the box (|x| <= 0.5, stopping point
    # |x + v|v|/2| <= 0.6): beyond, the grids' boundary closure, not the decomposition, decides
    stop = (x[:, [0, 2]] + x[:, [1, 3]] * x[:, [1, 3]].abs() / 2).abs().amax(-1)
    x = x[(x.abs().amax(-1) <= 0.5) & (stop <= 0.6)]
    Ti = W.subsystem_values(x).double()
    w, t = W(x).double(), T(x).double()
    assert float(t.max()) > 1.4  # a real range of times, not a trivial grid
    err = (w - t).abs()
    assert float(err.mean()) < 0.03
    apart = (Ti[0] - Ti[1]).abs() >= 0.6  # away from the max's switching surface
    assert float(err[apart].max()) < 0.05
    # on the switching surface the 4D grid rounds the product's corner (Lax-Friedrichs
    # dissipation), by up to ~0.2 s at 17 nodes: the 4D grid is the less accurate of the two
    assert float(err.max()) < 0.25
    sub = get_system(f"{tmp_path / 'system.py'}:make_system").subsystem("a")
    fine = solve_reach_time(sub, Grid(lo=[-1.0, -1.0], hi=[1.0, 1.0], shape=[101, 101]),
                            target=holdable_ellipsoid(sub, [0.0, 0.0], [0.0], [0.3, 0.3]),
                            horizon=4.0, scheme="weno5", rk_order=3, **FAST)
    ref = torch.maximum(fine(x[:, :2]), fine(x[:, 2:]))
    assert float((w - ref).abs().max()) < 0.08
    assert float((t - ref).abs()[apart].max()) < 0.1
    # a sum of the subsystem times is no approximation of it
    assert float((Ti.sum(0) - t).abs().max()) > 1.0
    assert float((Ti.sum(0) - t).abs().mean()) > 0.15


def test_shared_control_max_is_a_lower_bound(tmp_path):
    # ẋ1 = ẋ2 = u: both must sit in |xi| <= 0.2 at once, but x1 − x2 is fixed, so from
    # |x1 − x2| > 0.4 the product is never reached, while each coordinate alone reaches its own
    n = 61
    targets = [{"name": "a", "half_widths": [0.2], "control": [0.0]},
               {"name": "b", "half_widths": [0.2], "control": [0.0]}]
    W, T, report = _pipeline(tmp_path, SHARED,
                             [{"name": "a", "shape": [n]}, {"name": "b", "shape": [n]}],
                             [n, n], targets, horizon=3.0,
                             solver={"scheme": "weno5", "rk_order": 3})
    x = Grid(lo=[-1.5, -1.5], hi=[1.5, 1.5], shape=[n, n]).states().reshape(-1, 2)
    w, t = W(x).double(), T(x).double()
    assert bool((w <= t + 0.02).all())  # a lower bound everywhere
    # each subsystem alone: |x| − 0.2 at unit speed (closed form)
    assert float((w - (x.abs().amax(-1) - 0.2).clamp_min(0)).abs().max()) < 0.02
    far = (x[:, 0] - x[:, 1]).abs() > 0.5
    never = min(T.extras["marched_time"], 3.0)  # never reached: where the march stopped
    assert report["grids"][-1]["unreached_fraction"] > 0.3
    assert float(t[far].min()) == pytest.approx(never)
    assert float(w[far].max()) < 1.35 < never
    near = (x[:, 0] - x[:, 1]).abs() < 0.3
    assert float((w[near] - t[near]).abs().max()) < 0.05  # aligned starts: the max is exact


def test_targets_that_cannot_be_held_break_the_equality():
    # ẋ1 = 1 + 0.2u (never stops), ẋ2 = u: x1 passes through |x1| <= 0.2 in a window of
    # [(−0.2 − x1)/1.2, (0.2 − x1)/0.8]; from x1 = −1 that is [0.67, 1.5] s, so with x2 = 1.9
    # (T2 = 1.7 s) the product is never reached although max(T1, T2) = 1.7 s
    sys_ = ControlAffineSystem(
        state_dim=2, control_dim=2,
        drift=lambda x: torch.stack([torch.ones_like(x[..., 0]), torch.zeros_like(x[..., 0])], -1),
        control_matrix=lambda x: torch.diag(torch.tensor([0.2, 1.0], dtype=x.dtype)).expand(
            *x.shape[:-1], 2, 2),
        control_lo=[-1.0, -1.0], control_hi=[1.0, 1.0], state_lo=[-2.0, -2.0], state_hi=[2.0, 2.0],
        decomposition=[SubsystemSpec("a", (0,), (0,)), SubsystemSpec("b", (1,), (1,))])
    grid = Grid(lo=[-2.0, -2.0], hi=[2.0, 2.0], shape=[81, 81])
    gs = [lambda z: z[:, 0].abs() - 0.2, lambda z: z[:, 0].abs() - 0.2]
    full = solve_reach_time(sys_, grid, target=product_target(gs, [(0,), (1,)]), horizon=4.0,
                            scheme="weno5", **FAST)
    T = full(torch.tensor([[-1.0, 1.9], [-1.0, 0.5]], dtype=torch.float64))
    assert T[0].item() == pytest.approx(full.extras["marched_time"], abs=1e-9)  # never reached
    assert T[1].item() == pytest.approx(0.8 / 1.2, abs=0.05)  # inside the window: the max holds
    # and the target builder refuses the subsystem that cannot stop
    with pytest.raises(ValueError, match="not an equilibrium"):
        holdable_ellipsoid(sys_.subsystem("a"), [0.0], [0.0], [0.2])


def test_holding_rate_tells_holdable_from_not():
    # ẍ = u, |u| <= 1: the disc x² + v² <= r² can be held for r <= 1 (u = −sign(v) gives
    # d/dt(x² + v²) = 2v(x − sign v) <= 0); the same disc around the moving point (0, 0.5)
    # cannot (a point with v > 0.3 moves right and leaves through x = +r)
    di = ControlAffineSystem(
        state_dim=2, control_dim=1, drift=lambda x: torch.stack([x[..., 1], 0 * x[..., 1]], -1),
        control_matrix=lambda x: torch.tensor([[0.0], [1.0]], dtype=x.dtype).expand(
            *x.shape[:-1], 2, 1),
        control_lo=[-1.0], control_hi=[1.0])
    r = 0.5
    still = EllipsoidTarget([0.0, 0.0], torch.eye(2) / r ** 2)
    moving = EllipsoidTarget([0.0, 0.5], torch.eye(2) / 0.2 ** 2)
    assert holding_rate(di, still) <= 0.0
    assert holding_rate(di, moving) > 0.5
    target = holdable_ellipsoid(di, [0.0, 0.0], [0.0], [0.3, 0.3])
    assert target.info["holding_rate"] < 0 and bool((target.extents <= 0.3 + 1e-9).all())
    assert target(torch.zeros(1, 2)).item() == pytest.approx(-target.scale)
    with pytest.raises(ValueError, match="strictly inside the control box"):
        holdable_ellipsoid(di, [0.0, 0.0], [1.0], [0.3, 0.3])
    with pytest.raises(ValueError, match="at least one entry"):
        holdable_ellipsoid(di, [0.0, 0.0], [0.0], [None, None])
    with pytest.raises(ValueError, match="half_widths needs 2 entries"):
        holdable_ellipsoid(di, [0.0, 0.0], [0.0], [0.3])


def test_box_constraint_gives_the_state_constrained_time():
    # ẍ = u, |u| <= 1, target |x| <= 0.1 (any speed), from rest at x0 = 1.5: 1.67 s free
    # (sqrt(2 (x0 − r))); with |v| <= 0.5 kept, accelerate 0.5 s, cruise, arrive at 0.5 m/s:
    # 0.5 + (1.4 − 0.125)/0.5 = 3.05 s. The grid extends past |v| = 0.5 (nodes on ±0.5).
    di = ControlAffineSystem(
        state_dim=2, control_dim=1, drift=lambda x: torch.stack([x[..., 1], 0 * x[..., 1]], -1),
        control_matrix=lambda x: torch.tensor([[0.0], [1.0]], dtype=x.dtype).expand(
            *x.shape[:-1], 2, 1),
        control_lo=[-1.0], control_hi=[1.0], state_lo=[-2.0, -0.5], state_hi=[2.0, 0.5])
    grid = Grid(lo=[-2.1, -0.6], hi=[2.1, 0.6], shape=[85, 49])
    target = lambda z: z[:, 0].abs() - 0.1  # noqa: E731
    x0 = torch.tensor([[1.5, 0.0]], dtype=torch.float64)
    free = solve_reach_time(di, grid, target=target, horizon=5.0, scheme="weno5", **FAST)
    kept = solve_reach_time(di, grid, target=target, horizon=5.0, scheme="weno5",
                            constraint=box_constraint(di), **FAST)
    assert free(x0).item() == pytest.approx(math.sqrt(2 * 1.4), abs=0.05)
    # the optimal path rides the constraint v = −0.5 for 2.55 s, where the blocked nodes next
    # to it slow the numerical front: ~6% late at this resolution (the drone's z grid, whose
    # cruise is shorter, is within 0.01 s: test_reach_targets.py)
    assert kept(x0).item() == pytest.approx(0.5 + (1.4 - 0.125) / 0.5, abs=0.2)
    fast = torch.tensor([[0.0, 0.55]], dtype=torch.float64)  # outside the box: never reached
    assert kept(fast).item() == pytest.approx(min(kept.extras["marched_time"], 5.0))
    assert 0.15 < kept.extras["constrained_fraction"] < 0.3  # |v| > 0.5 or |x| > 2
    with pytest.raises(TypeError, match="constraint"):
        solve_reach_time(di, grid, target=target, constraint=0.5, **FAST)
