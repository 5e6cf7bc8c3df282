"""``ndclf bench env``: batched environment throughput against a Gymnasium env stepped in Python.

For each of the Dubins car and the drone it measures, in state-steps per second (one state-step =
one copy advanced by one dt), under ``torch.no_grad`` in float32:

* ``raw_step``: the batched env's ``_step`` (the MDP transition and the output TensorDict), batch
  ``--batch`` (default 4096);
* ``env_step``: TorchRL's public ``env.step`` (adds the spec bookkeeping) at the same batch;
* ``collector_step``: ``env.step_and_maybe_reset`` (what collectors call: ``env.step``,
  ``step_mdp`` and the masked auto-reset of finished copies, which at batch 4096 runs on almost
  every step);
* optionally (``--compile``) both again with the transition under ``torch.compile``;
* the anchor, ``numpy_single``: the same task written the ordinary way a Gymnasium env is
  written, one state in numpy float64 stepped in Python (:mod:`ndclf.bench.numpy_envs`, checked
  against the torch task in tests), in a Python loop with resets, as Stable-Baselines3 or CleanRL
  would use it without vectorization;
* ``gym_single``: the registered Gymnasium env (``ndclf/Dubins-v0``, ``ndclf/Drone-v0``: the
  torch task code at batch 1) stepped the same way (kept for comparison with earlier figures);
* for context only, Gymnasium's own numpy ``Pendulum-v1`` stepped the same way.

Ratios are against ``numpy_single`` (``ratio_to_numpy_single``) and ``gym_single``
(``ratio_to_gym_single``), measured in the same run. Targets (issue 3): ≥ 1e6 state-steps/s and
≥ 10x the single env, judged on ``env_step`` (eager, or compiled with ``--compile``) against
``numpy_single``; the verdict is printed, not asserted. Each figure is the
median of ``--repeats`` timed blocks after a warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

TARGET_RATE = 1e6
TARGET_RATIO = 10.0
GYM_IDS = {"dubins": "ndclf/Dubins-v0", "drone": "ndclf/Drone-v0"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``ndclf bench env``."""
    parser.add_argument("--envs", nargs="+", default=["dubins", "drone"], choices=list(GYM_IDS),
                        help="which batched envs to measure")
    parser.add_argument("--batch", type=int, default=4096, help="copies per batched env")
    parser.add_argument("--steps", type=int, default=50, help="batched steps per timed block")
    parser.add_argument("--gym-steps", type=int, default=2000,
                        help="single-env steps per timed block")
    parser.add_argument("--repeats", type=int, default=5, help="timed blocks (median reported)")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--compile", action="store_true",
                        help="also measure the torch.compile'd transition (compiles 15-60 s)")
    parser.add_argument("--json", metavar="PATH", help="write the figures to this JSON file")


