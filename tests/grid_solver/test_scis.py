"""The SCIS pass: the Dubins car's turning radius, a holdable origin, a circle that cannot stop."""

import math

import pytest
import torch

from ndclf.grid_solver import Grid, solve_clvf
from ndclf.grid_solver.scis import default_step, scis_level
from ndclf.grid_solver.targets import weighted_norm_on_grid
from ndclf.systems import ControlAffineSystem, get_system


def test_dubins_turning_radius_within_ten_percent(fast):
    # v = 1, |u| <= π/4: the smallest invariant disc has the turning radius 4/π
    grid = Grid(lo=[-3.0, -3.0, -math.pi], hi=[3.0, 3.0, math.pi], shape=[81, 81, 48],
                periodic=[False, False, True])
    g = weighted_norm_on_grid(grid, [0.0, 0.0, 0.0], [1.0, 1.0, 0.0], torch.float64, None)
    level, V0, info = scis_level(get_system("dubins"), grid, g)
    assert info["converged"] and info["step"] == pytest.approx(1.0)
    assert abs(level / (4 / math.pi) - 1) < 0.10
    assert level <= 4 / math.pi  # the best-corner rounding makes it a lower bound here
    assert (V0 >= g - 1e-12).all()
    # configs/dubins.yaml targets the full CLVF at exactly this computed level
    from pathlib import Path

    from ndclf.config import load_config
    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "dubins.yaml")
    assert cfg.solver_for(cfg.full_grid).target_offset == pytest.approx(level, rel=1e-9)


def test_holdable_origin_has_level_zero(fast):
    sys_ = ControlAffineSystem(1, 1, drift=lambda x: torch.zeros_like(x),
                               control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
                               control_lo=[-1.0], control_hi=[1.0])
    c = solve_clvf(sys_, Grid([-3.0], [3.0], [101]), gamma=1.0, scis=True, **fast)
    assert c.scis_level == 0.0 and c.extras["scis"]["converged"]


def test_a_system_that_cannot_stop_sweeps_the_circle(fast):
    # θ̇ = 1 + u, |u| <= 1/2: every trajectory sweeps the whole circle, so the level is max g = π
    sys_ = ControlAffineSystem(1, 1, drift=lambda x: torch.ones_like(x),
                               control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
                               control_lo=[-0.5], control_hi=[0.5], periodic=[True])
    grid = Grid([-math.pi], [math.pi], [128], [True])
    g = grid.axis(0).abs().double()
    level, _, info = scis_level(sys_, grid, g)
    assert info["converged"]
    assert level == pytest.approx(math.pi, abs=2 * grid.spacing[0])  # may step over one node
    with pytest.raises(ValueError, match="step"):
        scis_level(sys_, grid, g, step=-1.0)
    assert default_step(sys_, grid) == pytest.approx(6 * grid.spacing[0] / 1.5)
