"""Settings that would be silently accepted, or refused with a poor message (issue 39). The
rule: a setting without effect in its context is refused, naming it and what would make it
count; where a study's shared settings make it idle for one variant, the study warns once
instead. Each row failed (accepted, or another message) on main at e59c414."""

import argparse
import math
import shutil

import pytest

from ndclf.config import ConfigError, load_config

from hardening_helpers import ROOT, tiny_config, tiny_rl, write_yaml


def _train(path, *overrides):
    from ndclf.commands import train as train_cmd
    return train_cmd.main(argparse.Namespace(config=str(path), overrides=list(overrides),
                                             resume=False, overwrite=False, no_progress=True))


# ---------------------------------------------------------------------------- refused at load
LOAD_CASES = [
    ("frames below the SAC warm-up", ["rl.frames=10"],
     r"rl\.frames: .*below sac\.init_random_frames \(20\): no gradient update"),
    ("PPO frames below one batch", ["rl.algo=ppo", "rl.ppo.frames_per_batch=64",
                                    "rl.ppo.minibatch_size=8", "rl.frames=40"],
     r"rl\.frames: .*below one PPO batch \(ppo\.frames_per_batch = 64\)"),
    ("explore noise 1e9", ["rl.explore.noise=1e9"], r"explore\.noise.*\[0\.0, 10\.0\]"),
    ("huge seed", ["rl.seed=100000000000000000000000"],
     r"rl\.seed: .*must be an integer in \[0, 2\*\*62\)"),
    ("seed 2**62", [f"rl.seed={2 ** 62}"], r"rl\.seed: .*must be an integer in \[0, 2\*\*62\)"),
    ("tiny smoothmax temperature", ["rl.combine_temperature=1e-40"],
     r"rl\.combine_temperature: .*must be >= 1e-06 .*float32"),
]


