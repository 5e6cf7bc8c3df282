"""The CLF-QP: closed forms, box projection, constraint satisfaction, brute-force reference."""


import pytest
import torch

from control_helpers import QuadraticW, integrator, linear_system
from ndclf.control import clf_qp_control, equilibrium_control, solve_box_qp
from ndclf.grid_solver import Grid, ValueGrid


def _qp(a, b, u_ref, lo, hi, rho):
    t = lambda v: torch.tensor(v, dtype=torch.float64)
    return solve_box_qp(t(a), t(b), t(u_ref), t(lo), t(hi), rho)


def test_interior_closed_form():
    # min u² + ρδ² s.t. a + bu ≤ δ, no active bound: u = −ab/(b² + 1/ρ), δ = a + bu
    a, b, rho = 2.0, 1.5, 4.0
    u, d = _qp([a], [[b]], [0.0], [-10.0], [10.0], rho)
    want = -a * b / (b * b + 1 / rho)
    assert float(u[0, 0]) == pytest.approx(want, rel=1e-9)
    assert float(d[0]) == pytest.approx(a + b * want, rel=1e-9)


def test_hand_checked_cases():
    # admissible reference: unchanged; hard-ish constraint: u = −a/b; box binding: projected
    u, d = _qp([-1.0, 1.0, 1.0, 1.0], [[1.0], [1.0], [1.0], [-2.0]], [[0.3], [0.0], [0.0], [0.0]],
               [-0.5], [0.5], 1e8)
    assert u[:, 0].tolist() == pytest.approx([0.3, -0.5, -0.5, 0.5], abs=1e-6)
    u, d = _qp([1.0, 1.0], [[1.0], [-4.0]], [0.0], [-2.0], [2.0], 1e8)
    assert u[:, 0].tolist() == pytest.approx([-1.0, 0.25], abs=1e-6)
    assert d.abs().max() < 1e-6
    # two controls, only one can act (b₂ = 0): the other stays at its reference
    u, _ = _qp([3.0], [[2.0, 0.0]], [0.1, 0.7], [-1.0, -1.0], [1.0, 1.0], 1e8)
    assert u[0].tolist() == pytest.approx([-1.0, 0.7], abs=1e-6)


def test_against_brute_force():
    g = torch.Generator().manual_seed(0)
    B, m, rho = 64, 2, 3.0
    a = 2 * torch.rand(B, generator=g, dtype=torch.float64) - 0.5
    b = 2 * torch.rand(B, m, generator=g, dtype=torch.float64) - 1
    u_ref = 0.6 * torch.rand(B, m, generator=g, dtype=torch.float64) - 0.3
    lo, hi = torch.tensor([-0.4, -1.0], dtype=torch.float64), torch.tensor([1.0, 0.3], dtype=torch.float64)
    u, d = solve_box_qp(a, b, u_ref, lo, hi, rho)
    grid = torch.cartesian_prod(torch.linspace(-0.4, 1.0, 281, dtype=torch.float64),
                                torch.linspace(-1.0, 0.3, 261, dtype=torch.float64))
    def cost(uu):  # (B, K, m) -> (B, K), the slack at its optimum max(a + b·u, 0)
        slack = (a.unsqueeze(1) + (uu * b.unsqueeze(1)).sum(-1)).clamp_min(0)
        return ((uu - u_ref.unsqueeze(1)) ** 2).sum(-1) + rho * slack ** 2
    brute = cost(grid.expand(B, *grid.shape)).min(1)
    ours = cost(u.unsqueeze(1))[:, 0]
    assert (ours <= brute.values + 1e-12).all()           # never worse than the brute force
    assert (brute.values - ours).max() < 2e-4             # and the grid only just misses it
    assert ((u >= lo - 1e-12) & (u <= hi + 1e-12)).all()
    assert torch.allclose(d, (a + (b * u).sum(-1)).clamp_min(0))


def test_constraint_holds_when_feasible():
    sys = integrator(2)
    W = QuadraticW([torch.eye(2)], [(0, 1)], 2)
    x = torch.rand(500, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 4 - 2
    gamma = 0.5
    u = clf_qp_control(W, sys, x, gamma=gamma)
    w, gW = W.value_and_grad(x)
    rate = (gW * sys.dynamics(x, u)).sum(-1) + gamma * w
    # feasible iff min over the box of ∇W·u = −2‖x‖₁ ≤ −γ‖x‖²
    feasible = -2 * x.abs().sum(-1) + gamma * w <= 0
    assert feasible.float().mean() > 0.5
    assert rate[feasible].max() < 1e-4
    assert ((u.abs() <= 1 + 1e-12).all())
    # minimal: where u_ref = 0 is admissible it is returned (W decreases without control? no: at
    # x = 0 only) — and the QP control is the least-norm admissible one: u = −γ x / 2 inside
    small = x.norm(dim=-1) < 0.5
    assert torch.allclose(u[small], -gamma * x[small] / 2, atol=1e-5)


def test_hover_reference_and_valuegrid_W():
    sys = linear_system([[0.0]], [[1.0]], [0.0], [2.0])  # ẋ = u, u in [0, 2]
    assert float(equilibrium_control(sys)) == 0.0
    vg = ValueGrid(torch.linspace(-1, 1, 21).abs().double(), Grid(lo=[-1.0], hi=[1.0], shape=[21]))
    x = torch.tensor([[-0.55], [0.55]], dtype=torch.float64)
    u = clf_qp_control(vg, sys, x, gamma=1.0, u_ref=torch.tensor([1.0]))
    # at x = −0.55 (∇W = −1) u = 1 already gives Ẇ = −1 ≤ −0.55; at x = 0.55 the best is u = 0
    assert u[:, 0].tolist() == pytest.approx([1.0, 0.0], abs=1e-6)


def test_bad_inputs():
    sys = integrator(2)
    x = torch.zeros(4, 2)
    with pytest.raises(TypeError, match="value_and_grad"):
        clf_qp_control(Grid(lo=[-1.0, -1.0], hi=[1.0, 1.0], shape=[3, 3]), sys, x, gamma=1.0)
    other = QuadraticW([torch.eye(3)], [(0, 1, 2)], 3)
    with pytest.raises(ValueError, match="another system"):
        clf_qp_control(other, sys, x, gamma=1.0)
    vg1 = ValueGrid(torch.zeros(5), Grid(lo=[-1.0], hi=[1.0], shape=[5]))
    with pytest.raises(ValueError, match="1 states but system"):
        clf_qp_control(vg1, sys, x, gamma=1.0)
    W = QuadraticW([torch.eye(2)], [(0, 1)], 2)
    with pytest.raises(ValueError, match="shape"):
        clf_qp_control(W, sys, torch.zeros(4, 3), gamma=1.0)
    with pytest.raises(ValueError, match="gamma"):
        clf_qp_control(W, sys, x, gamma=-1.0)
    with pytest.raises(ValueError, match="slack_weight"):
        clf_qp_control(W, sys, x, gamma=1.0, slack_weight=0.0)
    with pytest.raises(ValueError, match="u_ref"):
        clf_qp_control(W, sys, x, gamma=1.0, u_ref=torch.zeros(3))
