"""Issue 11, point 4: bad inputs a new user tries end in a clear error naming the field or file,
before anything is written. One row per case; every row failed (accepted, or a raw traceback) on
the commit before the fix (9d9df38)."""

import argparse
import json
import os
import shutil
import warnings
from pathlib import Path

import pytest
import torch
import yaml

from ndclf.commands import train as train_cmd
from ndclf.config import ConfigError, load_config
from ndclf.grid_solver import Grid, solve_clvf
from ndclf.systems import ControlAffineSystem

from hardening_helpers import ROOT, tiny_config as _cfg


def _args(path, *overrides, resume=False, overwrite=False):
    return argparse.Namespace(config=str(path), overrides=list(overrides), resume=resume,
                              overwrite=overwrite, no_progress=True)


# ---------------------------------------------------------------------------- solver inputs
def _line(drift):
    return ControlAffineSystem(1, 1, drift=drift,
                               control_matrix=lambda x: torch.ones(*x.shape[:-1], 1, 1,
                                                                   dtype=x.dtype),
                               control_lo=[-1.0], control_hi=[1.0], name="line")


SOLVER_CASES = [
    ("drift inf", lambda x: torch.full_like(x, float("inf")), None,
     r"non-finite values \(inf\) on the grid.*state \(-2\)"),
    ("drift nan on part of the box", lambda x: torch.where(
        x > 1.0, torch.full_like(x, float("nan")), torch.zeros_like(x)), None,
     r"non-finite values \(nan\) on the grid.*state \(1.1\)"),
    ("drift all nan", lambda x: torch.full_like(x, float("nan")), None,
     r"non-finite values \(nan\)"),
    ("negative target", lambda x: torch.zeros_like(x), lambda x: x[:, 0].abs() - 1.0,
     r"target must be >= 0 .*minimum is -1 at state \(0\)"),
]


@pytest.mark.parametrize("label, drift, target, match", SOLVER_CASES,
                         ids=[c[0] for c in SOLVER_CASES])
def test_solver_rejects(label, drift, target, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match=match):
            solve_clvf(_line(drift), Grid(lo=[-2.0], hi=[2.0], shape=[41]), gamma=1.0,
                       target=target, scheme="first", progress=False, max_iterations=500)


# ---------------------------------------------------------------------------- config gaps
CONFIG_CASES = [
    ("rl null", {"rl": None}, [], r"rl.* is empty \(null\)"),
    ("subsystem lo >= hi", {"subsystems": [{"name": "x1_theta", "shape": [11, 12],
                                            "lo": [1.0, -3.0], "hi": [1.0, 3.0]}]}, [],
     r"subsystems\[0\]\.lo: lo must be < hi .*axis 0"),
    ("full_grid shape < 3", {"full_grid": {"name": "full", "shape": [2, 11, 12]}}, [],
     r"full_grid\.shape: every entry must be >= 3"),
    ("empty override key", {}, ["rl..gamma=0.95"], r"empty key in 'rl\.\.gamma'"),
    ("device gpu0", {}, ["rl.device=gpu0"], r"rl\.device: 'gpu0' is not a torch device"),
    ("experiment outside log_dir", {"experiment": "../../x"}, [],
     r"cfg\.experiment: '\.\./\.\./x' must be a plain folder name"),
    ("env field named", {}, ["rl.env.dt=5"], r"rl\.env\.dt: dt must be in"),
    ("solver field named", {}, ["solver.gamma=-1"], r"cfg\.solver\.gamma: gamma must be in"),
]
if not torch.cuda.is_available():
    CONFIG_CASES.append(("cuda on a CPU build", {}, ["rl.device=cuda"],
                         r"rl\.device: 'cuda' but this torch build has no usable CUDA"))


@pytest.mark.parametrize("label, changes, overrides, match", CONFIG_CASES,
                         ids=[c[0] for c in CONFIG_CASES])
def test_config_rejects(tmp_path, label, changes, overrides, match):
    path = _cfg(tmp_path, **changes)
    with pytest.raises(ConfigError, match=match):
        load_config(path, overrides)
    with pytest.raises(ConfigError, match=match):  # and `ndclf train` stops before writing
        train_cmd.main(_args(path, *overrides))
    assert not (tmp_path / "runs").exists()


# ---------------------------------------------------------------------------- W files (preflight)
def _ship_dubins(tmp_path) -> Path:
    ck = tmp_path / "ck"
    shutil.copytree(ROOT / "checkpoints" / "dubins", ck)
    return ck


