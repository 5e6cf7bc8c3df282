"""Admissible control sets and certified levels: decoupled pairs, shared controls vs brute force."""

import math

import pytest
import torch

from control_helpers import QuadraticW, linear_system
from ndclf.control import CertifiedW, admissible_gap, certified_level, subsystem_constraints


def _lyapunov(A, Q):
    """P with AᵀP + PA = −Q (Kronecker solve)."""
    n = A.shape[0]
    I = torch.eye(n, dtype=torch.float64)
    At = A.T.contiguous()
    M = torch.kron(I, At) + torch.kron(At, I)
    return torch.linalg.solve(M, -Q.reshape(-1)).reshape(n, n)


def _double_integrators(umax):
    # state (x1, v1, x2, v2), controls (u1, u2): two decoupled double integrators
    A = [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]]
    B = [[0, 0], [1, 0], [0, 0], [0, 1]]
    sys = linear_system(A, B, [-umax, -umax], [umax, umax], name="double_integrators")
    Acl = torch.tensor([[0.0, 1.0], [-1.0, -2.0]], dtype=torch.float64)  # u = −(x + 2v)
    P = _lyapunov(Acl, torch.eye(2, dtype=torch.float64))
    gamma = 1.0 / float(torch.linalg.eigvalsh(P).max())  # V̇ ≤ −zᵀz ≤ −γV under u = −Kz
    return sys, P, gamma


@pytest.mark.parametrize("combine", ["sum", "max"])
def test_decoupled_double_integrators_cover_the_box(combine):
    sys, P, gamma = _double_integrators(umax=3.0)  # |Kz| ≤ 3 on the box: u = −Kz is admissible
    W = QuadraticW([P, P], [(0, 1), (2, 3)], 4, combine)
    x = torch.rand(4000, 4, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * 2 - 1
    out = certified_level(W, sys, x, gamma=gamma, tol=1e-9)
    assert out["level"] == math.inf and out["covered_fraction"] == 1.0
    assert out["empty_fraction"] == 0.0


@pytest.mark.parametrize("combine", ["sum", "max"])
def test_decoupled_level_is_the_first_subsystem_failure(combine):
    sys, P, gamma = _double_integrators(umax=0.5)  # too weak on the box's corners
    W = QuadraticW([P, P], [(0, 1), (2, 3)], 4, combine)
    x = torch.rand(4000, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 2 - 1
    out = certified_level(W, sys, x, gamma=gamma, tie_tol=0.0)
    # independent: decoupled controls, so Uᵢ is an interval per subsystem, empty iff
    # ∇Vᵢ·f + γVᵢ − umax·|∂Vᵢ/∂v| > 0
    fails, vals = [], []
    for g in [(0, 1), (2, 3)]:
        z = x[:, list(g)]
        grad = 2 * z @ P
        v = torch.einsum("bi,ij,bj->b", z, P, z)
        fails.append(grad[:, 0] * z[:, 1] + gamma * v - 0.5 * grad[:, 1].abs() > 0)
        vals.append(v)
    vals = torch.stack(vals)
    if combine == "sum":
        bad, w = fails[0] | fails[1], vals.sum(0)
    else:
        top = vals.argmax(0)
        bad, w = torch.where(top == 0, fails[0], fails[1]), vals.amax(0)
    assert bad.any() and not bad.all()
    assert out["level"] == pytest.approx(float(w[bad].min()), rel=1e-12)
    assert out["covered_fraction"] == pytest.approx(float((w < out["level"]).double().mean()))


def _brute_gap(a, b, lo, hi, n=401):
    axes = [torch.linspace(float(l), float(h), n, dtype=torch.float64) for l, h in zip(lo, hi)]
    U = torch.cartesian_prod(*axes).reshape(-1, len(axes))
    vals = a.unsqueeze(-1) + torch.einsum("sbm,km->sbk", b, U)  # (S, B, K)
    return vals.amax(0).amin(-1)


def test_shared_controls_match_brute_force():
    # ẋ₁ = u₁ + 0.5u₂, ẋ₂ = −0.3u₁ + u₂ + 0.2x₂: both controls act on both subsystems
    sys = linear_system([[0.0, 0.0], [0.0, 0.2]], [[1.0, 0.5], [-0.3, 1.0]], [-1.0, -0.5],
                        [1.0, 0.5], name="shared")
    x = torch.rand(3000, 2, generator=torch.Generator().manual_seed(2), dtype=torch.float64) * 2 - 1
    for combine in ("sum", "max"):
        W = QuadraticW([[[2.0]], [[1.0]]], [(0,), (1,)], 2, combine)
        values, a, b = subsystem_constraints(W, sys, x, gamma=1.0)
        exact = admissible_gap(a, b, sys.control_lo, sys.control_hi)
        brute = _brute_gap(a, b, sys.control_lo, sys.control_hi)
        lip = b.abs().sum(-1).amax(0) * (2.0 / 400)  # grid spacing ≤ 2/400 per control
        assert (exact <= brute + 1e-12).all()
        assert (brute - exact <= lip + 1e-12).all()
        out = certified_level(W, sys, x, gamma=1.0, tie_tol=0.0)
        if combine == "sum":  # the brute force brackets the level: surely bad / maybe bad
            w = values.sum(0)
            assert 0 < (brute > lip).float().mean() < 1
            assert float(w[brute > 0].min()) <= out["level"] <= float(w[brute > lip].min())
        else:  # only the maximizing subsystem's own set counts
            top = values.argmax(0)
            own = a + torch.minimum(b * sys.control_lo.double(), b * sys.control_hi.double()).sum(-1)
            bad, w = own.gather(0, top.unsqueeze(0))[0] > 0, values.amax(0)
            want = float(w[bad].min()) if bad.any() else math.inf
            assert out["level"] == pytest.approx(want, rel=1e-12)
            # with every subsystem counted as tied, the max needs the whole intersection
            wide = certified_level(W, sys, x, gamma=1.0, tie_tol=1e9)
            assert wide["empty_fraction"] == float((exact > 0).double().mean()) > 0
    # the shared controls matter: each subsystem alone is feasible on more states than the pair
    own = a + torch.minimum(b * sys.control_lo.double(), b * sys.control_hi.double()).sum(-1)
    assert ((own <= 0).all(0) & (exact > 0)).any()


def test_three_constraints_two_controls_match_brute_force():
    g = torch.Generator().manual_seed(3)
    a = torch.rand(3, 500, generator=g, dtype=torch.float64) * 2 - 1.5
    b = torch.rand(3, 500, 2, generator=g, dtype=torch.float64) * 4 - 2
    lo, hi = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])
    exact = admissible_gap(a, b, lo, hi)
    brute = _brute_gap(a, b, lo, hi)
    assert (exact <= brute + 1e-12).all()
    assert (brute - exact).max() < 4 * 2.0 / 400 * 2


