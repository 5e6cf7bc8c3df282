"""``ndclf solve`` writes the reach-time grids the config's ``reach:`` section asks for.

Mutations tried (each fails a test here): ``--reach-only`` keeping the CLVF jobs; ``ndclf solve`` ignoring ``reach:`` (no reach files);
a reach flag solving the other kind (``subsystems`` and ``full`` swapped); the subsystem target
without the goal radius (T = 0 only at x1 = 0, T(-2, θ=0) ≈ 2.0 instead of 1.8); ``reach:``
without its ``validate()`` (a negative horizon accepted).
"""

from __future__ import annotations

import json
import math

import pytest
import torch
import yaml

from ndclf.commands import solve
from ndclf.config import ConfigError, config_from_dict
from ndclf.grid_solver import ValueGrid

SOLVER = {"scheme": "first", "rk_order": 1, "progress": False, "compile": False, "gamma": 0.2}
FULL = {"name": "full", "shape": [13, 13, 12], "lo": [-2, -2, -math.pi], "hi": [2, 2, math.pi]}


def _run(argv):
    import argparse
    parser = argparse.ArgumentParser()
    solve.add_arguments(parser)
    return solve.main(parser.parse_args(argv))


def _config(tmp_path, **extra):
    data = {"experiment": "tiny", "system": "dubins", "output_dir": str(tmp_path / "out"),
            "subsystems": [{"name": "x1_theta", "shape": [41, 24], "lo": [-3, -math.pi],
                            "hi": [3, math.pi]}],
            "full_grid": FULL, "solver": SOLVER}
    data.update(extra)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_solve_writes_the_reach_grids_asked_for(tmp_path, capsys):
    from ndclf.commands.control import solve_reach_grids
    from ndclf.config import load_config
    from ndclf.systems import get_system

    path = _config(tmp_path, reach={"subsystems": True, "full": False})
    grids = tmp_path / "out" / "grids"
    assert _run([str(path), "--only", "reach_x1_theta"]) == 0
    assert sorted(p.name for p in grids.iterdir()) == ["reach_x1_theta.pt"]
    vg = ValueGrid.load(grids / "reach_x1_theta.pt")
    assert vg.extras["kind"] == "reach_time" and vg.converged
    # closed form on the x1 subsystem (ẋ1 = cos θ): heading at the goal, T = (|x1| − r)/v
    r = 0.2
    T = vg(torch.tensor([[-2.0, 0.0], [2.0, math.pi - 1e-6], [0.1, 1.0]], dtype=vg.values.dtype))
    assert T[0].item() == pytest.approx(2.0 - r, rel=0.1)
    assert T[1].item() == pytest.approx(2.0 - r, rel=0.1)
    assert T[2].item() == 0.0  # inside the projected goal |x1| ≤ r
    report = json.loads((tmp_path / "out" / "solve_report.json").read_text())
    (row,) = report["grids"]
    assert row["name"] == "reach_x1_theta" and row["kind"] == "reach_time"
    assert row["clf_check_fraction"] is None and row["unreached_fraction"] == 0.0
    assert "reach_x1_theta" in capsys.readouterr().out
    # `ndclf control --solve-reach` writes the same grid
    cfg = load_config(path, [f"output_dir={tmp_path / 'other'}"])
    paths = solve_reach_grids(cfg, get_system("dubins"))
    assert [p.name for p in paths] == ["reach_x1_theta.pt", "reach_full.pt"]
    assert torch.equal(ValueGrid.load(paths[0]).values, vg.values)


