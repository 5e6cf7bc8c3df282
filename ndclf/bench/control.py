"""``ndclf bench control``: controller throughput (state-steps/s) against the env step alone.

At batch B (default 4096) and one thread, times one closed-loop step of the drone (or the
config's system): W and ∇W from the shipped DCLF, the CLF-QP (or greedy) control, and the env's
RK4 transition (``ControlTask.integrate``), against the anchor measured in the same run: the
transition alone with a constant control. Prints best and median of the rounds; target
≥ 1e5 state-steps/s for the drone at B = 4096.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path


def add_arguments(parser) -> None:
    """Arguments of ``ndclf bench control``."""
    parser.add_argument("--config", default="configs/drone.yaml", help="experiment config")
    parser.add_argument("--batch", type=int, default=4096, help="states per step (default 4096)")
    parser.add_argument("--steps", type=int, default=50, help="steps per round (default 50)")
    parser.add_argument("--rounds", type=int, default=5, help="rounds (default 5)")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the figures here")


def _rate(fn, batch: int, steps: int, rounds: int) -> tuple[float, float]:
    fn()  # warm-up
    rates = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(steps):
            fn()
        rates.append(batch * steps / (time.perf_counter() - t))
    return max(rates), statistics.median(rates)


def main(args) -> int:
    """Entry point of ``ndclf bench control``."""
    import torch

    from ndclf.config import load_config
    from ndclf.control import clf_qp_control, equilibrium_control, greedy_control
    from ndclf.neural import load_dclf
    from ndclf.rl.envs import make_env

    from ndclf.commands.control import _writable
    from ndclf.config import ConfigError
    from ndclf.files import atomic_write_text
    if args.json:  # checked before the work, as `ndclf control --json` does
        try:
            _writable(Path(args.json), "--json")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    for flag in ("batch", "steps", "rounds"):
        if getattr(args, flag) < 1:
            raise ConfigError(f"--{flag} must be an integer >= 1, got {getattr(args, flag)}")
    torch.set_num_threads(1)
    cfg = load_config(args.config)
    env = make_env(cfg.system, 1, cfg.env_settings, seed=0)
    task, system = env.task, env.task.system
    W = load_dclf(cfg.checkpoint_path)
    gamma = min(float(e["gamma"]) for e in W.metadata["subsystems"])
    x0 = task.sample_initial_states(args.batch, torch.Generator().manual_seed(0))
    u_ref = equilibrium_control(system).float()
    state = {"x": x0.clone()}

    def anchor():
        state["x"] = task.integrate(state["x"], u_ref.expand(args.batch, -1))

    def qp():
        x = state["x"]
        state["x"] = task.integrate(x, clf_qp_control(W, system, x, gamma=gamma, u_ref=u_ref))

    def greedy():
        x = state["x"]
        state["x"] = task.integrate(x, greedy_control(W, system, x))

    figures = {"system": cfg.system, "batch": args.batch, "threads": 1}
    for name, fn in (("env_step", anchor), ("qp_closed_loop", qp), ("greedy_closed_loop", greedy)):
        state["x"] = x0.clone()
        best, median = _rate(fn, args.batch, args.steps, args.rounds)
        figures[name] = {"best": best, "median": median}
    for name in ("qp_closed_loop", "greedy_closed_loop"):
        figures[name]["ratio_to_env_step"] = figures[name]["median"] / figures["env_step"]["median"]
    print(f"{cfg.system}, batch {args.batch}, one thread: state-steps/s (best / median)")
    for name in ("env_step", "qp_closed_loop", "greedy_closed_loop"):
        f = figures[name]
        ratio = f" ({f['ratio_to_env_step']:.3f} x env step)" if "ratio_to_env_step" in f else ""
        print(f"  {name:<20} {f['best']:.3e} / {f['median']:.3e}{ratio}")
    if args.json:
        from ndclf.provenance import provenance
        atomic_write_text(args.json, json.dumps({**figures, "provenance": provenance()}, indent=1))
    return 0
