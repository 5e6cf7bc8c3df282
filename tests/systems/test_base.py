"""ControlAffineSystem / FiniteControlSystem: validation, subsystem views, Hamiltonians."""

import itertools
import math

import pytest
import torch

from ndclf.systems import (ControlAffineSystem, FiniteControlSystem, SubsystemSpec, dubins_car,
                           get_system, project)

torch.set_num_threads(1)


def _integrator(**kw):
    """ẋ = u on R², |u_i| <= 1 (used for validation tests)."""
    defaults = dict(state_dim=2, control_dim=2, drift=lambda x: torch.zeros_like(x),
                    control_matrix=lambda x: torch.eye(2, dtype=x.dtype).expand(*x.shape, 2),
                    control_lo=[-1, -1], control_hi=[1, 1])
    defaults.update(kw)
    return ControlAffineSystem(**defaults)


def test_wrong_drift_shape_raises():
    sys_ = _integrator(drift=lambda x: torch.zeros(x.shape[0], 3, dtype=x.dtype))
    with pytest.raises(ValueError, match="drift must return shape"):
        sys_.drift(torch.zeros(4, 2))


def test_wrong_control_matrix_shape_raises():
    sys_ = _integrator(control_matrix=lambda x: torch.zeros(*x.shape, 3, dtype=x.dtype))
    with pytest.raises(ValueError, match="control_matrix must return shape"):
        sys_.control_matrix(torch.zeros(4, 2))


def test_wrong_state_shape_raises():
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        _integrator().dynamics(torch.zeros(4, 3), torch.zeros(4, 2))


def test_control_bounds_lo_above_hi_raises():
    with pytest.raises(ValueError, match=r"control_lo\[1\]"):
        _integrator(control_lo=[-1, 2], control_hi=[1, 1])


def test_state_bounds_lo_not_below_hi_raises():
    with pytest.raises(ValueError, match=r"state_lo\[0\]"):
        _integrator(state_lo=[1, 0], state_hi=[1, 1])