def test_reach_full_flag_and_default_off(tmp_path):
    path = _config(tmp_path, reach={"full": True})
    with pytest.raises(ConfigError, match="allowed: x1_theta, full, reach_full$"):
        _run([str(path), "--only", "reach_x1_theta"])  # subsystems: false -> not a job
    assert _run([str(path), "--only", "reach_full"]) == 0
    vg = ValueGrid.load(tmp_path / "out" / "grids" / "reach_full.pt")
    assert vg.grid.shape == (13, 13, 12) and vg.extras["kind"] == "reach_time"
    path = _config(tmp_path)  # no reach section: no reach job at all
    with pytest.raises(ConfigError, match="allowed: x1_theta, full$"):
        _run([str(path), "--only", "reach_full"])


@pytest.mark.parametrize("reach, match", [
    ({"subsystems": "yes"}, r"tiny\.reach\.subsystems: expected true or false"),
    ({"full": 1}, r"tiny\.reach\.full: expected true or false"),
    ({"sub": True}, r"tiny\.reach: unknown key\(s\) 'sub'; allowed keys: subsystems, full, horizon"),
    ({"horizon": -1.0}, r"tiny\.reach\.horizon: horizon must be in \(0\.0, inf\), got -1\.0"),
    ({"horizon": float("inf")}, r"tiny\.reach\.horizon"),
])
def test_reach_section_is_validated(reach, match):
    data = {"experiment": "tiny", "system": "dubins", "solver": SOLVER, "full_grid": FULL,
            "subsystems": [{"name": "x1_theta", "shape": [41, 24]}], "reach": reach}
    with pytest.raises(ConfigError, match=match):
        config_from_dict(data, where="tiny")


def test_reach_section_needs_its_grids_and_a_reach_task():
    base = {"experiment": "tiny", "system": "dubins", "solver": SOLVER,
            "subsystems": [{"name": "x1_theta", "shape": [41, 24]}]}
    with pytest.raises(ConfigError, match=r"tiny\.reach\.full: true needs a `full_grid:`"):
        config_from_dict({**base, "reach": {"full": True}}, where="tiny")
    with pytest.raises(ConfigError, match=r"tiny\.reach\.subsystems: true needs a `subsystems:`"):
        config_from_dict({**base, "subsystems": [], "reach": {"subsystems": True}}, where="tiny")
    with pytest.raises(ConfigError, match=r"tiny\.reach\.subsystems: true needs a `subsystems:`"):
        config_from_dict({"experiment": "d", "system": "drone", "reach": {"subsystems": True}},
                         where="tiny")
    assert config_from_dict(base, where="tiny").reach.any is False


PENDULUM = str(__import__("pathlib").Path(__file__).resolve().parents[2] / "examples" / "pendulum"
               / "pendulum.py") + ":make_system"


@pytest.mark.parametrize("reach, match", [
    ({"stay_in_box": "no"}, r"tiny\.reach\.stay_in_box: expected true or false"),
    ({"targets": [{"name": "nope", "half_widths": [0.1, 0.1, None, None]}]},
     r"tiny\.reach\.targets\[0\]\.name: 'nope' is not in `subsystems:`; allowed: x_vx_thx_wx"),
    ({"targets": [{"name": "x_vx_thx_wx", "half_widths": [0.1, 0.1]}]},
     r"tiny\.reach\.targets\[0\]\.half_widths: needs 4 entries \(one per state of x_vx_thx_wx\)"),
    ({"targets": [{"name": "x_vx_thx_wx", "half_widths": [-0.1, 0.1, None, None]}]},
     r"tiny\.reach\.targets\[0\]\.half_widths: half_widths must be finite numbers > 0 or null"),
    ({"targets": [{"name": "x_vx_thx_wx", "half_widths": [None, None, None, None]}]},
     r"at least one a number"),
    ({"targets": [{"name": "x_vx_thx_wx", "control": [0.0, 1.0]}]},
     r"tiny\.reach\.targets\[0\]\.control: needs 1 entries \(one per control of x_vx_thx_wx\)"),
    ({"targets": [{"name": "x_vx_thx_wx", "colour": 1}]},
     r"tiny\.reach\.targets\[0\]: unknown key\(s\) 'colour'; allowed keys: name, half_widths, "
     r"centre, control"),
    ({"targets": [{"name": "x_vx_thx_wx"}, {"name": "x_vx_thx_wx"}]},
     r"tiny\.reach\.targets: subsystem\(s\) x_vx_thx_wx listed more than once"),
    ({"grids": [{"name": "x_vx_thx_wx", "shape": [11, 11]}]},
     r"tiny\.reach\.grids\[0\]\.shape: needs 4 entries"),
    ({"grids": [{"name": "x_vx_thx_wx", "shape": [11, 11, 11, 2]}]},
     r"tiny\.reach\.grids\[0\]\.shape: every entry must be >= 3"),
    ({"grids": [{"name": "x_vx_thx_wx", "shape": [11] * 4, "solver": {"scheme": "sixth"}}]},
     r"tiny\.reach\.grids\[0\]\.solver: .*scheme"),
])
def test_reach_targets_and_grids_are_validated(reach, match):
    data = {"experiment": "tiny", "system": "drone", "solver": SOLVER,
            "subsystems": [{"name": "x_vx_thx_wx", "shape": [11] * 4}], "reach": reach}
    with pytest.raises(ConfigError, match=match):
        config_from_dict(data, where="tiny")


