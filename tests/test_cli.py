"""The command line is reachable as ``python -m ndclf`` as well as the ``ndclf`` script."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_python_m_ndclf_runs_the_cli_and_passes_its_exit_code():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    ok = subprocess.run([sys.executable, "-m", "ndclf", "--help"], capture_output=True,
                        text=True, env=env, cwd=ROOT)
    assert ok.returncode == 0 and "study" in ok.stdout and "usage: ndclf" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "ndclf", "train", "no/such/config.yaml"],
                         capture_output=True, text=True, env=env, cwd=ROOT)
    assert bad.returncode != 0 and "no/such/config.yaml" in bad.stderr
