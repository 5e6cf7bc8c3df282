"""`ndclf control` on the shipped Dubins networks, and the rl settings that build W variants."""

import argparse
import json
import math
import shutil
from pathlib import Path

import pytest
import torch

from ndclf.commands import control as control_cmd
from ndclf.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[2]


def _args(**kw):
    parser = argparse.ArgumentParser()
    control_cmd.add_arguments(parser)
    argv = [str(ROOT / "configs" / "dubins.yaml")]
    for k, v in kw.items():
        if isinstance(v, list):
            for item in v:
                argv += [f"--{k}", item]
        else:
            argv += [f"--{k}", str(v)]
    return parser.parse_args(argv)


def test_control_command_writes_the_contract(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "res"
    args = _args(W=["sum"], controller=["greedy"], episodes=16, json=str(tmp_path / "c.json"))
    args.out_dir = str(out)
    assert control_cmd.main(args) == 0
    rows = json.loads((tmp_path / "c.json").read_text())
    assert rows == json.loads((out / "dubins" / "control.json").read_text())
    (row,) = rows
    for key in ("success_rate", "mean_time_to_goal", "final_distance", "decrease_fraction"):
        assert key in row
    assert 0.0 <= row["success_rate"] <= 1.0 and 0.0 <= row["decrease_fraction"] <= 1.0
    # the second rollout (time to goal, decrease) sees the same episodes as the RL evaluation
    assert row["extra_success_rate"] == row["success_rate"]
    # the greedy controller on the neural sum reaches the goal from about half the Dubins starts
    # (README: 0.50 over 200 episodes); these 16 seeded starts are no exception
    assert row["success_rate"] > 0
    assert 0 < row["mean_time_to_goal"] <= 3.0  # 300 steps of 0.01 s
    assert (out / "dubins" / "control.csv").read_text().startswith("system,variant,controller")
    # issue 38: each row computed now carries the provenance of the code and machine
    assert row["provenance"]["versions"]["torch"] and row["provenance"]["cpu"]["machine"]


def test_control_command_rejects_bad_input(tmp_path, capsys):
    args = _args(W=["nope"])
    assert control_cmd.main(args) == 2
    assert "nope" in capsys.readouterr().err
    args = _args(episodes=0)
    assert control_cmd.main(args) == 2


def test_rl_combine_setting():
    cfg = load_config(ROOT / "configs" / "dubins.yaml", ["rl.combine=max"])
    assert cfg.rl.combine == "max"
    with pytest.raises(ConfigError, match="combine"):
        load_config(ROOT / "configs" / "dubins.yaml", ["rl.combine=mean"])


def test_certified_and_reach_potentials(tmp_path):
    from ndclf.control import CertifiedW
    from ndclf.rl.potentials import ShapingSourceError, load_potential

    ck = tmp_path / "ck"
    shutil.copytree(ROOT / "checkpoints" / "dubins", ck)
    (ck / "check.json").unlink()
    over = [f"checkpoint_dir={ck}", f"output_dir={tmp_path / 'out'}"]
    cfg = load_config(ROOT / "configs" / "dubins.yaml", over + ["rl.shaping=dclf_certified"])
    with pytest.raises(ShapingSourceError, match="ndclf check"):
        load_potential(cfg)
    report = {"results": {"network": {"max": {"certified": {"level": 2.5}}}}}
    (ck / "check.json").write_text(json.dumps(report))
    cfg = load_config(ROOT / "configs" / "dubins.yaml",
                      over + ["rl.shaping=dclf_certified", "rl.combine=max"])
    W = load_potential(cfg)
    assert isinstance(W, CertifiedW) and W.level == 2.5 and W.W.combine == "max"
    x = torch.tensor([[0.0, 0.0, 0.0], [4.5, 4.5, 0.0]])
    assert float(W(x).max()) <= 2.5
    cfg = load_config(ROOT / "configs" / "dubins.yaml", over + ["rl.shaping=dclf", "rl.combine=max"])
    assert load_potential(cfg).combine == "max"
    cfg = load_config(ROOT / "configs" / "dubins.yaml", over + ["rl.shaping=reach"])
    with pytest.raises(ShapingSourceError,
                       match=r"missing: .*reach_x1_theta.pt.*\(run `ndclf solve CONFIG`\)"):
        load_potential(cfg)


def test_control_command_on_a_system_defined_in_a_file(tmp_path):
    # the Pendulum example: observation (cos θ, sin θ, ω) differs from the model state (θ, ω),
    # so the controller must read the env's "state" key; results go to results/<experiment>/
    from ndclf.cli import main
    config = Path(__file__).resolve().parents[2] / "examples" / "pendulum" / "pendulum.yaml"
    out = tmp_path / "res"
    assert main(["control", str(config), "--episodes", "4", "--W", "sum", "--controller",
                 "greedy", "--out-dir", str(out)]) == 0
    rows = json.loads((out / "pendulum" / "control.json").read_text())
    assert [(r["system"], r["variant"], r["controller"]) for r in rows] == [
        ("pendulum", "sum", "greedy")]
    assert rows[0]["episodes"] == 4 and math.isfinite(rows[0]["final_distance"])
    # an independent rollout of the greedy controller on the same env and starts
    from torchrl.envs.utils import step_mdp

    from ndclf.control import greedy_control
    from ndclf.neural import load_dclf
    from ndclf.rl.envs import make_env
    from ndclf.rl.train import EVAL_SEED_OFFSET
    from ndclf.systems import get_system
    from ndclf.systems.integration import control_to_action
    cfg = load_config(config)
    system, W = get_system(cfg.system), load_dclf(cfg.checkpoint_path)
    seed = cfg.rl.seed + EVAL_SEED_OFFSET
    env = make_env(cfg.system, 4, cfg.env_settings, seed=seed)
    env.set_seed(seed)
    td = env.reset()
    running, success = torch.ones(4, dtype=torch.bool), torch.zeros(4, dtype=torch.bool)
    for _ in range(cfg.env_settings.max_steps):
        u = greedy_control(W, system, td.get("state").double())
        td.set("action", control_to_action(u.float(), system.control_lo.float(),
                                           system.control_hi.float()).clamp(-1, 1))
        td = env.step(td)
        nxt = td.get("next")
        success |= running & nxt.get("terminated").reshape(-1) & nxt.get("success").reshape(-1)
        running &= ~nxt.get("done").reshape(-1)
        td = step_mdp(td)
    assert rows[0]["success_rate"] == float(success.float().mean())
    assert rows[0]["success_rate"] > 0  # the greedy controller swings some pendulums up
