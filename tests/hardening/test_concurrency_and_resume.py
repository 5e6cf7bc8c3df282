"""Concurrency, resume and records: nothing lost, nothing stale (issue 23). One test (or
parametrised row) per failure the issue lists: writes that cannot destroy, fingerprints,
validated records, one finiteness rule, own systems checked at load, the shaped Gymnasium env,
the study's flags. Each failed (accepted
silently, a traceback, or data lost) on the commit before the fix (df38084)."""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import torch
import yaml

from ndclf.config import ConfigError, load_config, to_dict
from ndclf.study import results as res
from ndclf.study.runner import plan_study

from hardening_helpers import ROOT, TINY_RL, tiny_config as _cfg, write_yaml as _write


# ---------------------------------------------------------------------------- one finiteness rule
INF_FIELDS = ["rl.env.cost_scale", "rl.env.success_bonus", "rl.sac.actor_lr", "rl.sac.alpha",
              "rl.sac.alpha_init", "rl.sac.target_entropy", "rl.ppo.entropy_coef", "solver.tol"]


@pytest.mark.parametrize("key, value", [(k, ".inf") for k in INF_FIELDS]
                         + [("rl.sac.target_entropy", "-.inf")])
def test_infinite_settings_are_refused_naming_the_field(tmp_path, key, value):
    leaf = key.rsplit(".", 1)[1]
    with pytest.raises(ConfigError, match=rf"{key.rsplit('.', 1)[0]}.*{leaf}.*finite"):
        load_config(_cfg(tmp_path), [f"{key}={value}"])


@pytest.mark.parametrize("metric, threshold, ok", [
    ("success_rate", 5.0, False), ("success_rate", -0.1, False), ("success_rate", 1.0, True),
    ("mean_return", 250.0, True), ("mean_return", float("inf"), False)])
def test_criterion_threshold_is_checked_against_the_metric_range(tmp_path, metric, threshold,
                                                                  ok):
    study = {"variants": [{"name": "a"}], "criterion": {"metric": metric,
                                                        "threshold": threshold}}
    path = _cfg(tmp_path, study=study)
    if ok:
        assert load_config(path).study.criterion.threshold == threshold
    else:
        with pytest.raises(ConfigError, match=r"criterion.threshold: threshold must be"):
            load_config(path)


@pytest.mark.parametrize("override, key, expected", [
    ("rl.frames=1e5", ("rl", "frames"), 100000),
    ("rl.frames=2.5E3", ("rl", "frames"), 2500),
    ("rl.sac.actor_lr=3e-4", ("rl", "sac", "actor_lr"), 3e-4),
    ("rl.env.max_steps=1e2", ("rl", "env", "max_steps"), 100),
    ("rl.env.dt=1e-2", ("rl", "env", "dt"), 0.01),
])
def test_exponent_numbers_are_read_as_numbers(tmp_path, override, key, expected):
    node = to_dict(load_config(_cfg(tmp_path), [override]))
    for k in key:
        node = node[k]
    assert node == expected and type(node) is type(expected)


def test_exponent_numbers_in_a_config_file_and_non_integral_ones_refused(tmp_path):
    path = _cfg(tmp_path)
    path.write_text(path.read_text().replace("frames: 40", "frames: 4e1"))
    assert load_config(path).rl.frames == 40
    with pytest.raises(ConfigError, match=r"rl\.frames: expected an integer, got 1.5"):
        load_config(path, ["rl.frames=1.5e0"])


# ---------------------------------------------------------------------------- own systems at load
MODEL = '''
import math
import torch
from ndclf.systems import ControlAffineSystem, SubsystemSpec, goal_definition

def make_system():
    def drift(x):
        return {drift}

    def control_matrix(x):
        return {G}

    model = ControlAffineSystem(
        state_dim=2, control_dim=1, drift=drift, control_matrix=control_matrix,
        control_lo=[-1.0], control_hi=[1.0], name="twin", state_names=["p", "q"],
        state_lo=[-2.0, -2.0], state_hi=[2.0, 2.0], goal={goal},
        decomposition=[SubsystemSpec("a", (0,), (0,)), SubsystemSpec("b", (1,), (0,))])
    return goal_definition(model)
'''
GOOD = {"drift": "-x", "G": "torch.ones(*x.shape, 1, dtype=x.dtype)", "goal": "[0.0, 0.0]"}


