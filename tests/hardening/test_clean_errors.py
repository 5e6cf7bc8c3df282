"""Bad input ends in a clean error naming the field, flag, file or state, never a traceback
(issue 39): an own model NaN only near the grid's edge, a benchmark's --json that cannot be
written, the diagnosis script's missing rows and --frames 0."""

import argparse
import importlib.util
import json

import pytest

from ndclf.config import ConfigError

from hardening_helpers import ROOT, tiny_rl, write_yaml

#: an own 2-state model whose drift is NaN only where x0 > 1.999: the config's sampled check of
#: the state box misses it, the grid (whose last node is x0 = 2) does not
EDGE_MODEL = '''
import math
import torch
from ndclf.systems import ControlAffineSystem, SubsystemSpec, goal_definition

def make_system():
    model = ControlAffineSystem(
        state_dim=2, control_dim=1, drift=lambda x: torch.where(x > 1.999, math.nan, -x),
        control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
        control_lo=[-1.0], control_hi=[1.0], name="edge", state_names=["p", "q"],
        state_lo=[-2.0, -2.0], state_hi=[2.0, 2.0], goal=[0.0, 0.0],
        decomposition=[SubsystemSpec("a", (0,), (0,)), SubsystemSpec("b", (1,), (0,))])
    return goal_definition(model)
'''


def test_solve_names_the_grid_and_state_of_a_model_nan_near_its_edge(tmp_path, capsys):
    from ndclf.cli import main
    (tmp_path / "edge.py").write_text(EDGE_MODEL)
    cfg = write_yaml(tmp_path / "edge.yaml", {
        "experiment": "edge", "system": "edge.py:make_system",
        "output_dir": str(tmp_path / "out"), "subsystems": [{"name": "a", "shape": [11]}],
        "solver": {"max_iterations": 50}, "rl": tiny_rl(tmp_path)})
    assert main(["solve", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "config error: grid 'a': the dynamics return non-finite values (nan)" in err
    assert "at state (2)" in err


def _bench_args(path, **kw):
    base = dict(config=str(ROOT / "configs" / "dubins.yaml"), batch=8, steps=1, rounds=1,
                json=str(path))
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.mark.parametrize("where", ["under a file", "a folder"])
def test_bench_control_checks_json_before_the_work(tmp_path, monkeypatch, where):
    from ndclf.bench import control as bench
    (tmp_path / "FILE").write_text("a file")
    path = tmp_path / "FILE" / "x.json" if where == "under a file" else tmp_path
    work = []
    monkeypatch.setattr(bench, "_rate", lambda *a: work.append(1) or (1.0, 1.0))
    with pytest.raises(ConfigError, match=r"--json .*(is not a folder|is a folder)"):
        bench.main(_bench_args(path))
    assert not work  # refused before any timing


def test_bench_control_writes_its_json(tmp_path, monkeypatch):
    from ndclf.bench import control as bench
    monkeypatch.setattr(bench, "_rate", lambda *a: (2.0, 1.0))
    out = tmp_path / "new" / "x.json"
    assert bench.main(_bench_args(out)) == 0
    assert json.loads(out.read_text())["batch"] == 8


def _rerun_row():
    spec = importlib.util.spec_from_file_location(
        "rerun_row", ROOT / "examples" / "diagnosis" / "rerun_row.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("argv, match", [
    (["nosuch", "v", "0"], r"no study records for system 'nosuch'.*recorded systems: .*dubins"),
    (["dubins", "nosuch", "0"], r"system 'dubins' has no variant 'nosuch'; recorded: .*sac-"),
    (["dubins", "sac-dclf-g0.9", "99"], r"dubins/sac-dclf-g0.9 has no record of seed 99; "
                                        r"recorded seeds: 0"),
])
def test_rerun_row_names_a_missing_row_and_what_exists(monkeypatch, capsys, argv, match):
    import re
    module = _rerun_row()
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(module.subprocess, "run", lambda *a, **k: pytest.fail("trained"))
    assert module.main(argv) == 2
    assert re.search(match, capsys.readouterr().err)


def test_rerun_row_refuses_frames_0_instead_of_running_the_full_budget(monkeypatch, capsys):
    module = _rerun_row()
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(module.subprocess, "run", lambda *a, **k: pytest.fail(f"trained {a}"))
    with pytest.raises(SystemExit) as info:
        module.main(["dubins", "sac-dclf-g0.9", "0", "--frames", "0"])
    assert info.value.code == 2
    assert "--frames must be an integer >= 1" in capsys.readouterr().err
