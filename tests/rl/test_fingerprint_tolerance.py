"""Issue 38: a grid re-solved on another CPU is the same grid within a stated tolerance, and an
own system's fingerprint covers the helper modules its model file imports.

* Grids: a record keeps each grid's content hash, solve settings and block statistics
  (``fingerprint["grids"]``, :func:`ndclf.rl.fingerprint.grid_digest`); a grid whose values
  moved by one ulp at every node has another content hash but is equal within
  ``GRID_RTOL · scale`` (no fingerprint change), while a real change of values or settings is
  still named.
* Own systems: a change of a module the model file imports (directly or through another
  helper, from its own folder) makes ``--resume`` refuse (the run folder's check), naming it.
"""

import textwrap
from types import SimpleNamespace

import pytest
import torch
import yaml

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.rl.fingerprint import (GRID_RTOL, fingerprint_changes, grid_content_sha256,
                                  grid_digest, grids_close, own_modules, run_fingerprint)

KEY = "grid_dir/reach_full.pt"


def _save(values, path, **settings):
    grid = Grid(lo=[-1.0, -1.0, 0.0], hi=[1.0, 1.0, 2.0], shape=list(values.shape))
    ValueGrid(values, grid, gamma=0.0, wall_time=1.0,
              settings={"scheme": "eno2", "horizon": 6.0, **settings}).save(path)


def _fp(tmp_path):
    rl = SimpleNamespace(shaping="reach_full", explore=None)
    return run_fingerprint(SimpleNamespace(rl=rl, grid_dir=str(tmp_path),
                                           checkpoint_path=str(tmp_path / "ck"),
                                           system="dubins", system_name="dubins"))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_a_one_ulp_perturbation_is_equal_within_tolerance_and_a_real_change_is_not(
        tmp_path, dtype):
    g = torch.Generator().manual_seed(0)
    values = (6.0 * torch.rand(17, 19, 11, generator=g)).to(dtype)
    path = tmp_path / "reach_full.pt"
    _save(values, path)
    before = _fp(tmp_path)
    assert before["grids"][KEY]["sha256"] == before["W"][KEY]
    assert before["grids"][KEY]["settings"]["settings"]["horizon"] == 6.0

    ulp = torch.nextafter(values, torch.full_like(values, float("inf")))  # every node, +1 ulp
    assert bool((ulp != values).all())
    _save(ulp, path)
    after = _fp(tmp_path)
    assert after["W"][KEY] != before["W"][KEY]  # bit for bit, another grid
    assert grids_close(before["grids"][KEY], after["grids"][KEY])
    assert fingerprint_changes(before, after) == []  # within tolerance: the same grid

    changed = values.clone()
    changed[8, 9, 5] += 0.5  # one node, a real change (the block's max moves by 0.5 > 6e-4)
    changed[0, 0, 0] -= 10 * GRID_RTOL * 6.0  # and a block mean by well over the tolerance
    _save(changed, path)
    assert fingerprint_changes(before, _fp(tmp_path)) == [f"W {KEY}: content changed"]
    _save(ulp, path, horizon=5.0)  # the same values solved with other settings
    assert fingerprint_changes(before, _fp(tmp_path)) == [f"W {KEY}: content changed"]


def test_grid_digest_of_a_missing_or_foreign_file(tmp_path):
    assert grid_digest(tmp_path / "none.pt") == {"sha256": "missing"}
    torch.save({"weights": torch.ones(3)}, tmp_path / "other.pt")
    d = grid_digest(tmp_path / "other.pt")
    assert set(d) == {"sha256"} and d["sha256"] == grid_content_sha256(tmp_path / "other.pt")
    assert not grids_close(d, {"sha256": "x"})


MODEL = textwrap.dedent('''
    from twin_parts import make

    def make_system():
        return make()
''')
PARTS = textwrap.dedent('''
    from ndclf.systems import ControlAffineSystem, SubsystemSpec, goal_definition
    from twin_dyn import drift, control_matrix

    def make():
        model = ControlAffineSystem(2, 2, drift=drift, control_matrix=control_matrix,
                                    control_lo=[-1.0, -1.0], control_hi=[1.0, 1.0],
                                    name="twin", state_lo=[-2.0, -2.0], state_hi=[2.0, 2.0],
                                    decomposition=[SubsystemSpec("x", (0,), (0,)),
                                                   SubsystemSpec("y", (1,), (1,))])
        return goal_definition(model)
''')
DYN = textwrap.dedent('''
    import torch

    GAIN = {gain}

    def drift(x):
        return torch.zeros_like(x)

    def control_matrix(x):
        return GAIN * torch.eye(2, dtype=x.dtype).expand(*x.shape[:-1], 2, 2).clone()
''')


def test_a_changed_helper_module_makes_resume_refuse(tmp_path, monkeypatch):
    from ndclf.config import load_config, to_dict
    from ndclf.rl.run_folder import RunFolderError, check_run_folder, run_config

    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "twin.py").write_text(MODEL)
    (robot / "twin_parts.py").write_text(PARTS)
    (robot / "twin_dyn.py").write_text(DYN.format(gain=1.0))
    (robot / "unrelated.py").write_text("X = 1\n")  # in the folder, not imported: not covered
    monkeypatch.syspath_prepend(str(robot))
    path = robot / "twin.yaml"
    path.write_text(yaml.safe_dump({
        "experiment": "twin", "system": "twin.py:make_system",
        "checkpoint_dir": str(tmp_path / "ck"), "output_dir": str(tmp_path / "out"),
        "subsystems": [{"name": "x", "shape": [11]}, {"name": "y", "shape": [11]}],
        "rl": {"algo": "sac", "shaping": "none", "log_dir": str(tmp_path / "runs"),
               "env": {"dt": 0.05, "max_steps": 40, "goal_radius": 0.2}}}))
    cfg = load_config(path)
    modules = run_fingerprint(cfg)["system"]["modules"]
    assert sorted(modules) == ["twin_dyn.py", "twin_parts.py"]  # recursively, and only those
    assert own_modules(robot / "twin.py", [robot]) == modules

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "checkpoint.pt").write_bytes(b"x")
    (run_dir / "config.yaml").write_text(yaml.safe_dump(run_config(cfg, to_dict)))
    check_run_folder(run_dir, run_config(load_config(path), to_dict), resume=True,
                     overwrite=False)  # nothing changed: the resume is allowed
    (robot / "unrelated.py").write_text("X = 2\n")
    check_run_folder(run_dir, run_config(load_config(path), to_dict), resume=True,
                     overwrite=False)
    (robot / "twin_dyn.py").write_text(DYN.format(gain=2.0))  # the dynamics changed
    with pytest.raises(RunFolderError, match=r"system\.modules twin_dyn\.py: source changed"):
        check_run_folder(run_dir, run_config(load_config(path), to_dict), resume=True,
                         overwrite=False)