def _own(tmp_path, **changes) -> Path:
    (tmp_path / "twin.py").write_text(MODEL.format(**{**GOOD, **changes}))
    data = {"experiment": "twin", "system": "twin.py:make_system",
            "output_dir": str(tmp_path / "out"), "checkpoint_dir": str(tmp_path / "ck"),
            "rl": {**json.loads(json.dumps(TINY_RL)), "log_dir": str(tmp_path / "runs")}}
    return _write(tmp_path / "twin.yaml", data)


OWN_CASES = [
    ("drift of the wrong shape", {"drift": "x[..., :1]"},
     r"drift f\(x\) fails.*drift must return shape"),
    ("G of the wrong shape", {"G": "torch.ones(*x.shape[:-1], 1, 1, dtype=x.dtype)"},
     r"control_matrix G\(x\) fails.*must return shape"),
    ("NaN dynamics on part of the box", {"drift": "torch.where(x > 1.0, math.nan, -x)"},
     r"drift f\(x\) is not finite \(NaN or inf\) at state"),
    ("goal outside the box", {"goal": "[3.0, 0.0]"},
     r"goal \[3.0, 0.0\] lies outside the state box on state 0"),
    ("infinite goal", {"goal": "[math.inf, 0.0]"}, r"goal must be finite"),
    ("decomposition not self-contained", {"drift": "torch.stack([-x[..., 0] + x[..., 1], "
                                                   "-x[..., 1]], -1)"},
     r"decomposition is refused: .*not self-contained: dp/dt depends on state 'q'"),
]


@pytest.mark.parametrize("label, changes, match", OWN_CASES, ids=[c[0] for c in OWN_CASES])
def test_own_system_is_checked_when_the_config_loads(tmp_path, label, changes, match):
    with pytest.raises(ConfigError, match=match):
        load_config(_own(tmp_path, **changes))


def test_own_system_start_box_and_cost_weights_from_yaml(tmp_path):
    from ndclf.rl.envs import make_env
    path = _own(tmp_path)
    cfg = load_config(path, ["rl.env.start_lo=[-1.0, -0.5]", "rl.env.start_hi=[1.0, 0.5]",
                             "rl.env.cost_weights=[1.0, 0.25]"])
    env = make_env(cfg.system, 8, cfg.rl.env, seed=0)
    x = env.reset()["state"]
    assert bool((x[:, 1].abs() <= 0.5).all()) and bool((x[:, 0].abs() <= 1.0).all())


# ---------------------------------------------------------------------------- make_shaped_env
def _shaped(**kw):
    from ndclf.rl.gym_shaping import make_shaped_env
    return make_shaped_env("Pendulum-v1", W=lambda x: (x ** 2).sum(-1),
                           state_fn=lambda o: o[..., :2], **kw)


@pytest.mark.parametrize("library", ["torchrl", "gymnasium"])
@pytest.mark.parametrize("kw, match", [
    ({"beta": math.nan}, r"beta must be a finite number, got nan"),
    ({"beta": math.inf}, r"beta must be a finite number, got inf"),
    ({"beta": "10"}, r"beta must be a finite number, got '10' \(str\)"),
    ({"beta": -1.0}, r"beta must be in \[0.0, inf\)"),
    ({"gamma": math.nan}, r"gamma must be a finite number, got nan"),
    ({"gamma": math.inf}, r"gamma must be a finite number, got inf"),
    ({"gamma": 1.5}, r"gamma must be in \[0.0, 1.0\]"),
    ({"mode": "ratio"}, r"mode must be one of 'difference', 'potential'"),
    ({"clip": math.inf}, r"clip must be a finite number"),
])
def test_make_shaped_env_checks_its_arguments(library, kw, match):
    with pytest.raises(ValueError, match=match):
        _shaped(library=library, **kw)