@pytest.mark.parametrize("label, overrides, match", LOAD_CASES, ids=[c[0] for c in LOAD_CASES])
def test_refused_when_the_config_loads(tmp_path, label, overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(tiny_config(tmp_path), overrides)
    with pytest.raises(ConfigError, match=match):
        _train(tiny_config(tmp_path), *overrides)
    assert not (tmp_path / "runs").exists()


def test_the_seed_bound_is_the_one_of_control_and_scale():
    from ndclf.commands import control, scale
    from ndclf.rl.settings import SEED_LIMIT
    assert control.SEED_LIMIT is SEED_LIMIT and scale.SEED_LIMIT is SEED_LIMIT == 2 ** 62


# ---------------------------------------------------------------------------- without effect
IDLE_CASES = [
    ("until with a constant schedule", ["rl.beta_schedule.until=500"],
     r"rl\.beta_schedule\.until: 500 has no effect .*kind 'linear' or 'exponential'"),
    ("temperature with combine sum", ["rl.shaping=dclf", "rl.combine=sum",
                                      "rl.combine_temperature=0.5"],
     r"rl\.combine_temperature: 0\.5 has no effect .*combine: smoothmax"),
    ("combine on clvf", ["rl.shaping=clvf", "rl.combine=max"],
     r"rl\.combine: 'max' has no effect .*shaping 'clvf' combines nothing"),
    ("combine on reach_full", ["rl.shaping=reach_full", "rl.combine=sum"],
     r"rl\.combine: 'sum' has no effect .*'reach_full' combines nothing"),
    ("smoothmax without shaping", ["rl.combine=smoothmax"],
     r"rl\.combine: 'smoothmax' has no effect .*shaping 'none' combines nothing"),
    ("explore noise without a guide", ["rl.explore.noise=0.5"],
     r"rl\.explore\.noise: 0\.5 has no effect .*explore\.guide 'greedy' or 'qp'"),
    ("potential mode without shaping", ["rl.shaping_mode=potential"],
     r"rl\.shaping_mode: 'potential' has no effect .*other than 'none'"),
]


@pytest.mark.parametrize("label, overrides, match", IDLE_CASES, ids=[c[0] for c in IDLE_CASES])
def test_a_setting_without_effect_is_refused_by_train(tmp_path, label, overrides, match):
    with pytest.raises(ConfigError, match=match):
        _train(tiny_config(tmp_path), *overrides)
    assert not (tmp_path / "runs").exists()


def test_settings_that_count_are_not_idle(tmp_path):
    cfg = load_config(tiny_config(tmp_path), [
        "rl.shaping=dclf", "rl.combine=smoothmax", "rl.combine_temperature=0.5",
        "rl.beta_schedule.kind=linear", "rl.beta_schedule.until=30", "rl.explore.guide=greedy",
        "rl.explore.noise=0.5", "rl.shaping_mode=potential"])
    assert cfg.rl.idle_settings() == []
    unset = load_config(tiny_config(tmp_path), ["rl.shaping=dclf", "rl.combine_temperature=0.5"])
    assert unset.rl.idle_settings() == []  # combine unset: the fit's combination may be smoothmax


def _study(tmp_path, variants, overrides) -> str:
    shutil.copytree(ROOT / "checkpoints" / "dubins", tmp_path / "ck")
    return str(tiny_config(tmp_path, study={
        "seeds": 2, "overrides": overrides, "results_dir": str(tmp_path / "res"),
        "criterion": {"metric": "success_rate", "threshold": 0.5}, "variants": variants}))


def test_a_study_warns_once_where_its_shared_overrides_are_idle_for_a_variant(tmp_path, capsys):
    from ndclf.study.runner import plan_study
    path = _study(tmp_path, [{"name": "dclf", "overrides": {"rl.shaping": "dclf"}},
                             {"name": "none", "overrides": {"rl.shaping": "none"}}],
                  ["rl.combine=max"])
    plan = plan_study(path)
    err = capsys.readouterr().err
    assert err.count("warning: rl.combine: 'max' has no effect") == 1, err
    assert "variant 'none': warning" in err and "variant 'dclf': warning" not in err
    assert {s.variant: s.idle_ok for s in plan.pending} == {"dclf": (), "none": ("combine",)}


def test_a_study_refuses_a_variants_own_setting_without_effect(tmp_path):
    from ndclf.study.runner import plan_study
    path = _study(tmp_path, [{"name": "none", "overrides": {"rl.shaping": "none",
                                                            "rl.combine": "max"}}], [])
    with pytest.raises(ConfigError, match=r"study variant 'none': rl\.combine: 'max' has no "
                                          r"effect"):
        plan_study(path)


# ---------------------------------------------------------------------------- other inputs
def test_a_mapping_given_to_set_is_merged_into_its_section(tmp_path):
    cfg = load_config(tiny_config(tmp_path), ["rl={algo: sac, gamma: 0.9}",
                                              "rl.sac={batch_size: 4}"])
    assert cfg.rl.gamma == 0.9 and cfg.rl.frames == 40  # the rest of rl kept, not the defaults
    assert cfg.rl.sac.batch_size == 4 and list(cfg.rl.sac.hidden) == [8]
    assert cfg.rl.env == {"max_steps": 10}


TWIN = '''
import torch
from ndclf.systems import ControlAffineSystem, SubsystemSpec, goal_definition

def make_system():
    model = ControlAffineSystem(
        state_dim=2, control_dim=1, drift=lambda x: -x,
        control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
        control_lo=[-1.0], control_hi=[1.0], name="twin", state_names=["p", "q"],
        state_lo=[-2.0, -2.0], state_hi=[2.0, 2.0], goal=[0.0, 0.0],
        decomposition=[SubsystemSpec("a", (0,), (0,)), SubsystemSpec("b", (1,), (0,))])
    return goal_definition(model)
'''


@pytest.mark.parametrize("key, value, match", [
    ("start_lo", "[-3.0, -1.0]", r"rl\.env\.start_lo: entry 0 is -3\.0, outside the state box "
                                 r"on state 0 \(p\): \[-2\.0, 2\.0\]"),
    ("start_hi", "[1.0, 2.5]", r"rl\.env\.start_hi: entry 1 is 2\.5, outside the state box on "
                               r"state 1 \(q\)"),
])
def test_an_own_systems_start_box_outside_the_state_box_is_refused(tmp_path, key, value, match):
    (tmp_path / "twin.py").write_text(TWIN)
    path = write_yaml(tmp_path / "twin.yaml", {
        "experiment": "twin", "system": "twin.py:make_system", "rl": tiny_rl(tmp_path)})
    with pytest.raises(ConfigError, match=match):
        load_config(path, [f"rl.env.{key}={value}"])
    load_config(path, ["rl.env.start_lo=[-2.0, -1.0]", "rl.env.start_hi=[2.0, 1.0]"])


def test_a_config_named_like_a_section_names_the_file_not_study_study(tmp_path):
    path = tiny_config(tmp_path, study={"variants": [{"name": "a"}]})
    named = tmp_path / "study.yaml"  # what a results folder holds
    named.write_text(path.read_text())
    with pytest.raises(ConfigError) as info:
        load_config(named, ["study.seeds=0"])
    assert str(info.value).startswith("study.yaml: study.seeds: seeds must be an integer >= 1")


def test_a_folder_given_as_the_config_is_named_a_folder(tmp_path):
    with pytest.raises(ConfigError, match=r"is a folder, not a YAML file"):
        load_config(tmp_path)


def test_make_shaped_env_checks_the_state_dimension_at_construction():
    from ndclf.rl.gym_shaping import make_shaped_env

    def W(x):  # takes 3 states
        if x.shape[-1] != 3:
            raise ValueError(f"W takes states (B, 3), got {tuple(x.shape)}")
        return (x ** 2).sum(-1)

    for library in ("torchrl", "gymnasium"):
        with pytest.raises(ValueError, match=r"state_fn gives states of dimension 2, and W fails"):
            make_shaped_env("Pendulum-v1", W=W, state_fn=lambda o: o[..., :2], library=library)
    with pytest.raises(ValueError, match=r"W must map states \(B, n\) to \(B,\); got \(1, 1\)"):
        make_shaped_env("Pendulum-v1", W=lambda x: x[:, :1], state_fn=lambda o: o[..., :2])


# ---------------------------------------------------------------------------- progress off a TTY
def test_the_solvers_progress_off_a_terminal_is_plain_lines(capsys):
    import torch

    from ndclf.grid_solver import Grid, solve_clvf
    from ndclf.systems import ControlAffineSystem
    line = ControlAffineSystem(1, 1, drift=lambda x: torch.zeros_like(x),
                               control_matrix=lambda x: torch.ones(*x.shape[:-1], 1, 1,
                                                                   dtype=x.dtype),
                               control_lo=[-1.0], control_hi=[1.0], name="line")
    solve_clvf(line, Grid(lo=[-2.0], hi=[2.0], shape=[21]), gamma=1.0, scheme="first",
               progress=True, compile=False, max_iterations=30)
    err = capsys.readouterr().err  # captured: not a terminal
    assert "\r" not in err and "step" in err


def test_the_fits_progress_off_a_terminal_is_plain_lines(tmp_path, capsys):
    from ndclf.grid_solver import ValueGrid
    from ndclf.neural import FitSettings
    from ndclf.neural.fit import fit_subsystem
    from ndclf.systems import get_system
    grid = tmp_path / "g.pt"
    from ndclf.grid_solver import Grid, solve_clvf
    sub = get_system("dubins").subsystem("x1_theta")
    vg = solve_clvf(sub, Grid(lo=[-3.0, -math.pi], hi=[3.0, math.pi], shape=[9, 8],
                              periodic=[False, True]), gamma=0.5, scheme="first",
                    progress=False, compile=False, max_iterations=20)
    vg.save(grid)
    settings = FitSettings(max_epochs=2, train_samples=64, batch_size=32, hidden=[8],
                           progress=True)
    fit_subsystem(ValueGrid.load(grid), sub, settings, log_dir=tmp_path / "logs", name="x")
    err = capsys.readouterr().err
    assert "\r" not in err and "fit x: " in err and "epoch" in err


def test_an_ndclf_gym_id_works_without_importing_gym_envs_and_an_unknown_id_is_explained(
        monkeypatch):
    import sys

    import gymnasium as gym

    from ndclf.rl.gym_shaping import make_shaped_env
    import ndclf.rl.gym_envs  # noqa: F401 - so that the ids can be taken out below
    for env_id in ("ndclf/Dubins-v0", "ndclf/Drone-v0"):
        monkeypatch.delitem(gym.registry, env_id)  # as in a fresh interpreter
    monkeypatch.delitem(sys.modules, "ndclf.rl.gym_envs")
    env = make_shaped_env("ndclf/Dubins-v0", W=lambda x: (x ** 2).sum(-1),
                          state_fn=lambda o: o[..., :3], library="gymnasium")
    assert env.observation_space.shape == (4,)
    with pytest.raises(ValueError, match=r"does not know the env id 'nosuch/Env-v0'.*import "
                                         r"ndclf\.rl\.gym_envs"):
        make_shaped_env("nosuch/Env-v0", W=lambda x: x.sum(-1), state_fn=lambda o: o)
