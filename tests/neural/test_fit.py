"""Fitting: targets and helpers against closed forms; a real Lightning fit of the 1D CLVF."""

import math

import pytest
import torch

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.neural.fit import (build_network, choose_anchor, fit_subsystem, kink_weights,
                              make_targets, max_floor_weight, sample_box, value_cap)
from ndclf.neural.settings import FitSettings

from neural_helpers import closed_form, closed_form_grid, integrator


def test_kink_weights_zero_at_a_v_kink_one_on_smooth_parts():
    grid = Grid([-2.0], [2.0], [41])
    w = kink_weights(grid.axis(0).abs(), grid)[0]
    assert float(w[20]) == 0.0                       # |x| at x = 0: D+ = -D-
    torch.testing.assert_close(w[torch.arange(41) != 20], torch.ones(40, dtype=w.dtype))
    w2 = kink_weights(grid.axis(0) ** 2, grid)[0]     # smooth: 1 - |2h²|/(|D+|+|D-|) < 1 only near 0
    assert float(w2[30]) > 0.9


def test_targets_match_closed_form_and_grid_decrease_holds():
    a, gamma = 1.0, 1.0
    vg = closed_form_grid(a, gamma, n=601)
    system = integrator(a)
    states = sample_box([-3.0], [3.0], 2000, torch.Generator().manual_seed(0))
    t = make_targets(vg, system, states, cap=100.0, tol_abs=0.02)
    torch.testing.assert_close(t.value, closed_form(states[:, 0], a, gamma).float(), atol=2e-3, rtol=1e-3)
    away = states[:, 0].abs() > 0.05
    # V' = sign(x) inside |x| <= 1, V' = sign(x) e^{|x|-1} outside
    dv = torch.sign(states[:, 0]) * torch.where(states[:, 0].abs() <= 1, 1.0,
                                                 torch.exp(states[:, 0].abs() - 1))
    kink = (states[:, 0].abs() - 1).abs() < 0.02
    torch.testing.assert_close(t.grad[away & ~kink, 0], dv[away & ~kink], atol=5e-3, rtol=5e-3)
    assert bool(t.valid.all())
    assert float(t.grid_decreases.float().mean()) > 0.97   # the closed form satisfies it (= 0 outside)


def test_cap_anchor_and_floor_respect_the_grid():
    vg = closed_form_grid()
    cap = value_cap(vg, 1.0)
    assert cap == pytest.approx(math.exp(2.0))
    assert choose_anchor(vg, torch.zeros(1, dtype=torch.float64), cap) == [0.0]
    # a grid that is not zero at the goal: the anchor moves to its minimizing node
    grid = Grid([-1.0, -math.pi], [1.0, math.pi], [21, 32], [False, True])
    xs = grid.states()
    vals = xs[..., 0].abs() + (torch.sin(xs[..., 1]) - 1).abs()      # zero at (0, pi/2)
    anchor = choose_anchor(ValueGrid(vals, grid), torch.zeros(2, dtype=torch.float64), float(vals.max()))
    assert anchor == pytest.approx([0.0, math.pi / 2])
    eps = max_floor_weight(vg, [0.0], scale=cap, cap=cap, delta=1e-3)
    # floor V = S(sqrt(eps x̂² + δ²) − δ) stays below the grid at every node, and is tight at one
    xhat = vg.grid.axis(0) / 3.0
    floor = cap * (torch.sqrt(eps * xhat ** 2 + 1e-6) - 1e-3)
    assert bool((floor <= vg.values + 1e-9).all())
    assert float((vg.values - floor)[1:].min()) < 1e-6 + 1e-9 * cap


def test_untrained_network_from_grid_is_zero_at_anchor():
    vg = closed_form_grid()
    net, cap = build_network(vg, integrator(), FitSettings(hidden=[8]))
    assert float(net(torch.zeros(1, 1)).detach()[0]) == 0.0
    assert float(net.scale) == pytest.approx(cap)


def test_fit_reaches_accuracy_on_the_1d_closed_form(tmp_path):
    vg = closed_form_grid(n=301)
    system = integrator()
    settings = FitSettings(hidden=[32, 32], train_samples=4096, val_samples=1024, batch_size=256,
                           max_epochs=30, patience=30, learning_rate=3e-3, max_time=None,
                           decrease_weight=1.0, discrete_weight=1.0, progress=False)
    result = fit_subsystem(vg, system, settings, log_dir=tmp_path, name="oned")
    m = result.metrics
    assert m["rel_l2"] <= 0.03
    assert m["grad_cosine"] >= 0.99
    assert m["decrease_net_where_grid"] >= 0.95
    net = result.network
    x = torch.linspace(-4, 4, 2001).unsqueeze(1)          # also beyond the box
    v = net(x).detach()
    assert float(v.min()) >= 0.0 and float(net(torch.zeros(1, 1)).detach()[0]) == 0.0
    # independent check of the recorded rel_l2 on a dense grid against the closed form
    inside = x[:, 0].abs() <= 3
    ref = closed_form(x[inside, 0], 1.0, 1.0)
    assert float((v[inside] - ref).norm() / ref.norm()) <= 0.04
    # every loss term was logged separately, plus the validation figures
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    events = list((tmp_path / "oned").rglob("events.out.tfevents.*"))
    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in ("train/value", "train/grad", "train/decrease", "train/discrete", "train/total",
                "val/rel_l2", "val/value_rmse", "val/value_max_error", "val/grad_cosine",
                "val/decrease_net", "val/decrease_grid", "val/decrease_net_where_grid"):
        assert tag in tags, tag
    assert list((tmp_path / "oned").rglob("checkpoints/best*.ckpt"))


def test_fit_rejects_mismatched_system():
    with pytest.raises(ValueError, match="states but the grid has"):
        fit_subsystem(closed_form_grid(), integrator(dims=2), FitSettings(max_epochs=1, progress=False))


def test_same_seed_same_network(tmp_path):
    settings = FitSettings(hidden=[8], train_samples=1024, val_samples=256, batch_size=256,
                           max_epochs=2, max_time=None, progress=False)
    vg, system = closed_form_grid(n=101), integrator()
    a = fit_subsystem(vg, system, settings, log_dir=tmp_path, name="a").network.state_dict()
    b = fit_subsystem(vg, system, settings, log_dir=tmp_path, name="b").network.state_dict()
    c = fit_subsystem(vg, system, settings.replace(seed=1), log_dir=tmp_path,
                      name="c").network.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)
