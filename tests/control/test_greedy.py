"""The greedy controller: bang-bang on ∇W·G, and it drives ẋ = u to the origin."""

import torch

from control_helpers import QuadraticW, integrator
from ndclf.control import greedy_control
from ndclf.grid_solver import Grid, ValueGrid


def test_bang_bang_sign():
    sys = integrator(2, lo=[-1.0, 0.0], hi=[1.0, 2.0])
    W = QuadraticW([torch.eye(2)], [(0, 1)], 2)
    x = torch.tensor([[0.5, -0.5], [-0.5, 0.5], [0.0, 0.0]], dtype=torch.float64)
    u = greedy_control(W, sys, x)
    assert u.tolist() == [[-1.0, 2.0], [1.0, 0.0], [0.0, 1.0]]  # centre where ∇W·G = 0


def test_reaches_the_origin():
    sys = integrator(2)
    vals = Grid(lo=[-2.0, -2.0], hi=[2.0, 2.0], shape=[41, 41]).states().norm(dim=-1)
    W = ValueGrid(vals.reshape(41, 41).double(), Grid(lo=[-2.0, -2.0], hi=[2.0, 2.0], shape=[41, 41]))
    g = torch.Generator().manual_seed(0)
    x = (torch.rand(256, 2, generator=g, dtype=torch.float64) * 3.6 - 1.8)
    dt = 0.01
    for _ in range(400):  # 4 s > the largest time to go, ‖x‖∞ ≤ 1.8 s
        x = x + dt * sys.dynamics(x, greedy_control(W, sys, x))
    assert x.abs().max() < 3 * dt