def test_dubins_subsystem_view_equals_full_rows():
    car = dubins_car()
    gen = torch.Generator().manual_seed(1)
    x = car.sample_states(200, gen)
    u = (torch.rand(200, 1, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi / 4
    full = car.dynamics(x, u)
    for spec in car.decomposition:
        sub = car.subsystem(spec.name)
        assert sub.state_dim == len(spec.states) and sub.control_dim == 1
        z = car.project(x, spec.name)
        assert torch.equal(z, x[:, list(spec.states)])
        torch.testing.assert_close(sub.dynamics(z, u), full[:, list(spec.states)])
        assert sub.periodic == tuple(car.periodic[i] for i in spec.states)
        torch.testing.assert_close(sub.state_lo, car.state_lo[list(spec.states)])


@pytest.mark.parametrize("name", ["lunar_lander", "drone"])
def test_every_declared_subsystem_view_equals_full_rows(name):
    system = get_system(name)
    gen = torch.Generator().manual_seed(5)
    x = system.sample_states(100, gen)
    lo, hi = system.control_lo, system.control_hi
    u = lo + torch.rand(100, system.control_dim, generator=gen, dtype=torch.float64) * (hi - lo)
    full = system.dynamics(x, u)
    for spec in system.decomposition:
        sub = system.subsystem(spec.name)
        got = sub.dynamics(system.project(x, spec.name), u[:, list(spec.controls)])
        torch.testing.assert_close(got, full[:, list(spec.states)])


def test_subsystem_by_index_infers_controls_and_names():
    lander = get_system("lunar_lander")
    sub = lander.subsystem([5, 1, 3, 4])  # unsorted on purpose
    assert sub.state_names == ("y", "vy", "theta", "omega")
    assert sub.control_dim == 2  # both engines act on (vy, ω)
    drone = get_system("drone")
    assert drone.subsystem((2, 5)).control_names == ("thrust",)


def test_subsystem_rejects_bad_indices_and_names():
    car = dubins_car()
    with pytest.raises(ValueError, match="distinct indices"):
        car.subsystem([0, 0])
    with pytest.raises(ValueError, match="distinct indices"):
        car.subsystem([0, 3])
    with pytest.raises(KeyError, match="x1_theta"):
        car.subsystem("nope")


def test_module_project_matches_method():
    x = torch.arange(12.0).reshape(4, 3)
    torch.testing.assert_close(project(x, (0, 2)), dubins_car().project(x, "x1_theta"))


@pytest.mark.parametrize("name", ["dubins", "lunar_lander", "drone"])
def test_hamiltonian_equals_brute_force_over_box_vertices(name):
    system = get_system(name)
    gen = torch.Generator().manual_seed(2)
    x = system.sample_states(300, gen)
    p = torch.randn(300, system.state_dim, generator=gen, dtype=torch.float64)
    vertices = list(itertools.product(*zip(system.control_lo.tolist(), system.control_hi.tolist())))
    values = torch.stack([(p * system.dynamics(x, torch.tensor(v, dtype=torch.float64).expand(300, -1)))
                          .sum(-1) for v in vertices], dim=-1)
    brute = values.min(-1).values
    torch.testing.assert_close(system.hamiltonian(x, p), brute)
    u_star = system.optimal_control(x, p)
    torch.testing.assert_close((p * system.dynamics(x, u_star)).sum(-1), brute)
    assert torch.all(u_star >= system.control_lo) and torch.all(u_star <= system.control_hi)


def test_finite_control_hamiltonian_equals_brute_force():
    def f(x, u):  # not control-affine: u enters squared and through a sine
        return torch.stack([x[..., 1] * u[..., 0] ** 2, torch.sin(u[..., 1] + x[..., 0])], dim=-1)

    controls = [[-1.0, 0.3], [0.5, -2.0], [2.0, 1.0], [0.0, 0.0], [-1.5, 3.0]]
    system = FiniteControlSystem(2, 2, f, controls)
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(100, 2, generator=gen, dtype=torch.float64)
    p = torch.randn(100, 2, generator=gen, dtype=torch.float64)
    brute = torch.empty(100, dtype=torch.float64)
    best_u = torch.empty(100, 2, dtype=torch.float64)
    for b in range(100):  # per sample, by plain Python
        vals = [float(p[b] @ f(x[b], torch.tensor(c, dtype=torch.float64))) for c in controls]
        k = min(range(len(controls)), key=vals.__getitem__)
        brute[b], best_u[b] = vals[k], torch.tensor(controls[k])
    torch.testing.assert_close(system.hamiltonian(x, p), brute)
    torch.testing.assert_close(system.optimal_control(x, p), best_u)


def test_finite_control_rejects_bad_controls():
    with pytest.raises(ValueError, match=r"controls must have shape \(K, 2\)"):
        FiniteControlSystem(2, 2, lambda x, u: x, [[1.0, 2.0, 3.0]])


def test_wrap_periodic_axis_only():
    car = dubins_car()
    x = torch.tensor([[7.0, -9.0, 3 * math.pi / 2], [0.0, 0.0, -math.pi - 0.1]], dtype=torch.float64)
    w = car.wrap(x)
    torch.testing.assert_close(w[:, :2], x[:, :2])
    torch.testing.assert_close(w[:, 2], torch.tensor([-math.pi / 2, math.pi - 0.1], dtype=torch.float64))


def test_decomposition_indices_validated():
    with pytest.raises(ValueError, match="state index 5 out of range"):
        _integrator(decomposition=[SubsystemSpec("bad", (0, 5), (0,))])


def test_box_centre_half_width_and_unit_maps():
    """Box: c = (lo + hi)/2, r = (hi − lo)/2; ±1 maps onto the bounds and back."""
    from ndclf.systems.box import Box
    lo, hi = torch.tensor([0.0, -2.0, 1.0]), torch.tensor([1.0, 2.0, 1.0])
    box = Box.from_bounds(lo, hi)
    assert torch.equal(box.centre, torch.tensor([0.5, 0.0, 1.0]))
    assert torch.equal(box.half_width, torch.tensor([0.5, 2.0, 0.0]))
    assert torch.equal(box.from_unit(-torch.ones(3)), lo)
    assert torch.equal(box.from_unit(torch.ones(3)), hi)
    ab = Box.from_bounds(lo[:2], hi[:2])
    assert torch.equal(ab.to_unit(lo[:2]), -torch.ones(2)) and torch.equal(ab.to_unit(hi[:2]),
                                                                           torch.ones(2))
    with pytest.raises(Exception):
        box.centre = lo  # frozen


def test_optimal_control_on_an_asymmetric_box_is_the_box_corner():
    """argmin of p·G u over [lo, hi]: lo where p·G > 0, hi where p·G < 0, the centre at 0 (the
    Box's centre and half-width, not a box symmetric about 0)."""
    system = _integrator(control_lo=[0.0, -3.0], control_hi=[1.0, 1.0])
    x = torch.zeros(3, 2, dtype=torch.float64)
    p = torch.tensor([[1.0, -1.0], [-1.0, 1.0], [0.0, 0.0]], dtype=torch.float64)
    u = system.optimal_control(x, p)
    assert torch.equal(u, torch.tensor([[0.0, 1.0], [1.0, -3.0], [0.5, -1.0]], dtype=torch.float64))
    assert torch.equal(system.hamiltonian(x, p), (p * u).sum(-1))
