"""Stopping a study stops its runs: no worker trains on, unrecorded, after its driver is gone.

Each test starts ``ndclf study`` on a one-run study far too long to finish, waits for the worker
to take its run folder's lock (which holds the worker's pid), stops the driver, and checks that
the worker process ends within seconds.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ndclf.rl import run_folder

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def _long_study(root: Path) -> Path:
    data = {
        "experiment": "stop", "system": "dubins",
        "checkpoint_dir": str(REPO / "checkpoints" / "dubins"),
        "output_dir": str(root / "outputs"),
        "rl": {"algo": "sac", "shaping": "none", "frames": 10_000_000, "num_envs": 2,
               "eval_every": 1_000_000, "eval_episodes": 2, "checkpoint_every": 1_000_000,
               "log_dir": str(root / "runs"), "env": {"max_steps": 40},
               "sac": {"hidden": [16], "batch_size": 16, "buffer_size": 500,
                       "frames_per_batch": 40, "init_random_frames": 40}},
        "study": {"seeds": 2, "results_dir": str(root / "res"),
                  "criterion": {"metric": "success_rate", "threshold": 0.9},
                  "variants": [{"name": "none", "overrides": {"rl.gamma": 0.9}}]}}
    path = root / "stop.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.2)
    return pred()


def _start(root: Path):
    """Start the study; return (driver process, worker pid, lock path of the second seed)."""
    cfg = _long_study(root)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    # output to files, not pipes: a surviving worker would hold a pipe open and block the reader
    with open(root / "out.txt", "w") as out, open(root / "err.txt", "w") as err:
        driver = subprocess.Popen([sys.executable, "-m", "ndclf", "study", str(cfg), "--workers",
                                   "1", "--no-plots", "--no-progress"], cwd=root, env=env,
                                  stdout=out, stderr=err)
    locks = root / "runs" / "study" / "none" / "stop"
    first, second = locks / "sac-none-seed0.lock", locks / "sac-none-seed1.lock"
    try:
        assert _wait(lambda: first.is_file() and first.read_text().strip(), 120), \
            "the worker never took its run lock"
        pid = int(first.read_text().split()[0])
        assert pid != driver.pid and run_folder._alive(pid)
    except BaseException:
        driver.kill()
        raise
    return driver, pid, second


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_signalled_study_stops_its_worker_and_says_how_to_continue(tmp_path, sig, code):
    driver, worker, second_lock = _start(tmp_path)
    driver.send_signal(sig)
    try:
        try:
            driver.wait(timeout=60)
        except subprocess.TimeoutExpired:
            driver.kill()
            pytest.fail("the driver did not exit after the signal (it waited for its running run)")
        err = (tmp_path / "err.txt").read_text()
        assert driver.returncode == code, err[-2000:]
        assert f"stopped by {sig.name}" in err and "0 of 2 runs recorded" in err
        assert _wait(lambda: not run_folder._alive(worker), 15), \
            "the worker trains on after the stop"
        time.sleep(1.0)
        assert not second_lock.exists(), "a queued run started after the stop"
    finally:
        if run_folder._alive(worker):
            os.kill(worker, signal.SIGKILL)


def test_worker_ends_itself_when_its_driver_is_killed(tmp_path):
    driver, worker, second_lock = _start(tmp_path)
    driver.kill()  # SIGKILL: no handler runs in the driver
    try:
        driver.wait(timeout=30)
        assert _wait(lambda: not run_folder._alive(worker), 15), \
            "an orphaned worker trains on unrecorded"
        assert not second_lock.exists()
    finally:
        if run_folder._alive(worker):
            os.kill(worker, signal.SIGKILL)
