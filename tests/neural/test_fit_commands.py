"""``ndclf fit`` and ``ndclf check`` end to end on a tiny Dubins config with synthetic grids."""

import argparse
import json
import math

import pytest
import torch

from ndclf.commands import check as check_cmd
from ndclf.commands import fit as fit_cmd
from ndclf.config import ConfigError
from ndclf.grid_solver import Grid, ValueGrid
from ndclf.neural import load_dclf, load_grid_dclf
from ndclf.neural.checkpoint import grid_hash, network_figures
from ndclf.neural.dclf import load_network
from ndclf.systems import get_system

CONFIG = """
experiment: tiny
system: dubins
output_dir: {out}
checkpoint_dir: {ck}
subsystems:
  - {{name: x1_theta, shape: [21, 16]}}
  - {{name: x2_theta, shape: [21, 16]}}
solver: {{gamma: 0.2}}
fit: {{hidden: [8], train_samples: 512, val_samples: 256, batch_size: 256, max_epochs: 2,
      eval_samples: 64}}
"""


def _parse(module, argv):
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


@pytest.fixture
def tiny(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(CONFIG.format(out=tmp_path / "out", ck=tmp_path / "ck"))
    return tmp_path, cfg


def _write_grids(root):
    # a positive function that is zero on x = 0, θ = ±π/2 (like the Dubins subsystem CLVFs)
    grid = Grid([-5.0, -math.pi], [5.0, math.pi], [21, 16], [False, True])
    xs = grid.states()
    for name, sign in (("x1_theta", 1.0), ("x2_theta", -1.0)):
        vals = xs[..., 0].abs() + 0.5 * (1 - (sign * torch.sin(xs[..., 1])).abs())
        ValueGrid(vals, grid, gamma=0.2, system_name=f"dubins/{name}").save(
            root / "out" / "grids" / f"{name}.pt")


def test_fit_then_check(tiny):
    root, cfg = tiny
    assert fit_cmd.main(_parse(fit_cmd, [str(cfg), "--no-progress"])) == 1  # no grids yet
    _write_grids(root)
    assert fit_cmd.main(_parse(fit_cmd, [str(cfg), "--no-progress"])) == 0
    ck = root / "ck"
    for name in ("dclf.json", "x1_theta.pt", "x2_theta.pt", "report.md"):
        assert (ck / name).is_file(), name
    meta = json.loads((ck / "dclf.json").read_text())
    assert meta["system"] == "dubins" and meta["state_dim"] == 3
    system = get_system("dubins")
    for e in meta["subsystems"]:
        vg = ValueGrid.load(root / "out" / "grids" / f"{e['name']}.pt")
        assert e["grid_hash"] == grid_hash(vg)
        assert e["states"] == list(system.subsystem_spec(e["name"]).states)
        for key in ("rel_l2", "value_rmse", "value_max_error", "grad_cosine", "decrease_net",
                    "decrease_grid", "decrease_net_where_grid"):
            assert key in e["metrics"]
        # the anchor is where the grid is zero (θ = ±π/2 on x = 0), not the goal heading
        assert e["architecture"]["anchor"][0] == 0.0
        assert abs(abs(e["architecture"]["anchor"][1]) - math.pi / 2) < 1e-6
        net = load_network(ck, e)
        fig = network_figures(net, system.subsystem(e["name"]), e["gamma"],
                              e["metrics"]["decrease_tol_abs"], count=64)
        for key, recorded in e["network_figures"].items():
            assert fig[key] == pytest.approx(recorded, rel=1e-5, abs=1e-7), key
    W = load_dclf(ck)
    x = system.sample_states(128, torch.Generator().manual_seed(0), torch.float32)
    w, g = W.value_and_grad(x)
    assert w.shape == (128,) and g.shape == (128, 3) and float(w.min()) >= 0
    G = load_grid_dclf(ck)
    assert G(x).shape == (128,)

    assert check_cmd.main(_parse(check_cmd, [str(cfg), "--samples", "500"])) == 0
    report = json.loads((ck / "check.json").read_text())
    for backend in ("network", "grid"):
        for combine in ("sum", "max"):
            r = report["results"][backend][combine]
            assert 0.0 <= r["fraction"] <= 1.0 and r["count"] == 500


def test_bad_config_is_rejected_with_the_field_named(tiny):
    _, cfg = tiny
    with pytest.raises(ConfigError, match=r"fit.*activation must be one of 'tanh', 'softplus'"):
        fit_cmd.main(_parse(fit_cmd, [str(cfg), "--set", "fit.activation=relu"]))
    with pytest.raises(ConfigError, match=r"fit.*max_epochs must be an integer >= 1"):
        fit_cmd.main(_parse(fit_cmd, [str(cfg), "--set", "fit.max_epochs=0"]))
    assert check_cmd.main(_parse(check_cmd, [str(cfg)])) == 1   # nothing fitted yet
