"""Exploration: is the drone task learnable by unshaped SAC? python explore/run.py NAME k=v ..."""
import json, sys, time, os
os.environ["OMP_NUM_THREADS"] = "1"
from ndclf.config import load_config
from ndclf.rl.train import train
name, overrides = sys.argv[1], sys.argv[2:]
base = ["rl.shaping=none", "rl.progress=false", f"rl.log_dir=/tmp/exp/runs_{name}"]
cfg = load_config(sys.argv[0].replace("explore/run.py", "configs/drone.yaml"), base + overrides)
t = time.time()
res = train(cfg)
out = {"name": name, "overrides": overrides, "wall": time.time() - t, "evals": res.evals}
open(f"/tmp/exp/explore/{name}.json", "w").write(json.dumps(out, indent=1))
print(name, [(e["frames"], round(e["success_rate"], 2), round(e["mean_return"], 1)) for e in res.evals])