def _median_rate(block, count: int, repeats: int) -> float:
    """Median over ``repeats`` calls of ``block()`` of ``count / seconds``."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        block()
        rates.append(count / (time.perf_counter() - t0))
    return statistics.median(rates)


def _batched_rates(name: str, batch: int, steps: int, repeats: int, compile: bool) -> dict:
    import torch

    from ndclf.rl.envs import make_env

    env = make_env(name, batch, seed=0, compile=compile)
    g = torch.Generator().manual_seed(0)
    actions = 2 * torch.rand(steps, batch, env.system.control_dim, generator=g) - 1
    out = {}
    with torch.no_grad():
        td = env.reset()

        def raw():
            for k in range(steps):
                td.set("action", actions[k])
                env._step(td)

        def step():
            for k in range(steps):
                td.set("action", actions[k])
                env.step(td)

        def collect():
            nonlocal td
            for k in range(steps):
                td.set("action", actions[k])
                _, td = env.step_and_maybe_reset(td)

        raw()  # warm-up (and, with compile, the compilation)
        step()
        collect()
        if compile:  # the compiled transition must agree with the eager one
            ref = env.task.step(td["state"], actions[0], td["episode_step"])
            got = env._transition(td["state"], actions[0], td["episode_step"])
            out["max_abs_diff_vs_eager"] = max(
                float((ref[k].float() - got[k].float()).abs().max()) for k in ref)
        out["raw_step"] = _median_rate(raw, steps * batch, repeats)
        out["env_step"] = _median_rate(step, steps * batch, repeats)
        out["collector_step"] = _median_rate(collect, steps * batch, repeats)
    return out


def _gym_rate(env_id: str, steps: int, repeats: int) -> float:
    import gymnasium as gym

    import ndclf.rl.gym_envs  # noqa: F401  (registers the ids)

    return _single_env_rate(gym.make(env_id), steps, repeats)


def _numpy_rate(name: str, steps: int, repeats: int) -> float:
    from ndclf.bench.numpy_envs import NumpyTaskEnv

    return _single_env_rate(NumpyTaskEnv(name), steps, repeats)


def _single_env_rate(env, steps: int, repeats: int) -> float:
    """Steps per second of a single Gymnasium-style env stepped in Python with seeded uniform
    random actions, resetting at the end of each episode (one warm-up block first)."""
    import numpy as np

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32)
    env.reset(seed=0)

    def block():
        for k in range(steps):
            _, _, terminated, truncated, _ = env.step(actions[k])
            if terminated or truncated:
                env.reset()

    block()
    return _median_rate(block, steps, repeats)


def main(args) -> int:
    """Run the benchmark, print a table (and write ``--json``); returns 0."""
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import torch

    torch.set_num_threads(args.threads)
    for field in ("batch", "steps", "gym_steps", "repeats", "threads"):
        if getattr(args, field) < 1:
            raise SystemExit(f"ndclf bench env: --{field.replace('_', '-')} must be >= 1")
    results = {"batch": args.batch, "threads": args.threads, "dtype": "float32",
               "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
               "targets": {"state_steps_per_s": TARGET_RATE, "ratio_to_gym_single": TARGET_RATIO,
                           "ratio_to_numpy_single": TARGET_RATIO},
               "envs": {}}
    pendulum = _gym_rate("Pendulum-v1", args.gym_steps, args.repeats)
    results["context_gymnasium_pendulum_v1_steps_per_s"] = pendulum
    print(f"ndclf bench env: batch {args.batch}, float32, {args.threads} thread(s), "
          f"median of {args.repeats}")
    print(f"{'env':8s} {'measure':22s} {'state-steps/s':>14s} {'x numpy_single':>15s} "
          f"{'x gym_single':>13s}")
    anchors = ("gym_single", "numpy_single")
    for name in args.envs:
        gym_rate = _gym_rate(GYM_IDS[name], args.gym_steps, args.repeats)
        numpy_rate = _numpy_rate(name, args.gym_steps, args.repeats)
        row = {"gym_single": gym_rate, "numpy_single": numpy_rate}
        row.update(_batched_rates(name, args.batch, args.steps, args.repeats, False))
        if args.compile:
            compiled = _batched_rates(name, args.batch, args.steps, args.repeats, True)
            diff = compiled.pop("max_abs_diff_vs_eager")
            row.update({f"compiled_{k}": v for k, v in compiled.items()})
        ratios = {k: v / gym_rate for k, v in row.items() if k not in anchors}
        np_ratios = {k: v / numpy_rate for k, v in row.items() if k not in anchors}
        best = max(row[k] for k in ("env_step", "compiled_env_step") if k in row)
        verdict = {"rate_target_met": best >= TARGET_RATE,
                   "ratio_target_met": best / numpy_rate >= TARGET_RATIO}
        results["envs"][name] = {"state_steps_per_s": row, "ratio_to_numpy_single": np_ratios,
                                 "ratio_to_gym_single": ratios, **verdict}
        if args.compile:
            results["envs"][name]["compiled_max_abs_diff_vs_eager"] = diff
            print(f"{name:8s} compiled vs eager transition: max |difference| {diff:.2e}")
        for key, value in row.items():
            r_np = "" if key in anchors else f"{np_ratios[key]:14.1f}x"
            r_gym = "" if key in anchors else f"{ratios[key]:12.1f}x"
            print(f"{name:8s} {key:22s} {value:14.3e} {r_np:>15s} {r_gym:>13s}")
        print(f"{name:8s} target env_step >= {TARGET_RATE:.0e}/s: "
              f"{'met' if verdict['rate_target_met'] else 'NOT met'}; >= {TARGET_RATIO:.0f}x "
              f"numpy_single: {'met' if verdict['ratio_target_met'] else 'NOT met'}")
    print(f"context: Gymnasium Pendulum-v1 (numpy) single env {pendulum:.3e} steps/s")
    if args.json:
        path = Path(args.json)
        from ndclf.files import atomic_write_text
        from ndclf.provenance import provenance
        atomic_write_text(path, json.dumps({**results, "provenance": provenance()}, indent=2))
        print(f"wrote {path}")
    return 0