def test_reach_targets_scope():
    # Dubins: no targets (its set is the goal ball); a system without built-in targets needs
    # half_widths and control for every subsystem; the built-in ones need nothing
    with pytest.raises(ConfigError, match=r"tiny\.reach\.targets\[0\]: the 'dubins' task's reach "
                                           r"target of 'x1_theta' is a fixed set"):
        config_from_dict({"experiment": "tiny", "system": "dubins", "solver": SOLVER,
                          "subsystems": [{"name": "x1_theta", "shape": [11, 12]}],
                          "reach": {"subsystems": True,
                                    "targets": [{"name": "x1_theta", "half_widths": [0.1, None]}]}},
                         where="tiny")
    from ndclf.systems import get_system
    assert get_system(PENDULUM).decomposition[0].name == "theta_omega"
    base = {"experiment": "tiny", "system": PENDULUM, "solver": SOLVER,
            "subsystems": [{"name": "theta_omega", "shape": [11, 11]}]}
    with pytest.raises(ConfigError, match=r"tiny\.reach\.subsystems: reach targets are built in "
                                           r".* give `reach\.targets` entries with half_widths "
                                           r"and control for theta_omega"):
        config_from_dict({**base, "reach": {"subsystems": True}}, where="tiny")
    cfg = config_from_dict({**base, "reach": {"subsystems": True, "targets": [
        {"name": "theta_omega", "half_widths": [0.1, 0.2], "control": [0.0]}]}}, where="tiny")
    assert cfg.reach.targets[0].half_widths == [0.1, 0.2]
    cfg = config_from_dict({"experiment": "tiny", "system": "drone", "solver": SOLVER,
                            "subsystems": [{"name": "z_vz", "shape": [11, 11]}],
                            "reach": {"subsystems": True, "stay_in_box": True,
                                      "grids": [{"name": "z_vz", "shape": [13, 13]}]}},
                           where="tiny")
    assert cfg.reach.grid_for(cfg.subsystems[0]).shape == [13, 13]


def test_reach_only_solves_the_reach_grids_alone(tmp_path):
    path = _config(tmp_path, reach={"subsystems": True})
    assert _run([str(path), "--reach-only"]) == 0
    grids = tmp_path / "out" / "grids"
    assert sorted(p.name for p in grids.iterdir()) == ["reach_x1_theta.pt"]
    path = _config(tmp_path)
    with pytest.raises(ConfigError, match=r"--reach-only: the config's `reach:` section asks for "
                                           r"no reach grid"):
        _run([str(path), "--reach-only"])