def _truncate(ck):
    data = (ck / "x1_theta.pt").read_bytes()
    (ck / "x1_theta.pt").write_bytes(data[:len(data) // 2])


def _random(ck):
    (ck / "x1_theta.pt").write_bytes(os.urandom(2048))


def _missing_file(ck):
    (ck / "x2_theta.pt").unlink()


def _bad_json(ck):
    (ck / "dclf.json").write_text("{not json")


def _drone(ck):
    shutil.rmtree(ck)
    shutil.copytree(ROOT / "checkpoints" / "drone", ck)


W_CASES = [("truncated .pt", _truncate, r"cannot load W from .*ck"),
           ("random .pt", _random, r"cannot load W from .*ck"),
           ("dclf.json names a missing file", _missing_file, r"cannot load W from .*ck"),
           ("invalid JSON", _bad_json, r"not a valid checkpoint|cannot load W"),
           ("drone W with the Dubins config", _drone,
            r"W was made for system 'drone', but the config's system is 'dubins'")]


@pytest.mark.parametrize("label, damage, match", W_CASES, ids=[c[0] for c in W_CASES])
def test_bad_W_fails_before_the_run_folder(tmp_path, label, damage, match):
    damage(_ship_dubins(tmp_path))
    path = _cfg(tmp_path)
    with pytest.raises(ConfigError, match=match) as info:
        train_cmd.main(_args(path, "rl.shaping=dclf"))
    assert "weights_only" not in str(info.value)
    assert not (tmp_path / "runs").exists()


# ---------------------------------------------------------------------------- run folder
def _trained(tmp_path):
    path = _cfg(tmp_path)
    assert train_cmd.main(_args(path)) == 0
    run = tmp_path / "runs" / "t" / "sac-none-seed0"
    return path, run


def test_resume_refuses_a_changed_config_and_leaves_the_record(tmp_path):
    path, run = _trained(tmp_path)
    before = (run / "config.yaml").read_text()
    with pytest.raises(ConfigError, match=r"rl\.gamma: 0\.99 -> 0\.9"):
        train_cmd.main(_args(path, "rl.gamma=0.9", resume=True))
    with pytest.raises(ConfigError, match=r"rl\.frames: 40 -> 20 \(a resume may only raise"):
        train_cmd.main(_args(path, "rl.frames=20", resume=True))
    assert (run / "config.yaml").read_text() == before
    assert train_cmd.main(_args(path, "rl.frames=60", resume=True)) == 0  # a larger budget
    assert yaml.safe_load((run / "config.yaml").read_text())["rl"]["frames"] == 60


def test_resume_rules_allow_a_larger_budget_and_any_study_section_only():
    from ndclf.rl.run_folder import config_changes
    saved = {"rl": {"frames": 40, "gamma": 0.9, "progress": True},
             "study": {"seeds": 5, "overrides": ["rl.frames=40"]}}
    same_run = {"rl": {"frames": 80, "gamma": 0.9, "progress": False},
                "study": {"seeds": 3, "overrides": []}}
    assert config_changes(saved, same_run) == []
    other = {"rl": {"frames": 20, "gamma": 0.99, "progress": True}, "study": saved["study"]}
    assert config_changes(saved, other) == ["rl.frames: 40 -> 20 (a resume may only raise it)",
                                            "rl.gamma: 0.9 -> 0.99"]


def test_second_train_refuses_a_finished_run_unless_overwrite(tmp_path):
    path, run = _trained(tmp_path)
    stamp = (run / "checkpoint.pt").stat().st_mtime_ns
    with pytest.raises(ConfigError, match="already holds a run.*--resume.*--overwrite"):
        train_cmd.main(_args(path))
    assert (run / "checkpoint.pt").stat().st_mtime_ns == stamp
    assert train_cmd.main(_args(path, overwrite=True)) == 0


def test_a_locked_run_folder_is_refused(tmp_path):
    from ndclf.rl.run_folder import lock_path, run_lock
    path = _cfg(tmp_path)
    run = tmp_path / "runs" / "t" / "sac-none-seed0"
    lock_path(run).parent.mkdir(parents=True)
    lock_path(run).write_text(f"{os.getppid()} host\n")  # a live process holds it
    with pytest.raises(ConfigError, match=r"is in use by process"):
        train_cmd.main(_args(path))
    assert not run.exists()
    lock_path(run).write_text("999999999 host\n")  # stale: its owner is gone
    with run_lock(run):
        assert lock_path(run).read_text().split()[0] == str(os.getpid())
    assert not lock_path(run).exists()


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="the zombie check reads /proc")
def test_a_lock_held_by_a_zombie_is_stale(tmp_path):
    import subprocess
    import sys
    import time

    from ndclf.rl.run_folder import _alive, lock_path, run_lock
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        deadline = time.monotonic() + 30
        while (Path(f"/proc/{child.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
               and time.monotonic() < deadline):
            time.sleep(0.05)  # exited but not reaped (no wait() yet): a zombie
        assert _alive(os.getpid()) and not _alive(child.pid)
        run = tmp_path / "runs" / "z"
        lock_path(run).parent.mkdir(parents=True)
        lock_path(run).write_text(f"{child.pid} host\n")
        with run_lock(run):  # taken over, not refused
            assert lock_path(run).read_text().split()[0] == str(os.getpid())
    finally:
        child.wait()
