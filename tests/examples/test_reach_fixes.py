"""examples/diagnosis/reach_fixes.py: steps to the criterion read from the first evaluation at
or above the threshold (a float32 18/20 counting as 0.9, as in the study), a seed that never
meets it counted at the budget (and the mean marked as a lower bound), and a missing record
refused by name with nothing written; the early-lift column reads the last evaluation at or
before the asked step."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "reach_fixes", ROOT / "examples" / "diagnosis" / "reach_fixes.py")
fixes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fixes)


def _write(root: Path, variant: str, seed: int, success: list[float]) -> None:
    d = root / "toy" / "runs" / variant
    d.mkdir(parents=True, exist_ok=True)
    lines = ["frames,success_rate"] + [f"{1000 * (i + 1)},{s}" for i, s in enumerate(success)]
    (d / f"seed{seed}.csv").write_text("\n".join(lines) + "\n")


def test_steps_means_and_the_never_met_bound(tmp_path, capsys):
    _write(tmp_path, "a", 0, [0.2, 0.9, 0.5, 0.95])   # meets 0.9 at 2000 (first crossing)
    _write(tmp_path, "a", 1, [0.1, 0.3, 0.85, 0.8])   # never: counted at the budget 4000
    _write(tmp_path, "b", 0, [0.95, 1.0, 1.0, 1.0])
    _write(tmp_path, "b", 1, [0.5, 0.8999999761581421, 1.0, 1.0])  # float32 18/20
    png = tmp_path / "fixes.png"
    out = fixes.main(["--results", str(tmp_path), "--system", "toy", "--variants", "a", "b",
                      "--seeds", "0", "1", "--budget", "4000", "--at", "2500", "--png", str(png)])
    a, b = out
    assert a["steps"] == [2000, None] and a["mean_steps"] == 3000 and a["lower_bound"]
    assert b["steps"] == [1000, 2000] and b["mean_steps"] == 1500 and not b["lower_bound"]
    assert a["final"] == pytest.approx((0.95 + 0.8) / 2)
    assert a["best"] == pytest.approx((0.95 + 0.85) / 2)
    assert a["at"] == pytest.approx((0.9 + 0.3) / 2)  # the evaluation at 2000, not 3000
    text = capsys.readouterr().out
    assert "| a | 2000 | never | ≥ 3000 | 0.60 |" in text and "| b | 1000 | 2000 | 1500 |" in text
    assert "| success_rate at 2500 | final success_rate |" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_budget_comes_from_each_record_and_a_wrong_flag_is_refused(tmp_path):
    _write(tmp_path, "a", 0, [0.1, 0.2])  # never; its JSON says the run had 6000 frames
    _write(tmp_path, "a", 1, [0.95, 1.0])
    d = tmp_path / "toy" / "runs" / "a"
    for k, frames in ((0, 6000), (1, 2000)):
        (d / f"seed{k}.json").write_text(json.dumps({"config": {"rl": {"frames": frames}}}))
    args = ["--results", str(tmp_path), "--system", "toy", "--variants", "a", "--seeds", "0", "1"]
    (a,) = fixes.main(args)
    assert a["steps"] == [None, 1000] and a["mean_steps"] == (6000 + 1000) / 2
    with pytest.raises(ValueError, match=r"a/seed0: --budget 2000 but the run's rl.frames is 6000"):
        fixes.main(args + ["--budget", "2000"])
    (d / "seed0.json").unlink()
    with pytest.raises(ValueError, match="a/seed0: no seed0.json"):
        fixes.main(args)


def test_a_missing_seed_is_refused_by_name(tmp_path):
    _write(tmp_path, "a", 0, [0.9])
    png = tmp_path / "fixes.png"
    with pytest.raises(FileNotFoundError, match="a/seed1"):
        fixes.main(["--results", str(tmp_path), "--system", "toy", "--variants", "a",
                    "--seeds", "0", "1", "--png", str(png)])
    assert not png.exists()


def test_before_the_first_evaluation_there_is_no_value():
    curve = [{"frames": 1000, "success_rate": 0.5}, {"frames": 2000, "success_rate": 0.7}]
    assert fixes.value_at(curve, "success_rate", 999) is None
    assert fixes.value_at(curve, "success_rate", 1000) == 0.5
    assert fixes.value_at(curve, "success_rate", 1999) == 0.5
