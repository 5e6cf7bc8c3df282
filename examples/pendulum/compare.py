"""Shaped vs unshaped SAC on Gymnasium's real Pendulum-v1 (see README.md for the command).

Both arms: identical SAC settings, seeds, budget and evaluation; only ``rl.shaping`` differs.
The env is :func:`ndclf.rl.make_state_env` (GymEnv + the observation -> (θ, ω) map + actions in
[-1, 1]); for the shaped arm ``ndclf.rl.train`` appends ``DCLFShaping(W, β, ...)`` to it, which is
exactly the env :func:`ndclf.rl.make_shaped_env` builds. W is the network fitted by ``ndclf fit``
(``checkpoints/``). Pendulum-v1 never terminates (200-step time limit), so no success_fn is given;
the score is the env's own return (evaluation: 10 deterministic episodes per point).

Writes ``results.json`` beside this file (per arm, seed and evaluation point) and one run folder
per seed under ``runs/pendulum-example/`` (TensorBoard, checkpoint, resolved config).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from pendulum import observation_to_state  # noqa: E402

from ndclf.config import load_config, save_resolved  # noqa: E402
from ndclf.neural import load_dclf  # noqa: E402
from ndclf.rl import make_state_env  # noqa: E402
from ndclf.rl.run import prepare, run_dir_for  # noqa: E402
from ndclf.rl.train import train  # noqa: E402

ENV_ID = "Pendulum-v1"


def run(shaping: str, seed: int, frames: int, extra: list[str]) -> dict:
    overrides = [f"rl.shaping={shaping}", f"rl.seed={seed}", f"rl.frames={frames}",
                 "rl.progress=false", "experiment=pendulum-example"] + extra
    cfg = load_config(HERE / "pendulum.yaml", overrides)
    W = load_dclf(HERE / "checkpoints") if shaping != "none" else None

    def factory(num_envs: int, env_seed: int):
        return make_state_env(ENV_ID, state_fn=observation_to_state, scale_actions=True,
                              seed=env_seed)

    save_resolved(cfg, run_dir_for(cfg) / "config.yaml")
    start = time.perf_counter()
    result = train(prepare(cfg, env_factory=factory, potential=W, check_folder=False))
    return {"shaping": shaping, "seed": seed, "frames": result.frames,
            "wall_s": time.perf_counter() - start, "evals": result.evals}


def main() -> int:
    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=12_000)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--out", default=str(HERE / "results.json"))
    args = parser.parse_args()
    rows = []
    for seed in range(args.seeds):
        for shaping in ("none", "dclf"):
            row = run(shaping, seed, args.frames, args.overrides)
            last = row["evals"][-1]
            print(f"{shaping:5s} seed {seed}: final mean_return {last['mean_return']:.1f} "
                  f"({row['wall_s']:.0f} s)", flush=True)
            rows.append(row)
            Path(args.out).write_text(json.dumps({"runs": rows}, indent=1))
    for shaping in ("none", "dclf"):
        finals = [r["evals"][-1]["mean_return"] for r in rows if r["shaping"] == shaping]
        print(f"{shaping:5s}: final mean_return {np.mean(finals):.1f} ± {np.std(finals):.1f} "
              f"over {len(finals)} seeds")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
