"""`ndclf train` config handling: bad configs fail with clear messages before any work starts."""

import argparse

import pytest
import yaml

from ndclf.commands import train as train_cmd
from ndclf.config import ConfigError, load_config

BASE = {"experiment": "t", "system": "dubins",
        "rl": {"algo": "sac", "shaping": "none", "frames": 80, "num_envs": 2,
               "eval_every": 0, "eval_episodes": 2, "checkpoint_every": 0, "progress": False,
               "env": {"max_steps": 20},
               "sac": {"hidden": [16], "batch_size": 16, "buffer_size": 100,
                       "frames_per_batch": 20, "init_random_frames": 20}}}


def _write(tmp_path, data, name="cfg.yaml"):
    path = tmp_path / name
    data = yaml.safe_load(yaml.safe_dump(data))
    data["rl"]["log_dir"] = str(tmp_path / "runs")
    data["checkpoint_dir"] = str(tmp_path / "checkpoints")
    data["output_dir"] = str(tmp_path / "out")
    path.write_text(yaml.safe_dump(data))
    return path


def _args(path, *overrides, resume=False):
    return argparse.Namespace(config=str(path), overrides=list(overrides), resume=resume,
                              no_progress=True)


@pytest.mark.parametrize("overrides, match", [
    (["rl.bogus=1"], r"rl: unknown key\(s\) 'bogus'"),
    (["rl.sac.batchsize=3"], r"rl.sac: unknown key\(s\) 'batchsize'"),
    (["rl.frames=lots"], r"rl.frames: expected an integer"),
    (["rl.algo=dqn"], r"rl.algo: got 'dqn'; allowed values: 'sac', 'ppo'"),
    (["rl.shaping=dlcf"], r"rl.shaping: shaping must be one of 'none', 'dclf'.*; got 'dlcf'"),
    (["rl.gamma=1.5"], r"gamma must be in \[0.0, 1.0\]"),
    (["rl.sac.frames_per_batch=21"], r"rl.sac.frames_per_batch \(21\) must be a multiple of "
                                     r"rl.num_envs \(2\)"),
    (["rl.env.max_steps=0"], r"max_steps"),
    (["rl.env.not_a_setting=0"], r"not_a_setting"),
    (["rl.shaping=dclf"], r"rl.shaping='dclf' needs .*dclf.json, which does not exist"),
    (["rl.shaping=clvf"], r"rl.shaping='clvf' needs .*full.pt"),
])
def test_bad_config_fails_before_work(tmp_path, overrides, match):
    path = _write(tmp_path, BASE)
    with pytest.raises(ConfigError, match=match):
        train_cmd.main(_args(path, *overrides))
    assert not (tmp_path / "runs").exists()  # nothing was started or written


def test_resume_without_checkpoint_is_a_config_error(tmp_path):
    path = _write(tmp_path, BASE)
    with pytest.raises(ConfigError, match="no checkpoint to resume from"):
        train_cmd.main(_args(path, resume=True))


def test_train_command_prints_final_line_and_records_config(tmp_path, capsys):
    path = _write(tmp_path, BASE)
    assert train_cmd.main(_args(path, "rl.gamma=0.95")) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1].startswith("final eval: success_rate=") and out[-1].endswith("frames=80")
    run_dir = tmp_path / "runs" / "t" / "sac-none-seed0"
    recorded = load_config(run_dir / "config.yaml")
    assert recorded.rl.gamma == 0.95 and recorded.rl.frames == 80
    # resuming a finished run does no more work and reports the same frame count
    assert train_cmd.main(_args(path, "rl.gamma=0.95", resume=True)) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].endswith("frames=80")


def test_run_command_trains_recipe_and_baseline_side_by_side(tmp_path, capsys):
    from ndclf.commands import run as run_cmd

    # the config's own discount (0.5) is neither job's, so the recorded one shows the job's won
    path = _write(tmp_path, {**BASE, "rl": {**BASE["rl"], "gamma": 0.5}})
    # both runs unshaped here (no W to make), tiny budget; the job's own overrides come first
    args = argparse.Namespace(name="dubins", config=str(path), resume=False, no_progress=True,
                              only=None, overrides=["rl.shaping=none", "rl.frames=40",
                                                    "rl.eval_every=20", "rl.checkpoint_every=0",
                                                    f"rl.log_dir={tmp_path / 'runs'}"])
    assert run_cmd.main(args) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1].startswith("final eval: success_rate=") and out[-1].endswith("frames=40")
    assert any(line.strip().startswith("recipe ") for line in out)
    assert any(line.strip().startswith("baseline ") for line in out)
    png = tmp_path / "runs" / "main_job" / "t_comparison.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    job = run_cmd.JOBS["dubins"]
    for label, overrides in (("recipe", job.recipe), ("baseline", job.baseline)):
        gamma = float(next(o for o in overrides if o.startswith("rl.gamma=")).split("=")[1])
        run_dir = tmp_path / "runs" / "main_job" / label / "t" / "sac-none-seed0"
        recorded = yaml.safe_load((run_dir / "config.yaml").read_text())["rl"]
        assert recorded["gamma"] == gamma and recorded["frames"] == 40  # job discount, user budget
        frames = [int(r.split(",")[0]) for r in (run_dir / "evals.csv").read_text().split()[1:]]
        assert frames == [20, 40]
    # the embedded recipe is the study's best: shaped by the full minimum time to reach
    assert "rl.shaping=reach_full" in run_cmd.JOBS["dubins"].recipe
    assert "rl.shaping=none" in run_cmd.JOBS["dubins"].baseline


def test_steps_to_criterion_reads_the_first_meeting(tmp_path):
    from ndclf.commands.run import steps_to_criterion

    csv_path = tmp_path / "evals.csv"
    csv_path.write_text("frames,success_rate\n1000,0.5\n2000,0.8999999762\n3000,0.95\n4000,1.0\n")
    assert steps_to_criterion(csv_path, "success_rate", 0.9)[0] == 2000  # float32 18/20
    assert steps_to_criterion(csv_path, "success_rate", 0.99)[0] == 4000
    assert steps_to_criterion(csv_path, "success_rate", 1.01)[0] is None