def test_a_reach_march_that_runs_to_its_horizon_is_no_failure(tmp_path, capsys):
    # horizon 0.5 s on a 6 m box: most nodes stay unreached and V is still moving when the march
    # stops; the values are exact below the horizon and capped at it, so `ndclf solve` exits 0
    path = _config(tmp_path, reach={"subsystems": True, "horizon": 0.5})
    assert _run([str(path), "--reach-only"]) == 0
    (row,) = json.loads((tmp_path / "out" / "solve_report.json").read_text())["grids"]
    assert row["converged"] is False and row["reached_horizon"] is True
    assert row["unreached_fraction"] > 0.5
    assert "hzn" in capsys.readouterr().out


def test_solve_writes_the_sampled_time_grids_with_the_envs_step(tmp_path):
    """``reach: {sampled: true}`` adds ``reach_sampled_<name>.pt`` (and ``reach_sampled_full``)
    solved with the env's own step map, at Δ = rl.env.dt × hold_steps: on the x1 subsystem
    (ẋ1 = cos θ) heading at the goal, T_Δ is the closed form Δ·⌈(|x1| − r)/Δ⌉ within a step,
    and at least the continuous T."""
    from ndclf.config import load_config

    path = _config(tmp_path, reach={"subsystems": True, "full": True, "sampled": True,
                                    "hold_steps": 5, "horizon": 6.0},
                   rl={"env": {"dt": 0.02}})
    grids = tmp_path / "out" / "grids"
    assert _run([str(path), "--only", "reach_sampled_x1_theta",
                 "--only", "reach_sampled_full"]) == 0
    assert sorted(p.name for p in grids.iterdir()) == ["reach_sampled_full.pt",
                                                        "reach_sampled_x1_theta.pt"]
    vg = ValueGrid.load(grids / "reach_sampled_x1_theta.pt")
    assert vg.extras["kind"] == "sampled_time" and vg.converged
    assert vg.extras["dt"] == pytest.approx(0.1) and vg.extras["hold_steps"] == 5
    # the file's metadata is what the grid's content hash covers, so records compare a re-solve
    # with it: the solve's facts, not the control set (the report row holds that); a new key
    # here makes every record written before it read "content changed"
    assert set(vg.extras) == {"kind", "dt", "horizon", "controls", "sweeps", "points",
                              "unreached_fraction", "target_fraction", "outside_box_fraction",
                              "env_dt", "hold_steps", "per_axis"}
    report = json.loads((tmp_path / "out" / "solve_report.json").read_text())
    row = next(g for g in report["grids"] if g["name"] == "reach_sampled_x1_theta")
    assert len(row["control_set"]) == row["controls"] == vg.extras["controls"]
    T = float(vg(torch.tensor([[-2.1, 0.0]], dtype=vg.values.dtype))[0])
    dt, r = 0.1, load_config(path).env_settings.goal_radius
    assert (2.1 - r) - 1e-6 <= T <= dt * math.ceil((2.1 - r) / dt) + dt
    full = ValueGrid.load(grids / "reach_sampled_full.pt")
    assert full.extras["kind"] == "sampled_time" and full.grid.shape == (13, 13, 12)
    # it names its system (ndclf control and rl.shaping refuse a W made for another system)
    from ndclf.potentials import potential_mismatch
    from ndclf.systems import get_system
    assert full.system_name == "dubins"
    assert potential_mismatch(full, get_system("dubins")) is None
    # a sampled-data value is never below the continuous-time one (a held control is one of
    # the continuous controls): against the closed form of the distance at unit speed
    x = full.grid.states().reshape(-1, 3)
    dist = (x[:, :2].norm(dim=-1) - r).clamp_min(0)
    assert bool((full.values.reshape(-1).double() >= dist - 0.2).all())


def test_sampled_needs_a_reach_grid_to_sample(tmp_path):
    path = _config(tmp_path, reach={"sampled": True})
    with pytest.raises(ConfigError, match="reach.sampled"):
        _run([str(path)])