def test_shaped_gymnasium_env_passes_gymnasiums_env_checker():
    from gymnasium.utils.env_checker import check_env
    env = _shaped(library="gymnasium", beta=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
        again = env.spec.make()  # the wrapper stack is recorded and can be rebuilt
    assert type(again).__name__ == "ShapedGymEnv" and again.beta == 1.0


# ---------------------------------------------------------------------------- ndclf control / scale
def _control_args(cfg, **kw):
    base = dict(config=str(cfg), overrides=[], controller=["greedy"], variants=["sum"],
                episodes=2, seed=None, slack_weight=1e6, gamma=None, solve_reach=False,
                json=None, out_dir=str(cfg.parent / "results"))
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.mark.parametrize("kw, match", [
    ({"gamma": math.nan}, r"--gamma must be a finite decay rate >= 0"),
    ({"gamma": -5.0}, r"--gamma must be a finite decay rate >= 0"),
    ({"seed": -1}, r"--seed must be an integer in \[0, 2\*\*62\)"),
    ({"seed": 2 ** 62}, r"--seed must be an integer in \[0, 2\*\*62\)"),
    ({"json": "FILE/x.json"}, r"--json .*is not a folder"),
    ({"json": "."}, r"--json .* is a folder"),
])
def test_control_refuses_bad_arguments_before_any_work(tmp_path, capsys, kw, match):
    from ndclf.commands import control
    shutil.copytree(ROOT / "checkpoints" / "dubins", tmp_path / "ck")
    (tmp_path / "FILE").write_text("a file, not a folder")
    if kw.get("json") == "FILE/x.json":
        kw = {"json": str(tmp_path / "FILE" / "x.json")}
    assert control.main(_control_args(_cfg(tmp_path), **kw)) == 2
    assert __import__("re").search(match, capsys.readouterr().err)
    assert not (tmp_path / "results").exists()


def test_control_refuses_networks_of_another_system(tmp_path, capsys):
    from ndclf.commands import control
    shutil.copytree(ROOT / "checkpoints" / "drone", tmp_path / "ck")
    assert control.main(_control_args(_cfg(tmp_path))) == 2
    assert "made for system 'drone', but the config's system is 'dubins'" in \
        capsys.readouterr().err
    assert not (tmp_path / "results").exists()


def test_control_merges_rows_and_never_drops_one_it_did_not_recompute(tmp_path):
    from ndclf.commands.control import write_results
    shipped = json.loads((ROOT / "results" / "dubins" / "control.json").read_text())
    folder = tmp_path / "dubins"
    folder.mkdir()
    (folder / "control.json").write_text(json.dumps(shipped))
    redo = {**shipped[1], "success_rate": 0.123, "experiment": "dubins", "seed": 0,
            "overrides": []}  # (sum, greedy) recomputed with the same settings
    other = {**shipped[1], "experiment": "dubins", "seed": 7, "overrides": []}
    write_results([redo, other], folder, None)
    rows = json.loads((folder / "control.json").read_text())
    assert len(rows) == len(shipped) + 1 and rows[1]["success_rate"] == 0.123
    assert rows[0] == shipped[0] and rows[-1]["seed"] == 7
    assert (folder / "control.csv").read_text().count("\n") == len(rows) + 1


@pytest.mark.parametrize("seed", [-1, 2 ** 62, 2 ** 64])
def test_scale_seed_out_of_range_names_the_flag(tmp_path, capsys, seed):
    from ndclf.commands import scale
    args = argparse.Namespace(config=str(_cfg(tmp_path)), overrides=["rl.shaping=dclf"],
                              episodes=2, seed=seed, json=None)
    assert scale.main(args) == 2
    assert "--seed must be an integer in [0, 2**62)" in capsys.readouterr().err


# ---------------------------------------------------------------------------- checkpoint ownership
def test_fit_refuses_a_checkpoint_folder_of_another_experiment_or_system(tmp_path):
    from ndclf.commands.fit import check_owner, fit_config
    ck = tmp_path / "ck"
    shutil.copytree(ROOT / "checkpoints" / "dubins", ck)  # made by experiment dubins
    before = (ck / "x1_theta.pt").read_bytes()
    cfg = load_config(_cfg(tmp_path))  # experiment "t", same folder
    with pytest.raises(ConfigError, match=r"made by experiment 'dubins' of system 'dubins'.*"
                                          r"--overwrite"):
        fit_config(cfg, progress=False)
    check_owner(cfg, overwrite=True)  # --overwrite lets it through
    own = load_config(_own(tmp_path), ["checkpoint_dir=" + str(ck)])  # an own "twin"
    meta = json.loads((ck / "dclf.json").read_text())
    meta["experiment"] = "twin"
    (ck / "dclf.json").write_text(json.dumps(meta))  # same experiment, built-in system
    with pytest.raises(ConfigError, match=r"of system 'dubins'.*system 'twin.py:make_system'"):
        check_owner(own)
    assert (ck / "x1_theta.pt").read_bytes() == before


# ---------------------------------------------------------------------------- run folders
def test_a_run_folder_is_cleared_only_by_the_lock_holder(tmp_path):
    from ndclf.rl.run import prepare
    from ndclf.rl.run_folder import lock_path
    cfg = load_config(_cfg(tmp_path))
    run = tmp_path / "runs" / "t" / "sac-none-seed0"
    run.mkdir(parents=True)
    (run / "result.json").write_text("{}")  # another process's live run, no checkpoint yet
    (run / "events.out.tfevents.1").write_text("13 of 25 evaluations")
    lock_path(run).write_text(f"{os.getppid()} host\n")  # ... holding the lock
    with pytest.raises(ConfigError, match="is in use by process"):
        prepare(cfg, overwrite=True).record()  # what a study's worker does before training
    assert (run / "events.out.tfevents.1").read_text() == "13 of 25 evaluations"


def _own_trained_folder(tmp_path):
    from ndclf.rl.run import record_config as record
    from ndclf.rl.run import run_dir_for
    path = _own(tmp_path)
    cfg = load_config(path)
    run = run_dir_for(cfg)
    record(cfg, run)
    (run / "checkpoint.pt").write_bytes(b"a checkpoint")
    return path, run


def test_config_yaml_holds_the_resolved_env_and_the_fingerprint(tmp_path):
    _, run = _own_trained_folder(tmp_path)
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["rl"]["env"] == {"max_steps": 10}  # as typed ...
    fp = saved["fingerprint"]
    assert fp["env"]["max_steps"] == 10 and fp["env"]["dt"] == 0.01  # ... and resolved
    assert fp["system"]["file"] == "twin.py" and len(fp["system"]["source"]) == 64
    assert load_config(run / "config.yaml").rl.env == {"max_steps": 10}  # still a config


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace('name="twin"', 'name="twin" ') + "\nGAIN = 3\n",
     r"fingerprint system\.source: model file source changed"),
    (lambda t: t.replace("-x", "-2 * x", 1), r"fingerprint system\.source"),
])
def test_resume_refuses_a_changed_system_naming_what_changed(tmp_path, edit, match):
    from ndclf.rl.run import prepare as preflight_checks
    path, run = _own_trained_folder(tmp_path)
    model = tmp_path / "twin.py"
    model.write_text(edit(model.read_text()))
    with pytest.raises(ConfigError, match=match):
        preflight_checks(load_config(path), resume=True)


