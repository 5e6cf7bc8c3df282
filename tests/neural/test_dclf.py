"""The stacked DCLF equals the separate networks; its hand-written gradient equals autograd's."""

import math

import pytest
import torch

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.neural.checkpoint import save_checkpoint
from ndclf.neural.dclf import DCLF, GridDCLF, load_dclf
from ndclf.neural.model import SubsystemCLVF

# drone-like layout (4, 4, 2 states) plus one angle group, on a 10D state
GROUPS = [(0, 3, 6, 8), (1, 4, 7, 9), (2, 5)]


def make_nets(activation="tanh", seed=0, angles=False):
    g = torch.Generator().manual_seed(seed)
    nets = []
    for s, grp in enumerate(GROUPS):
        k = len(grp)
        per = [angles and j == k - 1 for j in range(k)]
        lo = [-math.pi if p else -2.0 - j for j, p in enumerate(per)]
        hi = [math.pi if p else 3.0 + j for j, p in enumerate(per)]
        anchor = [0.3 * (s + 1)] + [0.0] * (k - 1)
        nets.append(SubsystemCLVF(lo, hi, per, anchor=anchor, scale=2.0 + s, epsilon=0.05 * s,
                                  hidden=[16, 16], output_features=4, activation=activation,
                                  generator=g))
    return nets