def test_certified_w_is_clipped():
    W = QuadraticW([torch.eye(2)], [(0, 1)], 2)
    Wc = CertifiedW(W, 1.0)
    x = torch.tensor([[0.5, 0.0], [2.0, 0.0]], dtype=torch.float64)
    w, g = Wc.value_and_grad(x)
    assert w.tolist() == [0.25, 1.0]
    assert g.tolist() == [[1.0, 0.0], [0.0, 0.0]]
    with pytest.raises(ValueError, match="level"):
        CertifiedW(W, 0.0)


def test_wrong_system_is_rejected():
    sys, P, gamma = _double_integrators(1.0)
    W = QuadraticW([[[1.0]]], [(0,)], 1)
    with pytest.raises(ValueError, match="another system"):
        certified_level(W, sys, torch.zeros(3, 4), gamma=1.0)


def test_exempt_states_do_not_lower_the_level():
    sys, P, gamma = _double_integrators(umax=0.5)
    W = QuadraticW([P, P], [(0, 1), (2, 3)], 4, "sum")
    x = torch.rand(4000, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 2 - 1
    plain = certified_level(W, sys, x, gamma=gamma)
    radius = 0.8
    inner = lambda s: s.norm(dim=-1) <= radius
    out = certified_level(W, sys, x, gamma=gamma, exempt=inner)
    values, a, b = subsystem_constraints(W, sys, x, gamma)
    gap = admissible_gap(a, b, sys.control_lo, sys.control_hi)
    bad = (gap > 0) & ~inner(x)
    assert out["level"] == pytest.approx(float(values.sum(0)[bad].min()), rel=1e-12)
    assert out["level"] > plain["level"]
    assert out["exempt_fraction"] == pytest.approx(float(inner(x).double().mean()))