def test_resume_refuses_changed_env_settings(tmp_path):
    from ndclf.rl.run import prepare as preflight_checks
    path, run = _own_trained_folder(tmp_path)
    with pytest.raises(ConfigError, match=r"fingerprint env\.dt: 0\.01 -> 0\.02"):
        preflight_checks(load_config(path, ["rl.env.dt=0.02"]), resume=True)
    preflight_checks(load_config(path), resume=True)  # unchanged: resumable


def test_a_setting_added_to_the_code_since_does_not_block_a_resume():
    from ndclf.rl.run_folder import config_changes
    saved = {"solver": {"tol": 1e-3}, "rl": {"gamma": 0.9, "env": {}}}
    now = {"solver": {"tol": 1e-3, "boundary": "linear"}, "rl": {"gamma": 0.9, "env": {}}}
    assert config_changes(saved, now) == []  # a new solver setting, at its default
    typed = {"solver": {"tol": 1e-3}, "rl": {"gamma": 0.9, "env": {"max_steps": 10}}}
    assert config_changes(saved, typed) == ["rl.env: {} -> '<absent>'",
                                            "rl.env.max_steps: '<absent>' -> 10"]


def test_a_study_resumes_across_a_change_its_W_does_not_depend_on(tmp_path):
    from ndclf.rl.run import record_config as record
    from ndclf.rl.run_folder import RunFolderError, check_run_folder, run_config
    from ndclf.rl.run import run_dir_for
    shutil.copytree(ROOT / "checkpoints" / "dubins", tmp_path / "ck")
    cfg = load_config(_cfg(tmp_path), ["rl.shaping=dclf"])  # W: the fitted networks
    run = run_dir_for(cfg)
    record(cfg, run)
    (run / "checkpoint.pt").write_bytes(b"a checkpoint")
    later = load_config(_cfg(tmp_path), ["rl.shaping=dclf", "solver.tol=0.01"])
    now = run_config(later, to_dict)
    with pytest.raises(RunFolderError, match=r"solver\.tol"):  # ndclf train --resume: all
        check_run_folder(run, now, resume=True, overwrite=False)
    check_run_folder(run, now, resume=True, overwrite=False, view=res.comparable)  # a study


