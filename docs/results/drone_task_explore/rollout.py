"""Where do a trained drone policy's episodes end? (diagnosis for the exploration runs)

    python docs/results/drone_task_explore/rollout.py RUN_DIR key=value ...   (repository root)

RUN_DIR is a run folder with a checkpoint (``runs/drone_explore_NAME/drone/sac-none-seed0``); the
overrides are the run's env overrides (``rl.env.dt=…``). Rolls the deterministic policy out from
200 seeded starts and prints the mean |x|, |y|, z, speed and tilt where the episodes end.
"""
import sys

import torch

from ndclf.config import load_config
from ndclf.rl.checkpoint import load_checkpoint
from ndclf.rl.envs import make_env
from ndclf.rl.sac import SACAgent

torch.set_num_threads(1)
run_dir, overrides = sys.argv[1], sys.argv[2:]
cfg = load_config("configs/drone.yaml", overrides)
n = 200
env = make_env("drone", n, cfg.rl.env, seed=7)
agent = SACAgent(10, 3, cfg.rl.sac, cfg.rl.gamma)
agent.load_training_state(load_checkpoint(run_dir)["agent"])
td = env.reset()
done = torch.zeros(n, dtype=torch.bool)
last = td["state"].clone()
success = torch.zeros(n, dtype=torch.bool)
for _ in range(env.task.max_steps):
    with torch.no_grad():
        td["action"] = agent.act(td["observation"], deterministic=True)
    nxt = env.step(td)["next"]
    last = torch.where(done[:, None], last, nxt["state"])
    success |= ~done & nxt["success"][:, 0]
    done |= nxt["done"][:, 0]
    td = nxt
figures = {"|x|": last[:, 0].abs().mean(), "|y|": last[:, 1].abs().mean(), "z": last[:, 2].mean(),
           "speed": last[:, 3:6].norm(dim=-1).mean(), "tilt": last[:, 6:8].abs().mean(),
           "success": success.float().mean()}
print("episode ends, means over", n, "starts:",
      ", ".join(f"{k} {float(v):.3f}" for k, v in figures.items()))
