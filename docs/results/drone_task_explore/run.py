"""Exploration: is the drone task learnable by unshaped SAC?

    python docs/results/drone_task_explore/run.py NAME key=value ...   (from the repository root)

Writes NAME.json (the overrides, wall time and every evaluation record) beside this file.
"""
import json
import os
import sys
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"
from ndclf.config import load_config  # noqa: E402
from ndclf.rl.train import train  # noqa: E402

HERE = Path(__file__).resolve().parent
name, overrides = sys.argv[1], sys.argv[2:]
base = ["rl.shaping=none", "rl.progress=false", f"rl.log_dir=runs/drone_explore_{name}"]
cfg = load_config("configs/drone.yaml", base + overrides)
start = time.time()
res = train(cfg)
out = {"name": name, "overrides": overrides, "wall": time.time() - start, "evals": res.evals}
(HERE / f"{name}.json").write_text(json.dumps(out, indent=1))
print(name, [(e["frames"], round(e["success_rate"], 2), round(e["mean_return"], 1))
             for e in res.evals])
