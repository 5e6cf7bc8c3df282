"""The shipped networks in checkpoints/ load, are KB-sized and reproduce their recorded metrics.

Network-only figures (on a fixed, seeded evaluation set) are re-computed exactly; the figures
against the grid are re-computed when the grid file the network was fitted to is present (the
big grids are not shipped) and has the recorded hash, and skipped otherwise.
"""

from pathlib import Path

import pytest
import torch

from ndclf.grid_solver import ValueGrid
from ndclf.neural import FitSettings, load_dclf
from ndclf.neural.checkpoint import grid_hash, network_figures
from ndclf.neural.dclf import load_network, read_metadata
from ndclf.neural.fit import fit_metrics, half_ranges, validation_targets
from ndclf.systems import get_system

ROOT = Path(__file__).resolve().parents[2]
CHECKPOINTS = ROOT / "checkpoints"
SHIPPED = sorted(p.parent.name for p in CHECKPOINTS.glob("*/dclf.json"))
REQUIRED = ("dubins", "drone")


@pytest.mark.parametrize("system_name", REQUIRED)
def test_paper_systems_are_shipped(system_name):
    assert system_name in SHIPPED, f"checkpoints/{system_name}/dclf.json is missing"


@pytest.mark.parametrize("system_name", SHIPPED)
def test_shipped_networks_reproduce_network_figures(system_name):
    folder = CHECKPOINTS / system_name
    meta = read_metadata(folder)
    system = get_system(system_name)
    assert meta["state_dim"] == system.state_dim
    for e in meta["subsystems"]:
        assert (folder / e["file"]).stat().st_size < 200_000
        net = load_network(folder, e)
        fig = network_figures(net, system.subsystem(e["name"]), e["gamma"],
                              e["metrics"]["decrease_tol_abs"], count=e["network_figures"]["count"],
                              seed=e["network_figures"]["seed"])
        for key, recorded in e["network_figures"].items():
            assert fig[key] == pytest.approx(recorded, rel=1e-5, abs=1e-6), (e["name"], key)
        assert fig["value_at_anchor"] == 0.0
    W = load_dclf(folder)
    x = system.sample_states(512, torch.Generator().manual_seed(3), torch.float32)
    w, g = W.value_and_grad(x)
    assert float(w.min()) >= 0.0 and bool(torch.isfinite(g).all())
    torch.testing.assert_close(w, W(x), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("system_name", SHIPPED)
def test_shipped_networks_reproduce_metrics_against_the_grid(system_name):
    folder = CHECKPOINTS / system_name
    meta = read_metadata(folder)
    system = get_system(system_name)
    checked = 0
    for e in meta["subsystems"]:
        path = ROOT / e["grid_file"] if not Path(e["grid_file"]).is_absolute() else Path(e["grid_file"])
        if not path.is_file():
            continue
        vg = ValueGrid.load(path)
        if grid_hash(vg) != e["grid_hash"]:
            continue  # a re-solved grid: the recorded figures refer to another one
        sub = system.subsystem(e["name"])
        settings = FitSettings(**e["fit_settings"])
        val = validation_targets(vg, sub, settings, e["metrics"]["cap"])
        got = fit_metrics(load_network(folder, e), sub, val, vg.gamma,
                          e["metrics"]["decrease_tol_abs"], half_ranges(vg.grid))
        for key, value in got.items():
            assert value == pytest.approx(e["metrics"][key], rel=1e-4, abs=1e-6), (e["name"], key)
        checked += 1
    if not checked:
        pytest.skip(f"no grid of {system_name} present with the recorded hash")


HOLDABLE = ("drone", "lunar_lander")  # systems that can stay at the goal (the Dubins car cannot)


@pytest.mark.parametrize("system_name", HOLDABLE)
def test_shipped_W_is_zero_at_the_goal(system_name):
    W = load_dclf(CHECKPOINTS / system_name)
    goal = get_system(system_name).goal.to(torch.float32).reshape(1, -1)
    for combine in ("sum", "max"):
        values = W.with_combine(combine).subsystem_values(goal)
        assert float(values.max()) < 1e-6, (combine, values.tolist())
    # and it grows away from the goal in every state direction
    for i in range(goal.shape[1]):
        x = goal.clone()
        x[0, i] += 0.1
        assert float(W(x)) > 1e3 * float(W(goal)) + 1e-6, i
