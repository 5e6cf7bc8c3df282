"""examples/diagnosis/rerun_row.py: a committed study run, re-trained from its record's resolved
config, reproduces the committed evaluations bit for bit (here the first 2000 frames of the
DCLF-shaped Dubins run at 0.99, seed 0; the full 3e4-frame curve was checked at issue 24), and a
curve that differs is reported as such."""

import importlib.util
import json
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("rerun_row",
                                               ROOT / "examples" / "diagnosis" / "rerun_row.py")
rerun = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rerun)


def test_a_committed_row_reproduces_bit_for_bit(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert rerun.main(["dubins", "sac-dclf-g0.99", "0", "--frames", "2000",
                       "--out", str(tmp_path)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line == {"run": "dubins/sac-dclf-g0.99/seed0", "frames": 2000,
                    "evaluations_compared": 2, "identical": True}
    # the comparison can fail: the same run against another seed's committed curve
    evals = next((tmp_path / "dubins" / "sac-dclf-g0.99" / "seed0" / "runs").rglob("evals.csv"))
    other = rerun._rows(ROOT / "results/dubins/runs/sac-dclf-g0.99/seed1.csv", 2000)
    assert rerun._rows(evals, None) != other
    assert os.path.getsize(evals) > 0
