"""A kind of W is one registry entry: a toy kind, defined in this file alone, goes through
``ndclf solve``, ``ndclf train``, a study, ``ndclf control`` and the run fingerprint.

The toy W is the squared distance to the goal, ‖p‖², sampled on the config's ``full_grid`` by
its own solver (``GridJob`` with a callable) into ``<grid_dir>/toy.pt``. Nothing of the package
names it: every command finds it through :mod:`ndclf.potentials`.

Mutations tried (each fails this test): the fingerprint's ``w_files`` not asking the registry
(returning ``{}``); ``ndclf solve`` building its jobs without the kinds' ``grids``; the study's
``W_SECTIONS`` a fixed dict of the built-in kinds; ``ndclf control`` checking ``--W`` against a
fixed tuple of names.
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

import pytest
import yaml

from ndclf import potentials
from ndclf.potentials import GridJob, PotentialKind

TOY = "toy"


def _solve_toy(cfg, system, path: Path) -> dict:
    """Sample ‖p‖² (the car's position, states 0 and 1) on the full grid; save; report row."""
    import torch

    from ndclf.commands.solve import grid_for
    from ndclf.grid_solver import ValueGrid

    grid = grid_for(system, cfg.full_grid)
    x = grid.states().reshape(-1, grid.ndim)
    values = (x[:, 0] ** 2 + x[:, 1] ** 2).reshape(tuple(grid.shape)).to(torch.float64)
    ValueGrid(values, grid, gamma=0.5, converged=True).save(path)
    return {"name": path.stem, "system": system.name, "shape": list(grid.shape),
            "converged": True, "residual": 0.0, "iterations": 0, "wall_time": 0.0,
            "clf_check_fraction": None, "path": str(path)}


def _load_toy(cfg, combine):
    from ndclf.grid_solver import ValueGrid
    return ValueGrid.load(Path(cfg.grid_dir) / "toy.pt")


@pytest.fixture
def toy_kind():
    """The toy kind, registered for one test and removed after it."""
    kind = potentials.register(PotentialKind(
        TOY, combine=None,
        files=lambda cfg: {"grid_dir/toy.pt": Path(cfg.grid_dir) / "toy.pt"},
        sections=("full_grid",),
        grids=lambda cfg: [GridJob("toy", _solve_toy)] if cfg.full_grid is not None else [],
        load=_load_toy, fix=lambda cfg: "run `ndclf solve CONFIG --only toy`",
        controls=(TOY,), decay_rate=lambda cfg, W: 0.5))
    yield kind
    potentials.unregister(TOY)


def _config(root: Path) -> Path:
    data = {
        "experiment": "toyexp", "system": "dubins",
        "output_dir": str(root / "out"), "checkpoint_dir": str(root / "ck"),
        "full_grid": {"name": "full", "shape": [9, 9, 8]},
        "rl": {"algo": "sac", "shaping": TOY, "beta": 1.0, "frames": 80, "num_envs": 2,
               "eval_every": 40, "eval_episodes": 2, "checkpoint_every": 0, "progress": False,
               "log_dir": str(root / "runs"), "env": {"max_steps": 20},
               "sac": {"hidden": [16], "batch_size": 16, "buffer_size": 100,
                       "frames_per_batch": 20, "init_random_frames": 20}},
        "study": {"seeds": 1, "bootstrap_reps": 20, "results_dir": str(root / "res" / "dubins"),
                  "log_dir": str(root / "study_runs"),
                  "criterion": {"metric": "success_rate", "threshold": 0.0},
                  "variants": [{"name": "none", "overrides": {"rl.shaping": "none"}},
                               {"name": "toy", "overrides": {"rl.shaping": TOY},
                                "baseline": "none"}]}}
    path = root / "toy.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _parse(module, argv):
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args([str(a) for a in argv])


def test_a_toy_kind_in_one_entry_goes_through_every_command(toy_kind, tmp_path, monkeypatch):
    from ndclf.commands import control as control_cmd
    from ndclf.commands import solve as solve_cmd
    from ndclf.commands import train as train_cmd
    from ndclf.config import load_config
    from ndclf.rl.fingerprint import run_fingerprint
    from ndclf.study import results as res
    from ndclf.study import runner

    monkeypatch.chdir(tmp_path)
    path = _config(tmp_path)
    cfg = load_config(path)
    assert cfg.rl.shaping == TOY and cfg.rl.run_name == "sac-toy-seed0"

    # before the solve: the kind's own fix is named, nothing is trained
    with pytest.raises(Exception, match=r"toy.pt.*ndclf solve CONFIG --only toy"):
        train_cmd.main(_parse(train_cmd, [path]))

    # solve: `--only toy` knows the toy's grid, and the toy's own solver writes it
    assert solve_cmd.main(_parse(solve_cmd, [path, "--only", "toy"])) == 0
    grid_file = tmp_path / "out" / "grids" / "toy.pt"
    assert grid_file.is_file()
    report = json.loads((tmp_path / "out" / "solve_report.json").read_text())
    assert [r["name"] for r in report["grids"]] == ["toy"]

    # fingerprint: exactly the toy's file, hashed
    fp = run_fingerprint(load_config(path))
    assert set(fp["W"]) == {"grid_dir/toy.pt"} and fp["W"]["grid_dir/toy.pt"] != "missing"

    # train: a tiny shaped run, its W the toy grid
    assert train_cmd.main(_parse(train_cmd, [path])) == 0
    run_dir = tmp_path / "runs" / "toyexp" / "sac-toy-seed0"
    result = json.loads((run_dir / "result.json").read_text())
    assert result["finished"] and set(result["fingerprint"]["W"]) == {"grid_dir/toy.pt"}

    # study: the runs go through the study's own run_one in this process (the spawned workers
    # of the pool would import the package afresh, without this test's kind)
    def inline(specs, workers, on_done, on_error, on_busy=lambda spec, exc: None):
        queue = list(specs)
        while queue:
            spec = queue.pop(0)
            runner._settle(spec, partial(runner.run_one, spec), queue.append, on_done, on_error,
                           on_busy)

    monkeypatch.setattr(runner, "_run_local", inline)
    plan = runner.plan_study(str(path))
    assert runner.execute(plan, workers=1, progress=False) == []
    rows = {r["variant"]: r for r in runner.summarize(plan, plots=False)}
    assert rows["toy"]["shaping"] == TOY and rows["toy"]["combine"] is None
    rec = res.read_run(tmp_path / "res" / "dubins", "toy", 0)
    assert set(rec["fingerprint"]["W"]) == {"grid_dir/toy.pt"}
    # the study's reuse check keeps the section the toy depends on, and drops the others
    kept = res.comparable(rec["config"])
    assert "full_grid" in kept and "solver" not in kept

    # control: `--W toy` is a variant, run by the greedy controller on the toy W
    out = tmp_path / "control"
    args = _parse(control_cmd, [path, "--W", TOY, "--controller", "greedy", "--episodes", "4",
                                "--out-dir", out])
    assert control_cmd.main(args) == 0
    (row,) = json.loads((out / "dubins" / "control.json").read_text())
    assert row["variant"] == TOY and row["gamma"] == 0.5 and row["certified_level"] is None
    assert 0.0 <= row["success_rate"] <= 1.0


def test_a_kind_needs_a_plain_name_a_loader_and_a_free_name():
    with pytest.raises(ValueError, match="letters, digits"):
        potentials.register(PotentialKind("to-y", load=_load_toy))
    with pytest.raises(ValueError, match="needs a loader"):
        potentials.register(PotentialKind("toy2"))
    with pytest.raises(ValueError, match="already registered"):
        potentials.register(PotentialKind("dclf", load=_load_toy))
    assert TOY not in potentials.kind_names()  # the fixture removed it
