"""The one-step lookahead controller against a brute force over the env's own MDP step."""

from __future__ import annotations

import math

import torch

from ndclf.commands.control import gate_reading, lookahead_samples
from ndclf.control.lookahead import lookahead_control, task_lookahead
from ndclf.grid_solver.sampled import control_samples
from ndclf.systems import get_definition
from ndclf.systems.drone import DroneEnvSettings


class _Quadratic:
    """W = Σ wᵢ xᵢ² on the drone's states (a smooth stand-in for any W)."""

    def __init__(self):
        self.w = torch.tensor([1.0, 1.0, 2.0, 0.5, 0.5, 0.3, 0.1, 0.1, 0.01, 0.01])

    def __call__(self, x):
        return (self.w.to(x) * x * x).sum(-1)


def test_lookahead_is_the_argmin_over_the_envs_own_step():
    definition = get_definition("drone")
    task = definition.make_task(DroneEnvSettings(dt=0.1, max_steps=50))
    system = definition.system
    samples = control_samples(system.control_lo, system.control_hi, 3)
    W = _Quadratic()
    gen = torch.Generator().manual_seed(3)
    x = task.sample_initial_states(6, gen, dtype=torch.float64)
    x[:, 3:6] = torch.randn(6, 3, generator=gen, dtype=torch.float64) * 0.5
    u = task_lookahead(W, task, samples)(x)
    to_action = definition.action_of_control()
    for b in range(x.shape[0]):
        best, pick = math.inf, None
        for k in range(samples.shape[0]):
            # the MDP's own step from the env action of this control (an independent path:
            # action clipping and the affine map back to the control, then the RK4 step)
            out = task.step(x[b:b + 1], to_action(samples[k:k + 1]),
                            torch.zeros(1, 1, dtype=torch.long))
            score = float(W(out["state"]))
            if bool(out["success"]):
                score = -math.inf
            elif bool(out["failure"]):
                score = math.inf
            if score < best - 1e-12:
                best, pick = score, samples[k]
        assert torch.allclose(u[b], pick), (b, u[b], pick)


class _TwoParts:
    """W = max(V₁, V₂) with V₁ = x₀², V₂ = x₁² and a subsystem_values view (a GridDCLF-like)."""

    def subsystem_values(self, x):
        return torch.stack([x[:, 0] ** 2, x[:, 1] ** 2])

    def __call__(self, x):
        return self.subsystem_values(x).amax(0)


def test_ties_of_a_max_are_broken_by_the_sum_of_its_parts():
    # ẋ = u on two axes: from (2, 0.5) the max is set by axis 0 whatever u₁ does (within the
    # samples), so only the tie-break by the sum moves axis 1 toward 0
    step = lambda x, u: x + 0.1 * u  # noqa: E731
    controls = control_samples([-1.0, -1.0], [1.0, 1.0], 5)
    u = lookahead_control(_TwoParts(), step, torch.tensor([[2.0, 0.5]]), controls)
    assert u.tolist() == [[-1.0, -1.0]]
    # without the parts view the first of the tied samples wins (u₁ = −1 is first: same here),
    # so check a state where the first tied sample is the wrong one for axis 1
    u = lookahead_control(_TwoParts(), step, torch.tensor([[2.0, -0.5]]), controls)
    assert u.tolist() == [[-1.0, 1.0]]


def test_lookahead_samples_hold_the_equilibrium_and_the_gate_reading():
    from ndclf.config import load_config
    cfg = load_config("configs/drone.yaml")
    system = get_definition("drone").system
    hover = [0.0, 0.0, 9.81 / 1.1]
    s = lookahead_samples(cfg, system, hover)
    assert any(torch.allclose(row, torch.tensor(hover, dtype=torch.float64)) for row in s)
    assert s.shape[0] == 7 * 7 * 8  # reach.control_samples per axis, the hover thrust added
    ok = gate_reading({"variant": "reach_sampled", "success_rate": 1.0})
    bad = gate_reading({"variant": "reach", "success_rate": 0.005})
    assert "passes" in ok and "fails" in bad


def test_the_lookahead_guide_of_rl_explore_is_the_lookahead_controller():
    import pytest

    from ndclf.rl.guide import make_guide
    definition = get_definition("drone")
    task = definition.make_task(DroneEnvSettings(dt=0.1, max_steps=50))
    samples = control_samples(definition.system.control_lo, definition.system.control_hi, 3)
    W = _Quadratic()
    x = task.sample_initial_states(4, torch.Generator().manual_seed(1), dtype=torch.float64)
    guide = make_guide(W, definition.system, "lookahead", 0.2, task=task, samples=samples)
    assert torch.equal(guide(x), task_lookahead(W, task, samples)(x))
    with pytest.raises(ValueError, match="lookahead"):
        make_guide(W, definition.system, "lookahead", 0.2)
