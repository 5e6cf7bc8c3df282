"""A fresh clone: ``ndclf solve configs/dubins.yaml`` makes the reach grids the study's reach
variants need (the shipped config asks for them in its ``reach:`` section); before that, the
study preflight and ``check_shaping_source`` name the fix. Small grids via ``--set`` and
``--only`` keep it fast; the shipped networks come from ``checkpoints/dubins``.

Mutations tried (each fails a test here): the missing-grid message still pointing only at
``ndclf control --solve-reach``; ``reach:`` dropped from configs/dubins.yaml; ``ndclf solve``
ignoring ``reach:``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest

from ndclf.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / "configs" / "dubins.yaml")
SMALL = ["subsystems=[{name: x1_theta, shape: [31, 24]}, {name: x2_theta, shape: [31, 24]}]",
         "full_grid.shape=[13, 13, 12]", f"full_grid.lo=[-2, -2, {-math.pi!r}]",
         f"full_grid.hi=[2, 2, {math.pi!r}]", "solver.scheme=first", "solver.rk_order=1",
         "solver.progress=false", "solver.compile=false"]
VARIANTS = ["sac-reach-g0.9", "sac-reach_full-g0.9"]


def _solve(argv):
    from ndclf.commands import solve
    parser = argparse.ArgumentParser()
    solve.add_arguments(parser)
    return solve.main(parser.parse_args(argv))


def test_shipped_config_asks_for_the_reach_grids():
    cfg = load_config(CONFIG)
    assert cfg.reach.subsystems and cfg.reach.full


def test_fresh_clone_solve_then_reach_study_preflight(tmp_path):
    from ndclf.rl.potentials import ShapingSourceError, check_shaping_source, load_potential
    from ndclf.study.runner import plan_study

    over = [f"output_dir={tmp_path / 'out'}", f"rl.log_dir={tmp_path / 'runs'}",
            f"study.results_dir={tmp_path / 'results'}"] + SMALL
    for shaping in ("reach", "reach_full"):
        cfg = load_config(CONFIG, over + [f"rl.shaping={shaping}"])
        with pytest.raises(ShapingSourceError, match=r"run `ndclf solve CONFIG`"):
            check_shaping_source(cfg)
    with pytest.raises(ConfigError, match=r"sac-reach-g0.9.*run `ndclf solve CONFIG`"):
        plan_study(CONFIG, over, VARIANTS)
    sets = sum((["--set", o] for o in over), [])
    assert _solve([CONFIG, *sets, "--only", "reach_x1_theta", "--only", "reach_x2_theta",
                   "--only", "reach_full"]) == 0
    grids = tmp_path / "out" / "grids"
    assert {p.name for p in grids.glob("*.pt")} == {"reach_x1_theta.pt", "reach_x2_theta.pt",
                                                    "reach_full.pt"}
    plan = plan_study(CONFIG, over, VARIANTS)
    assert [v.name for v in plan.variants] == VARIANTS
    import torch
    x = torch.tensor([[0.0, 0.0, 0.0], [2.0, -1.0, 0.5]])
    for shaping in ("reach", "reach_full"):
        W = load_potential(load_config(CONFIG, over + [f"rl.shaping={shaping}"]))
        T = W(x)
        assert T.shape == (2,) and T[0].item() == 0.0 and T[1].item() > 1.0  # s to the goal