def test_a_legacy_run_folder_without_fingerprint_still_resumes(tmp_path):
    from ndclf.rl.run import prepare as preflight_checks
    path, run = _own_trained_folder(tmp_path)
    saved = yaml.safe_load((run / "config.yaml").read_text())
    del saved["fingerprint"]
    (run / "config.yaml").write_text(yaml.safe_dump(saved))
    preflight_checks(load_config(path), resume=True)


# ---------------------------------------------------------------------------- study records
VARIANTS = ("none", "dclf")


def _study(tmp_path, **study) -> Path:
    ck = tmp_path / "ck"
    if not ck.exists():
        shutil.copytree(ROOT / "checkpoints" / "dubins", ck)
    data = {"experiment": "tiny", "system": "dubins", "checkpoint_dir": str(ck),
            "output_dir": str(tmp_path / "out"),
            "rl": {"algo": "sac", "shaping": "none", "frames": 100,
                   "sac": {"init_random_frames": 50}, "log_dir": str(tmp_path / "runs")},
            "study": {"seeds": 2, "bootstrap_reps": 20,
                      "results_dir": str(tmp_path / "res" / "dubins"),
                      "criterion": {"metric": "success_rate", "threshold": 0.5},
                      "variants": [{"name": "none", "overrides": {"rl.shaping": "none"}},
                                   {"name": "dclf", "overrides": {"rl.shaping": "dclf"},
                                    "baseline": "none"}], **study}}
    return _write(tmp_path / "tiny.yaml", data)


def _record(spec, success=1.0, fingerprint=True) -> dict:
    from ndclf.rl.fingerprint import run_fingerprint
    cfg = load_config(spec.config_path, list(spec.overrides))
    evals = [{"frames": f, "sim_seconds": f * 0.01, "episodes": f // 20, "wall_time": 1.0,
              "mean_return": -1.0, "success_rate": success, "failure_rate": 0.0,
              "timeout_rate": 0.0, "final_distance": 0.5, "episode_length": 20.0}
             for f in (50, 100)]
    rec = {"variant": spec.variant, "seed": spec.seed, "system": "dubins",
           "config": to_dict(cfg), "resumed": False,
           "result": {"finished": True, "frames": 100, "total_frames": 100, "dt": 0.01,
                      "wall_time": 2.0, "episodes": 5, "final_eval": evals[-1],
                      "evals": evals}}
    if fingerprint:
        rec["fingerprint"] = run_fingerprint(cfg)
    return rec


