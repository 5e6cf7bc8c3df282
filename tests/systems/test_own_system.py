"""A system defined in a file outside the package goes through solve -> fit -> check -> train
(issue 11, point 1), and a spec names it by import path or by file beside the config."""

import argparse
import json
import textwrap

import pytest
import torch
import yaml

from ndclf.config import ConfigError, load_config
from ndclf.systems import SystemSpecError, get_definition, get_system

MODEL = textwrap.dedent('''
    import torch
    from ndclf.systems import ControlAffineSystem, SubsystemSpec, goal_definition

    def make_system():
        """Two decoupled single integrators, x' = u, y' = v, |u|, |v| <= 1."""
        def drift(x):
            return torch.zeros_like(x)

        def control_matrix(x):
            return torch.eye(2, dtype=x.dtype).expand(*x.shape[:-1], 2, 2).clone()

        model = ControlAffineSystem(2, 2, drift=drift, control_matrix=control_matrix,
                                    control_lo=[-1.0, -1.0], control_hi=[1.0, 1.0],
                                    name="twin", state_lo=[-2.0, -2.0], state_hi=[2.0, 2.0],
                                    decomposition=[SubsystemSpec("x", (0,), (0,)),
                                                   SubsystemSpec("y", (1,), (1,))])
        return goal_definition(model)

    def bare():
        return make_system().system

    def not_a_system():
        return 3
''')


def _ns(**kw):
    base = dict(overrides=[], no_progress=True, only=None, check_tol=1e-2, samples=500, seed=0,
                no_grids=False, resume=False, overwrite=False)
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.fixture()
def project(tmp_path):
    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "twin.py").write_text(MODEL)
    cfg = {"experiment": "twin", "system": "twin.py:make_system",
           "output_dir": str(tmp_path / "out"), "checkpoint_dir": str(tmp_path / "ck"),
           "subsystems": [{"name": "x", "shape": [41]}, {"name": "y", "shape": [41]}],
           "solver": {"gamma": 1.0, "scheme": "first", "progress": False},
           "fit": {"hidden": [16], "max_epochs": 2, "train_samples": 2000, "val_samples": 512,
                   "batch_size": 256, "progress": False, "eval_samples": 256,
                   "log_dir": str(tmp_path / "fitlogs")},
           "rl": {"algo": "sac", "shaping": "dclf", "frames": 200, "num_envs": 4, "beta": 1.0,
                  "eval_every": 0, "eval_episodes": 4, "checkpoint_every": 0, "progress": False,
                  "log_dir": str(tmp_path / "runs"),
                  "env": {"dt": 0.05, "max_steps": 40, "goal_radius": 0.2},
                  "sac": {"hidden": [16], "batch_size": 32, "buffer_size": 1000,
                          "frames_per_batch": 40, "init_random_frames": 40,
                          "updates_per_batch": 4}}}
    path = tmp_path / "robot" / "twin.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return tmp_path, path


def test_file_system_goes_through_solve_fit_check_train(project, monkeypatch):
    from ndclf.commands import check, fit, solve, train

    tmp, path = project
    monkeypatch.chdir(tmp)  # the system file is found beside the config, not in the cwd
    cfg = load_config(path)
    assert cfg.system.endswith("robot/twin.py:make_system") and cfg.system_name == "twin"
    assert solve.main(_ns(config=str(path))) == 0
    report = json.loads((tmp / "out" / "solve_report.json").read_text())
    assert [r["name"] for r in report["grids"]] == ["x", "y"]
    assert all(r["converged"] for r in report["grids"])
    # 1D closed form: x' = u, |u| <= 1, gamma = 1, g = |x|  ->  V = |x| inside the box
    from ndclf.grid_solver import ValueGrid
    vg = ValueGrid.load(tmp / "out" / "grids" / "x.pt")
    xs = torch.tensor([[-1.0], [0.5], [1.0]], dtype=vg.values.dtype)  # away from the box edge
    assert torch.allclose(vg(xs), xs.abs().squeeze(-1), atol=0.05)
    assert fit.main(_ns(config=str(path))) == 0
    meta = json.loads((tmp / "ck" / "dclf.json").read_text())
    assert meta["system"] == "twin" and meta["state_dim"] == 2
    assert check.main(_ns(config=str(path))) == 0
    assert (tmp / "ck" / "check.json").is_file()
    assert train.main(_ns(config=str(path))) == 0
    run = tmp / "runs" / "twin" / "sac-dclf-seed0"
    assert (run / "checkpoint.pt").is_file() and (run / "config.yaml").is_file()


def test_default_checkpoint_folder_is_the_system_name(project):
    _, path = project
    data = yaml.safe_load(path.read_text())
    del data["checkpoint_dir"]
    path.write_text(yaml.safe_dump(data))
    assert str(load_config(path).checkpoint_path) == "checkpoints/twin"


def test_specs_by_import_path_and_bad_specs(project, monkeypatch):
    tmp, path = project
    d = get_definition("ndclf.systems.dubins:make_system")
    assert d.name == "dubins" and d.task is not None
    assert get_system("dubins").state_dim == 3
    f = str(tmp / "robot" / "twin.py")
    assert get_definition(f + ":bare").task is None  # a bare model: solve/fit/check only
    for spec, match in [("dubbins", "unknown system 'dubbins'"),
                        ("nope.py:make_system", "does not exist"),
                        (f + ":missing", "has no function 'missing'"),
                        (f + ":not_a_system", "must return a ControlAffineSystem"),
                        ("no_such_pkg.mod:make", "cannot import module")]:
        with pytest.raises(SystemSpecError, match=match):
            get_definition(spec)
    data = yaml.safe_load(path.read_text())
    data["system"] = "twin.py:bare"
    path.write_text(yaml.safe_dump(data))
    from ndclf.commands import train
    with pytest.raises((ConfigError, ValueError), match="defines no RL task"):
        train.main(_ns(config=str(path)))
