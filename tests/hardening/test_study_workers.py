"""A study's workers (issue 39, blocks forever / false failures): a worker killed mid-run loses
only its run, which is started again and recorded; the other worker's run is recorded too, and
the study reports no failure."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hardening_helpers import tiny_rl, write_yaml

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

#: ``ndclf study`` with ``train`` wrapped (set at import, so the spawned workers have it too):
#: each run writes its worker's pid to ``<marks>/seed<k>.pid`` once it holds its run folder's
#: lock, then waits until ``<marks>/killed`` exists before it trains.
KILL_WRAPPER = """
import os, sys, time
from pathlib import Path
import ndclf.rl.train as train_module
MARKS = Path(os.environ["KILL_MARKS"])
_train = train_module.train
def _held(prepared, *args, **kwargs):
    (MARKS / f"seed{prepared.cfg.rl.seed}.pid").write_text(str(os.getpid()))
    deadline = time.monotonic() + 240
    while not (MARKS / "killed").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return _train(prepared, *args, **kwargs)
train_module.train = _held
if __name__ == "__main__":
    from ndclf.cli import main
    sys.exit(main(sys.argv[1:]))
"""


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not pred():
        time.sleep(0.1)
    return pred()


def test_a_killed_worker_loses_only_its_run_which_is_started_again(tmp_path):
    data = {"experiment": "kill", "system": "dubins", "output_dir": str(tmp_path / "out"),
            "rl": tiny_rl(tmp_path),
            "study": {"seeds": 2, "bootstrap_reps": 20, "workers": 2,
                      "results_dir": str(tmp_path / "res"),
                      "criterion": {"metric": "success_rate", "threshold": 0.0},
                      "variants": [{"name": "none"}]}}
    cfg = write_yaml(tmp_path / "kill.yaml", data)
    (tmp_path / "kill_study.py").write_text(KILL_WRAPPER)
    marks = tmp_path / "marks"
    marks.mkdir()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "KILL_MARKS": str(marks)}
    with open(tmp_path / "out.txt", "w") as out:
        driver = subprocess.Popen([sys.executable, str(tmp_path / "kill_study.py"), "study",
                                   str(cfg), "--no-plots", "--no-progress"], cwd=tmp_path,
                                  env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            pids = [marks / "seed0.pid", marks / "seed1.pid"]
            assert _wait(lambda: all(p.is_file() for p in pids), 240), \
                (tmp_path / "out.txt").read_text()
            victim = int(pids[0].read_text())
            os.kill(victim, signal.SIGKILL)  # seed 0's worker, holding its run folder's lock
            time.sleep(1.0)
            (marks / "killed").write_text("")  # now both go on (seed 0 once started again)
            driver.wait(timeout=300)
        finally:
            if driver.poll() is None:
                driver.kill()
                driver.wait()
    text = (tmp_path / "out.txt").read_text()
    assert driver.returncode == 0, text
    assert "FAILED" not in text, text
    assert f"worker process {victim} died (killed by SIGKILL)" in text and "queued again" in text
    for seed in (0, 1):
        assert (tmp_path / "res" / "runs" / "none" / f"seed{seed}.json").is_file(), text