def _recorded(tmp_path, **kw):
    cfg = _study(tmp_path)
    results = tmp_path / "res" / "dubins"
    for spec in plan_study(str(cfg)).pending:
        res.write_run(results, _record(spec, **kw))
    return cfg, results


def _set(key, value):
    def damage(path: Path):
        rec = json.loads(path.read_text())
        node = rec
        keys = key.split(".")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        if value is KeyError:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
        path.write_text(json.dumps(rec))  # NaN written as NaN, as a careless tool would
    return damage


def _text(text):
    return lambda path: path.write_text(text)


BAD_RECORDS = [
    ("truncated JSON", lambda p: p.write_text(p.read_text()[:200]), r"not valid JSON"),
    ("garbage", _text("\x00\x01garbage"), r"not valid JSON"),
    ("a list, not an object", _text("[1, 2]"), r"not a JSON object \(got list\)"),
    ("missing keys", _text('{"variant": "dclf", "seed": 1}'),
     r"missing key\(s\) system, config, result"),
    ("NaN success rate", _set("result.evals.1.success_rate", math.nan),
     r"result\.evals\[1\]\.success_rate must be a finite number in \[0.0, 1.0\], got nan"),
    ("empty evals", _set("result.evals", []), r"result\.evals is missing or empty"),
    ("seed 7 inside seed1.json", _set("seed", 7), r"seed is 7, but the file is seed1\.json"),
    ("config.rl.seed differs", _set("config.rl.seed", 3), r"config\.rl\.seed is 3"),
    ("not finished", _set("result.finished", False), r"result\.finished is not true"),
    ("missing rl.gamma", _set("config.rl.gamma", KeyError),
     r"config\.rl\.gamma must be a finite number, got None"),
    ("CSV missing", lambda p: p.with_suffix(".csv").unlink(), r"the CSV beside it is missing"),
    ("CSV differs", lambda p: p.with_suffix(".csv").write_text(
        p.with_suffix(".csv").read_text().replace(",-1.0,1.0,", ",-1.0,0.5,", 1)),
     r"the CSV's success_rate at evaluation 0 is 0\.5, the JSON's 1\.0"),
]


@pytest.mark.parametrize("label, damage, match", BAD_RECORDS, ids=[c[0] for c in BAD_RECORDS])
def test_bad_record_is_refused_by_path_and_reason_and_rebuild_reruns_exactly_it(
        tmp_path, label, damage, match):
    cfg, results = _recorded(tmp_path)
    bad = res.run_paths(results, "dclf", 1)[1]
    damage(bad)
    with pytest.raises(ConfigError, match=rf"1 record\(s\) cannot be used:\n  {bad}: bad "
                                          rf"record: {match}(.|\n)*--rebuild"):
        plan_study(str(cfg))
    plan = plan_study(str(cfg), rebuild=True)
    assert [(s.variant, s.seed, s.rebuild) for s in plan.pending] == [("dclf", 1, True)]
    assert len(plan.finished) == 3 and list(plan.rebuilt) == [("dclf", 1)]


def test_report_names_a_bad_record_it_leaves_out(tmp_path, capsys):
    from ndclf.study.runner import summarize
    cfg, results = _recorded(tmp_path)
    _text("{")(res.run_paths(results, "dclf", 1)[1])
    plan = plan_study(str(cfg), variant_names=["none"], preflight_runs=False)
    rows = summarize(plan, plots=False)
    assert [r["seeds"] for r in rows] == [2, 1]
    assert f"left out of the report: {res.run_paths(results, 'dclf', 1)[1]}: not valid JSON" \
        in capsys.readouterr().err


