"""The model-based lookahead of an external env (Lunar Lander, issue 37): the identified model's
step map as the one-step predictor, realisable controls only, evaluated on the real env.

Mutations tried (each fails a test here): ``effort_order`` returning the samples unsorted;
``model_lookahead`` without its box-exit failure; the step at another period than ``dt``;
``SystemDefinition.realisable_samples`` returning the samples unmapped (and Lunar Lander without
``applied_control``); ``ndclf control`` writing ``predictor: "env"`` for Lunar Lander or
skipping the lookahead there again.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest
import torch

from ndclf.commands import control as control_cmd
from ndclf.commands.solve import sampled_controls
from ndclf.config import load_config
from ndclf.control import equilibrium_control
from ndclf.control.lookahead import effort_order, model_lookahead
from ndclf.potentials.gymnasium_shaping import GymShapingW
from ndclf.systems import get_definition
from ndclf.systems.lunar_lander import DT, applied_control

ROOT = Path(__file__).resolve().parents[2]


def _rk4(system, x, u, dt):
    """One RK4 step of ẋ = f(x) + G(x)u with u held, written out here (independent of
    ``held_step``)."""
    def rate(z):
        return system.drift(z) + (system.control_matrix(z) @ u.unsqueeze(-1)).squeeze(-1)
    k1 = rate(x)
    k2 = rate(x + 0.5 * dt * k1)
    k3 = rate(x + 0.5 * dt * k2)
    k4 = rate(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _lunar_samples():
    cfg = load_config(ROOT / "configs" / "lunar_lander.yaml")
    definition = get_definition("lunar_lander")
    system = definition.system
    return system, control_cmd.lookahead_samples(cfg, system, equilibrium_control(system),
                                                 definition)


def test_samples_are_realisable_by_the_engines():
    system, samples = _lunar_samples()
    # every sample is a control the env applies as it is (its engine mapping is the identity
    # on it), and no two samples are the same applied control
    assert torch.allclose(applied_control(samples), samples, atol=1e-12)
    assert len({tuple(r) for r in samples.tolist()}) == samples.shape[0]
    # the dead zones are gone: main throttle 0 or >= 0.5, side throttle 0 or |u2| >= 0.5
    u1, u2 = samples[:, 0], samples[:, 1]
    assert bool(((u1 == 0) | (u1 >= 0.5)).all()) and bool(((u2 == 0) | (u2.abs() >= 0.5)).all())
    # the hover throttle is among them, and the box's vertices
    assert bool((u1 - equilibrium_control(system)[0]).abs().min() < 1e-12)
    for v in ([0.0, -1.0], [0.0, 1.0], [1.0, -1.0], [1.0, 1.0]):
        assert bool((samples == torch.tensor(v, dtype=samples.dtype)).all(-1).any())
    # the sampled-data solve maps its controls the same way
    sub = system.subsystem("x_vx_theta_omega")
    solved = sampled_controls(sub, None, 5, get_definition("lunar_lander").applied_control)
    assert torch.allclose(applied_control(solved), solved, atol=1e-12)
    assert solved.shape[0] < 25  # 0.25 -> 0.5 and -0.25/0.25 -> the nearer realisable value


class _FallFaster:
    """W = vy: lower is better the faster the lander falls, so the argmin would leave the box
    (vy < −8 m/s) unless leaving counts as a failure."""

    def __call__(self, x):
        return x[:, 3]


@pytest.mark.parametrize("W", [GymShapingW(), _FallFaster()], ids=["gym_shaping", "fall"])
def test_model_lookahead_is_the_argmin_by_brute_force(W):
    system, samples = _lunar_samples()
    gen = torch.Generator().manual_seed(5)
    lo, hi = system.state_lo.double(), system.state_hi.double()
    x = lo + (hi - lo) * torch.rand(12, 6, generator=gen, dtype=torch.float64)
    x[:4, 3] = -7.95  # falling at the box's edge: some controls leave the box (vy < -8)
    x[:4, 4] = 0.0
    u = model_lookahead(W, system, DT, samples)(x)
    ordered = effort_order(samples)
    for b in range(x.shape[0]):
        best, pick = math.inf, ordered[0]
        for k in range(ordered.shape[0]):
            y = _rk4(system, x[b:b + 1], ordered[k], DT)
            out = bool(((y < lo) | (y > hi)).any())
            score = math.inf if out else float(W(y))
            if score < best:  # strict: the first (least effort) sample wins a tie
                best, pick = score, ordered[k]
        assert torch.allclose(u[b], pick), (b, u[b], pick)
    if isinstance(W, _FallFaster):  # the box exit decided there: the main engine on (free fall
        assert bool((u[:4, 0] >= 0.5).all())  # would leave the box at vy < -8 m/s)


def test_ties_go_to_the_least_effort():
    system, samples = _lunar_samples()

    class Flat:
        def __call__(self, x):
            return torch.zeros(x.shape[0], dtype=x.dtype)

    x = torch.zeros(3, 6, dtype=torch.float64)
    x[:, 1] = 5.0
    u = model_lookahead(Flat(), system, DT, samples)(x)
    assert torch.equal(u, torch.zeros(3, 2, dtype=torch.float64))  # engines off
    assert torch.equal(effort_order(torch.tensor([[1.0, 1.0], [0.5, 0.0], [0.0, -1.0]])),
                       torch.tensor([[0.5, 0.0], [0.0, -1.0], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="dt"):
        model_lookahead(Flat(), system, 0.0, samples)


def test_control_command_runs_the_model_based_lookahead_on_the_real_env(tmp_path, monkeypatch,
                                                                         capsys):
    pytest.importorskip("gymnasium")
    monkeypatch.chdir(ROOT)
    parser = argparse.ArgumentParser()
    control_cmd.add_arguments(parser)
    args = parser.parse_args([str(ROOT / "configs" / "lunar_lander.yaml"), "--W", "gym_shaping",
                              "--controller", "lookahead", "--episodes", "2",
                              "--out-dir", str(tmp_path)])
    assert control_cmd.main(args) == 0
    (row,) = json.loads((tmp_path / "lunar_lander" / "control.json").read_text())
    assert row["controller"] == "lookahead" and row["predictor"] == "model"
    assert row["episodes"] == 2 and 0.0 <= row["success_rate"] <= 1.0
    out = capsys.readouterr().out
    assert "lookahead(model)" in out and "model-based lookahead" in out
    header = (tmp_path / "lunar_lander" / "control.csv").read_text().splitlines()[0]
    assert header.startswith("system,variant,controller,predictor")


def test_predicted_success_wins_and_reach_kinds_predict_their_targets(monkeypatch):
    system, samples = _lunar_samples()
    x = torch.zeros(2, 6, dtype=torch.float64)
    x[:, 1] = 5.0
    # W prefers the least vy, but a landing with vy > -0.01 m/s counts as a success (−∞)
    u = model_lookahead(_FallFaster(), system, DT, samples,
                        success=lambda y: y[:, 3] > -0.01)(x)
    # the hover throttle and above land there; the least effort among them is the hover
    hover = float(equilibrium_control(system)[0])
    assert torch.allclose(u, torch.tensor([[hover, 0.0]] * 2, dtype=torch.float64))
    # the time-to-reach kinds, and only they, stand their reach targets in for the env's success
    from ndclf import potentials
    assert {k.name for k in potentials.KINDS.values() if k.reach_target} == {
        "reach", "reach_full", "reach_sampled", "reach_sampled_full"}
    monkeypatch.chdir(ROOT)
    cfg = load_config(ROOT / "configs" / "lunar_lander.yaml")
    inside = control_cmd.reach_success(cfg, system)
    z = torch.zeros(3, 6, dtype=torch.float64)
    z[1, 1] = 0.5  # above the y target (|y| <= 0.26 m at rest)
    z[2, 0] = 1.5  # beside the x target
    assert inside(z).tolist() == [True, False, False]
