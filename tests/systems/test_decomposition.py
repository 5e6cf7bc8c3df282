"""Decomposition checks and discovery from the sampled Jacobian sparsity."""

import pytest
import torch

from ndclf.systems import (ControlAffineSystem, FiniteControlSystem, SubsystemSpec,
                           check_decomposition, find_decomposition, get_system)
from ndclf.systems.decomposition import closure, dependency_pattern

torch.set_num_threads(1)

PAPER = {
    "dubins": [(0, 2), (1, 2)],
    "lunar_lander": [(0, 2, 4, 5), (1, 3, 4, 5)],
    "drone": [(0, 3, 6, 8), (1, 4, 7, 9), (2, 5)],
}


@pytest.mark.parametrize("name", list(PAPER))
def test_find_decomposition_recovers_paper_groups(name):
    system = get_system(name)
    assert find_decomposition(system, system.state_lo, system.state_hi) == PAPER[name]
    # ... and they are the groups the model declares.
    assert [spec.states for spec in system.decomposition] == PAPER[name]


@pytest.mark.parametrize("name", list(PAPER))
def test_check_accepts_declared_decomposition(name):
    system = get_system(name)
    report = check_decomposition(system, system.decomposition, system.state_lo, system.state_hi)
    assert report.groups == tuple(PAPER[name])
    assert report.controls == tuple(spec.controls for spec in system.decomposition)


def test_sharing_reports():
    car = get_system("dubins")
    r = check_decomposition(car, PAPER["dubins"], car.state_lo, car.state_hi)
    assert r.shared_states == {2: (0, 1)} and r.shared_controls == {0: (0, 1)}
    assert not r.decoupled and "theta in groups [0, 1]" in r.summary()
    lander = get_system("lunar_lander")
    r = check_decomposition(lander, PAPER["lunar_lander"], lander.state_lo, lander.state_hi)
    assert r.shared_states == {4: (0, 1), 5: (0, 1)}
    assert r.shared_controls == {0: (0, 1), 1: (0, 1)}
    quad = get_system("drone")
    r = check_decomposition(quad, PAPER["drone"], quad.state_lo, quad.state_hi)
    assert r.decoupled and r.controls == ((0,), (1,), (2,))


@pytest.mark.parametrize("name, groups, offender", [
    ("dubins", [(0,), (1, 2)], "'theta'"),
    ("lunar_lander", [(0, 2, 4), (1, 3, 4, 5)], "'omega'"),
    ("lunar_lander", [(0, 2, 5), (1, 3, 4, 5)], "'theta'"),
    ("drone", [(0, 3, 8), (1, 4, 6, 7, 9), (2, 5)], "'theta_x'"),
    ("drone", [(0, 3, 6, 8), (1, 4, 7, 9), (2,), (5,)], "'vz'"),
])
def test_check_rejects_corrupted_decomposition_naming_the_state(name, groups, offender):
    system = get_system(name)
    with pytest.raises(ValueError, match=f"not self-contained.*depends on state {offender}"):
        check_decomposition(system, groups, system.state_lo, system.state_hi)


def test_check_rejects_uncovered_state_and_undeclared_control():
    car = get_system("dubins")
    with pytest.raises(ValueError, match="state 'x2' .* is in no group"):
        check_decomposition(car, [(0, 2)])
    quad = get_system("drone")
    bad = [SubsystemSpec("x", (0, 3, 6, 8), (1,)), *quad.decomposition[1:]]
    with pytest.raises(ValueError, match="uses control 'pitch_command'"):
        check_decomposition(quad, bad)


def test_check_validates_groups_and_box():
    car = get_system("dubins")
    with pytest.raises(ValueError, match="state index 7 out of range"):
        check_decomposition(car, [(0, 7)])
    with pytest.raises(ValueError, match="non-empty list"):
        check_decomposition(car, [])
    with pytest.raises(ValueError, match=r"lo\[1\] = 2.0 must be < hi\[1\]"):
        check_decomposition(car, PAPER["dubins"], [0, 2, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="lo must have 3 entries"):
        find_decomposition(car, [0, 0], [1, 1, 1])


def _chain_plus_pair():
    """x0' = x1, x1' = x2 + u0, x2' = -x2 (one chain); x3' = x4 x3, x4' = u1 (a pair)."""
    def drift(x):
        return torch.stack([x[..., 1], x[..., 2], -x[..., 2], x[..., 4] * x[..., 3],
                            torch.zeros_like(x[..., 0])], dim=-1)

    def control_matrix(x):
        G = torch.zeros(*x.shape, 2, dtype=x.dtype)
        G[..., 1, 0] = 1.0
        G[..., 4, 1] = 1.0
        return G

    return ControlAffineSystem(5, 2, drift, control_matrix, [-1, -1], [1, 1],
                               state_lo=[-1] * 5, state_hi=[1] * 5)


def test_closures_and_maximal_groups_on_a_synthetic_system():
    system = _chain_plus_pair()
    pattern = dependency_pattern(system)
    assert [closure(pattern, i) for i in range(5)] == [(0, 1, 2), (1, 2), (2,), (3, 4), (4,)]
    assert find_decomposition(system) == [(0, 1, 2), (3, 4)]
    report = check_decomposition(system, [(0, 1, 2), (3, 4)])
    assert report.controls == ((0,), (1,)) and report.decoupled


def test_dependence_active_only_in_part_of_the_box_is_found():
    # ẋ0 depends on x1 only where x1 > 0.5: sampling the box must still see it.
    system = FiniteControlSystem(
        2, 1, lambda x, u: torch.stack([torch.relu(x[..., 1] - 0.5), u[..., 0].expand_as(x[..., 1])], -1),
        [[-1.0], [1.0]], state_lo=[-1, -1], state_hi=[1, 1])
    assert find_decomposition(system) == [(0, 1)]
    # On a box where the switch never fires, the two states decouple.
    assert find_decomposition(system, [-1, -1], [1, 0.4]) == [(0,), (1,)]