def test_record_with_changed_W_is_stale_naming_the_file(tmp_path):
    cfg, results = _recorded(tmp_path)
    assert plan_study(str(cfg)).pending == []
    net = tmp_path / "ck" / "x1_theta.pt"
    state = torch.load(net, weights_only=True)
    torch.save({k: 3 * v for k, v in state.items()}, net)  # W scaled x3
    with pytest.raises(ConfigError, match=r"dclf/seed0\.json: stale: its fingerprint differs "
                                          r"\(W checkpoint_dir/x1_theta\.pt: content changed\)"):
        plan_study(str(cfg))
    plan = plan_study(str(cfg), rebuild=True)
    assert sorted((s.variant, s.seed) for s in plan.pending) == [("dclf", 0), ("dclf", 1)]
    assert len(plan.finished) == 2  # the unshaped runs do not read W


def test_legacy_records_without_fingerprint_are_accepted_and_counted(tmp_path):
    cfg, _ = _recorded(tmp_path, fingerprint=False)
    plan = plan_study(str(cfg))
    assert not plan.pending and plan.legacy == 4


def test_committed_records_stay_valid():
    import re
    paths = sorted((ROOT / "results").glob("*/runs/*/seed*.json"))
    assert paths
    for p in paths:
        seed = int(re.match(r"seed(\d+)$", p.stem).group(1))
        assert res.load_run(p.parents[2], p.parent.name, seed) [1] is None, p


# ---------------------------------------------------------------------------- the study command
def _study_main(*argv) -> int:
    from ndclf.cli import main
    return main(["study", *map(str, argv), "--no-plots", "--no-progress"])


def test_report_only_without_records_refuses_and_leaves_the_readme(tmp_path, capsys):
    cfg = _study(tmp_path)
    readme = tmp_path / "README.md"
    table = "<!-- study-table: dubins -->\n" + "| row |\n" * 38 + "<!-- /study-table: dubins -->\n"
    readme.write_text("# x\n" + table)
    before = readme.read_text()
    assert _study_main(cfg, "--report-only", "--readme", readme) == 2
    assert "no records for dubins in" in capsys.readouterr().err
    assert readme.read_text() == before and not (tmp_path / "res").exists()


def test_results_flag_writes_nothing_outside_its_folder(tmp_path):
    cfg, results = _recorded(tmp_path)
    other = tmp_path / "elsewhere" / "mine"
    shutil.copytree(results, other)
    outside = other.parent / "summary.json"
    outside.write_text("[\"someone else's summary\"]")
    assert _study_main(cfg, "--report-only", "--results", other) == 0
    assert outside.read_text() == "[\"someone else's summary\"]"
    assert json.loads((other / "summary.json").read_text())[0]["variant"] == "none"


def test_variants_pick_report_rows_and_are_deduplicated(tmp_path, capsys):
    cfg, results = _recorded(tmp_path)
    plan = plan_study(str(cfg), variant_names=["dclf", "dclf"])
    assert [v.name for v in plan.variants] == ["dclf"]
    readme = tmp_path / "R.md"
    readme.write_text("<!-- study-table: dubins -->\n<!-- /study-table: dubins -->\n")
    capsys.readouterr()
    assert _study_main(cfg, "--report-only", "--variants", "dclf", "dclf",
                       "--readme", readme) == 0
    out = capsys.readouterr().out
    assert "| dubins | SAC | dclf |" in out and "| dubins | SAC | none |" not in out
    assert "| dclf |" in readme.read_text() and "| none |" not in readme.read_text()
    assert len(json.loads((results / "summary.json").read_text())) == 2  # files keep both


@pytest.mark.parametrize("where", ["--set", "study.overrides"])
def test_study_refuses_rl_seed_overrides(tmp_path, capsys, where):
    if where == "--set":
        assert _study_main(_study(tmp_path), "--set", "rl.seed=3") == 2
        assert "rl.seed is set by the study" in capsys.readouterr().err
    else:
        with pytest.raises(ConfigError, match=r"study: overrides\[0\]: key 'rl\.seed'"):
            plan_study(str(_study(tmp_path, overrides=["rl.seed=3"])))


def test_the_refusals_advice_names_flags_that_exist(tmp_path, capsys):
    cfg, results = _recorded(tmp_path)
    _text("{")(res.run_paths(results, "none", 0)[1])
    assert _study_main(cfg) == 2
    err = capsys.readouterr().err
    assert "--rebuild" in err and "study.log_dir" in err and "--overwrite" not in err
    assert _study_main(cfg, "--rebuild", "--report-only") == 2  # the two exclude each other