@pytest.mark.parametrize("activation", ["tanh", "softplus"])
@pytest.mark.parametrize("angles", [False, True])
def test_stacked_equals_separate_networks(activation, angles):
    nets = make_nets(activation, angles=angles)
    W = DCLF(nets, GROUPS, 10)
    x = torch.randn(300, 10) * 2
    parts = torch.stack([net(x[:, list(g)]) for net, g in zip(nets, GROUPS)])
    torch.testing.assert_close(W.subsystem_values(x), parts, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(W(x), parts.sum(0), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(W.with_combine("max")(x), parts.max(0).values, atol=1e-5, rtol=1e-5)
    assert W(x).dtype == torch.float32


def test_stacked_nonnegative_and_zero_at_the_anchors():
    nets = make_nets(seed=2, angles=True)
    W = DCLF(nets, GROUPS, 10)
    x = torch.randn(4096, 10) * 5
    assert float(W.subsystem_values(x).detach().min()) >= 0.0
    goal = torch.zeros(3, 10)  # three batch rows, each at every subsystem's anchor
    for net, grp in zip(nets, GROUPS):
        goal[:, list(grp)] = net.anchor
    v = W.subsystem_values(goal).detach()
    assert float(v.abs().max()) <= 1e-6


@pytest.mark.parametrize("activation", ["tanh", "softplus"])
@pytest.mark.parametrize("combine", ["sum", "max"])
def test_hand_written_gradient_equals_autograd(activation, combine):
    W = DCLF(make_nets(activation, seed=3, angles=True), GROUPS, 10, combine=combine).double()
    x = torch.randn(200, 10, dtype=torch.float64) * 2
    w, grad = W.value_and_grad(x)
    xr = x.clone().requires_grad_(True)
    wa = W(xr)
    (ga,) = torch.autograd.grad(wa.sum(), xr)
    torch.testing.assert_close(w, wa.detach(), atol=1e-12, rtol=1e-10)
    torch.testing.assert_close(grad, ga, atol=1e-10, rtol=1e-8)
    assert grad.shape == (200, 10) and float(grad.abs().max()) > 0
    # float32 (the default) agrees too
    W32 = DCLF(make_nets(activation, seed=3, angles=True), GROUPS, 10, combine=combine)
    w32, g32 = W32.value_and_grad(x.float())
    torch.testing.assert_close(g32.double(), ga, atol=1e-4, rtol=1e-3)


def test_gradient_matches_finite_differences():
    W = DCLF(make_nets(seed=5), GROUPS, 10).double()
    x = torch.randn(8, 10, dtype=torch.float64)
    _, grad = W.value_and_grad(x)
    h = 1e-6
    fd = torch.stack([(W(x + h * e) - W(x - h * e)) / (2 * h)
                      for e in torch.eye(10, dtype=torch.float64)], dim=-1)
    torch.testing.assert_close(grad, fd, atol=1e-6, rtol=1e-5)


def test_bad_inputs_are_rejected():
    nets = make_nets()
    W = DCLF(nets, GROUPS, 10)
    with pytest.raises(ValueError, match=r"\(batch, 10\)"):
        W(torch.zeros(3, 9))
    with pytest.raises(ValueError, match="combine"):
        DCLF(nets, GROUPS, 10, combine="mean")
    with pytest.raises(ValueError, match="outside"):
        DCLF(nets, [(0, 3, 6, 11), GROUPS[1], GROUPS[2]], 10)
    other = SubsystemCLVF([-1.0] * 2, [1.0] * 2, [False] * 2, hidden=[8])
    with pytest.raises(ValueError, match="must match"):
        DCLF(nets[:2] + [other], GROUPS, 10)


def _grids():
    """A 2D and a 1D grid of closed-form (multilinear-exact) values."""
    g2 = Grid([-1.0, -2.0], [1.0, 2.0], [11, 21])
    xs = g2.states()
    vg2 = ValueGrid(2 * xs[..., 0] + 3 * xs[..., 1] + 10, g2, gamma=0.5)
    g1 = Grid([-3.0], [3.0], [31])
    vg1 = ValueGrid((g1.axis(0) - 1.0) * 4 + 20, g1, gamma=0.5)
    return [vg2, vg1]


def test_grid_dclf_sum_max_and_gradient():
    grids = _grids()
    W = GridDCLF(grids, [(0, 2), (1,)], 3)
    x = torch.rand(50, 3) * torch.tensor([1.8, 5.0, 3.6]) - torch.tensor([0.9, 2.5, 1.8])
    v2 = 2 * x[:, 0] + 3 * x[:, 2] + 10
    v1 = (x[:, 1] - 1.0) * 4 + 20
    w, grad = W.value_and_grad(x)
    torch.testing.assert_close(w, v1 + v2, atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(grad, torch.tensor([2.0, 4.0, 3.0]).expand(50, 3), atol=1e-4, rtol=1e-5)
    wm, gm = W.with_combine("max").value_and_grad(x)
    torch.testing.assert_close(wm, torch.maximum(v1, v2), atol=1e-4, rtol=1e-5)
    first = (v2 > v1).float().unsqueeze(-1)
    expect = first * torch.tensor([2.0, 0.0, 3.0]) + (1 - first) * torch.tensor([0.0, 4.0, 0.0])
    torch.testing.assert_close(gm, expect, atol=1e-4, rtol=1e-5)


def test_checkpoint_round_trip(tmp_path):
    nets = make_nets(seed=7, angles=True)
    names = ["a", "b", "c"]
    meta = {"system": "toy", "state_dim": 10, "combine": "max", "grid_dir": "nowhere",
            "subsystems": [{"name": n, "states": list(g), "file": f"{n}.pt",
                            "architecture": net.architecture(), "gamma": 0.2}
                           for n, g, net in zip(names, GROUPS, nets)]}
    save_checkpoint(tmp_path, meta, dict(zip(names, nets)))
    assert not list(tmp_path.glob("*.tmp"))
    W = load_dclf(tmp_path)
    ref = DCLF(nets, GROUPS, 10, combine="max")
    x = torch.randn(64, 10)
    assert W.combine == "max" and W.names == names
    torch.testing.assert_close(W(x), ref(x))
    torch.testing.assert_close(W.value_and_grad(x)[1], ref.value_and_grad(x)[1])
    torch.testing.assert_close(load_dclf(tmp_path, combine="sum")(x), ref.with_combine("sum")(x))
    with pytest.raises(ValueError, match="do not match"):
        save_checkpoint(tmp_path, meta, dict(zip(names[:2], nets)))
    with pytest.raises(FileNotFoundError, match="dclf.json"):
        load_dclf(tmp_path / "missing")
