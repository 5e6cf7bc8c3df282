"""examples/diagnosis/controller_vs_plateau.py: each W's controllers are read on the task's own
settings only (rows run at another rate or horizon, and files other than control.json and
control_reach.json, are left out; an ``rl.combine`` override names the W), and the plateau is the
mean success of the last evaluations. Mutation tried: keeping rows with env overrides (the
drone's 100 Hz greedy at success 1.0 then stood beside the 10 Hz runs) fails the first test."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "controller_vs_plateau", ROOT / "examples" / "diagnosis" / "controller_vs_plateau.py")
cvp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cvp)


def _row(variant, controller, success, overrides=None):
    return {"variant": variant, "controller": controller, "success_rate": success,
            "overrides": overrides}


def _toy(root: Path, reach_rows: list) -> None:
    d = root / "toy"
    (d / "runs" / "sac-reach").mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps([
        {"variant": "sac-reach", "algo": "sac", "gamma": 0.9, "beta": 5.0, "seed_ids": [0],
         "overrides": {"rl.shaping": "reach"}}]))
    (d / "runs" / "sac-reach" / "seed0.csv").write_text(
        "frames,success_rate\n" + "".join(f"{100 * i},{s}\n" for i, s in
                                          enumerate([0.0, 0.2, 0.4, 0.6, 0.8], 1)))
    (d / "control.json").write_text(json.dumps([_row("sum", "greedy", 0.3)]))
    (d / "control_reach.json").write_text(json.dumps(reach_rows))
    (d / "control_horizon30s.json").write_text(json.dumps([_row("reach", "qp", 0.9)]))


def test_only_the_tasks_own_settings_are_paired(tmp_path):
    _toy(tmp_path, [_row("reach", "greedy", 0.01, []), _row("reach", "qp", 0.02, []),
                    _row("reach", "greedy", 1.0, ["rl.env.dt=0.01"]),
                    _row("reach", "greedy", 0.5, ["rl.combine=sum"])])
    (row,) = cvp.main(["--results", str(tmp_path), "--systems", "toy", "--last", "2"])
    assert row["greedy_success"] == 0.01 and row["qp_success"] == 0.02  # not 1.0, not 0.9
    assert row["plateau"] == pytest.approx(0.7) and row["best"] == 0.8
    assert (("reach", "sum"), "greedy") in {(c["w"], c["controller"])
                                            for c in cvp.controller_rows(tmp_path, "toy")}


def test_a_w_measured_twice_on_the_task_is_refused(tmp_path):
    _toy(tmp_path, [_row("reach", "greedy", 0.01, []), _row("reach", "greedy", 0.02, None)])
    with pytest.raises(ValueError, match="measured twice"):
        cvp.controller_rows(tmp_path, "toy")
