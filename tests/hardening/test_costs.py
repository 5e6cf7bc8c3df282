"""Cost estimates before long work (issue 39): ``ndclf solve`` prints each grid's points,
memory and estimated time and refuses, with the figures, a grid larger than the machine's
memory unless --force; ``ndclf train`` and ``ndclf study`` estimate the replay buffer, env
batches and evaluation and refuse a run larger than the machine's memory before anything is
written (an allocation error, or a hang, and a run folder holding only config.yaml, before)."""

import argparse

import pytest

from ndclf.config import ConfigError

from hardening_helpers import tiny_config


def _solve(*argv) -> int:
    from ndclf.cli import main
    return main(["solve", *map(str, argv)])


def test_solve_refuses_a_grid_larger_than_the_machines_memory(tmp_path, capsys):
    cfg = tiny_config(tmp_path, subsystems=[{"name": "x1_theta", "shape": [100000, 100000]}])
    assert _solve(cfg) == 2
    err = capsys.readouterr().err
    assert "grid 'x1_theta': 10,000,000,000 points need ~" in err
    assert "this machine has available on cpu" in err and "--force" in err
    assert not (tmp_path / "out").exists()  # nothing solved or written


def test_solve_prints_each_grids_points_memory_and_time_before_marching(tmp_path, capsys):
    cfg = tiny_config(tmp_path, solver={"scheme": "first", "rk_order": 1, "compile": False,
                                        "max_iterations": 40, "progress": False})
    assert _solve(cfg) in (0, 1)
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith("x1_theta: "))
    assert "132 points, ~" in line and "16 arrays x 8 B" in line
    assert "s per step, at most 40 steps" in line


def _train(path, *overrides):
    from ndclf.commands import train as train_cmd
    return train_cmd.main(argparse.Namespace(config=str(path), overrides=list(overrides),
                                             resume=False, overwrite=False, no_progress=True))


@pytest.mark.parametrize("overrides, field, part", [
    (["rl.eval_episodes=1e11"], "rl.eval_episodes", "evaluation"),
    (["rl.num_envs=1e9", "rl.sac.frames_per_batch=1e9", "rl.frames=1e9"], "rl.num_envs", "envs"),
    (["rl.sac.buffer_size=1e12"], "rl.sac.buffer_size", "replay"),
])
def test_train_refuses_a_run_larger_than_the_machines_memory(tmp_path, overrides, field, part):
    with pytest.raises(ConfigError, match=rf"^{field}: the run would need ~.* more than the .* "
                                          rf"available on cpu; the largest part is the {part}"):
        _train(tiny_config(tmp_path), *overrides)
    assert not (tmp_path / "runs").exists()  # no run folder holding only config.yaml


def test_train_prints_its_memory_estimate(tmp_path, capsys):
    assert _train(tiny_config(tmp_path)) == 0
    err = capsys.readouterr().err
    assert "memory estimate: replay ~" in err and "(100 transitions)" in err
    assert "evaluation ~" in err and "(2 episodes)" in err


def test_a_study_refuses_a_variant_larger_than_the_machines_memory(tmp_path, capsys):
    from ndclf.study.runner import plan_study
    path = tiny_config(tmp_path, study={
        "seeds": 1, "results_dir": str(tmp_path / "res"),
        "criterion": {"metric": "success_rate", "threshold": 0.5},
        "variants": [{"name": "small"},
                     {"name": "huge", "overrides": {"rl.eval_episodes": 100000000000}}]})
    with pytest.raises(ConfigError, match=r"study variant 'huge': rl\.eval_episodes: the run "
                                          r"would need"):
        plan_study(str(path))
    path = tiny_config(tmp_path, study={
        "seeds": 1, "results_dir": str(tmp_path / "res"),
        "criterion": {"metric": "success_rate", "threshold": 0.5},
        "variants": [{"name": "small"}, {"name": "big", "overrides": {"rl.eval_episodes": 50}}]})
    plan_study(str(path))
    assert "largest run (variant 'big'), per worker: memory estimate:" in capsys.readouterr().err