RACE = {"algo": "sac", "shaping": "none", "frames": 400, "num_envs": 4, "eval_every": 80,
        "eval_episodes": 2, "checkpoint_every": 0, "env": {"max_steps": 40},
        "sac": {"hidden": [16], "batch_size": 16, "buffer_size": 500, "frames_per_batch": 40,
                "init_random_frames": 40}}
#: runs ``ndclf study`` with two hooks, set at import so that the spawned workers have them too:
#: the first study's run, right after its first evaluation (its result.json written), waits
#: until the second study's worker has started on the same run, and 8 s more; the second's
#: worker says when it starts. So the second always meets the first's run half-way.
RACE_WRAPPER = """
import os, sys, time
from pathlib import Path
import ndclf.rl.train as train_module
import ndclf.study.runner as runner
ROLE, MARK = os.environ["RACE_ROLE"], Path(os.environ["RACE_MARK"])
if ROLE == "first":
    _evaluate = train_module._evaluate
    def _slow(cfg, run, *args, **kwargs):
        out = _evaluate(cfg, run, *args, **kwargs)
        if run.frames == 80:
            deadline = time.monotonic() + 240
            while not MARK.exists() and time.monotonic() < deadline:
                time.sleep(0.2)
            time.sleep(8)
        return out
    train_module._evaluate = _slow
else:
    _run_one = runner.run_one
    def _marked(spec):
        MARK.write_text("started")
        return _run_one(spec)
    runner.run_one = _marked
if __name__ == "__main__":
    from ndclf.cli import main
    sys.exit(main(sys.argv[1:]))
"""


def _eval_events(run: Path) -> int:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    acc = EventAccumulator(str(run))
    acc.Reload()
    return len(acc.Scalars("eval/success_rate")) if "eval/success_rate" in \
        acc.Tags()["scalars"] else 0


def test_two_studies_on_one_folder_lose_nothing_and_report_no_failure(tmp_path):
    data = {"experiment": "race", "system": "dubins", "output_dir": str(tmp_path / "out"),
            "rl": {**RACE, "log_dir": str(tmp_path / "runs")},
            "study": {"seeds": 1, "bootstrap_reps": 20, "workers": 1,
                      "results_dir": str(tmp_path / "res" / "dubins"),
                      "criterion": {"metric": "success_rate", "threshold": 0.0},
                      "variants": [{"name": "none"}]}}
    cfg = _write(tmp_path / "race.yaml", data)
    (tmp_path / "race_study.py").write_text(RACE_WRAPPER)
    cmd = [sys.executable, str(tmp_path / "race_study.py"), "study", str(cfg), "--no-plots",
           "--no-progress"]
    mark = tmp_path / "second_started"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "RACE_MARK": str(mark)}
    first = subprocess.Popen(cmd, cwd=tmp_path, env={**env, "RACE_ROLE": "first"},
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = tmp_path / "runs" / "study" / "none" / "race" / "sac-none-seed0"
    deadline = time.monotonic() + 300
    while not (run / "result.json").is_file() and first.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.2)
    second = subprocess.Popen(cmd, cwd=tmp_path, env={**env, "RACE_ROLE": "second"},
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    outs = [p.communicate(timeout=600)[0] for p in (first, second)]
    assert mark.exists(), outs  # the second did meet the first's run
    assert [first.returncode, second.returncode] == [0, 0], outs
    assert not any("FAILED" in o for o in outs), outs
    assert "waiting: run folder" in outs[1]  # it waited for the lock instead of clearing
    evals = [e["frames"] for e in json.loads((run / "result.json").read_text())["evals"]]
    assert evals == [80, 160, 240, 320, 400]
    assert _eval_events(run) == 5  # TensorBoard kept every evaluation
    rec = res.read_run(tmp_path / "res" / "dubins", "none", 0)
    assert [e["frames"] for e in rec["result"]["evals"]] == evals
