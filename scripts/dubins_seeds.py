"""Dubins, shaped against unshaped SAC over several seeds: raw curves and a summary.

Usage (from the repository root)::

    python scripts/dubins_seeds.py --seeds 0 1 2 3 4 --frames 12000 --eval-every 1000 \
        --out outputs/dubins_seeds [--variants dclf:0.9 none:0.99] [--set rl.beta=50]

Each variant is ``<shaping>:<gamma>``; everything else comes from ``configs/dubins.yaml`` (plus
``--set``), so baseline and shaped runs differ only in shaping and discount. Writes
``<out>/curves.csv`` (variant, seed, frames, every evaluation metric), ``<out>/curves.json`` (the
same, nested) and ``<out>/summary.json`` + a printed table: per variant, the seeds whose success
rate reached ``--threshold`` (default 0.9) within the budget, the first frame it did, and the mean
and min final success rate. Runs go to ``<out>/runs``; a finished run is reused (resumed) if its
checkpoint is complete.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def grid_potential(cfg):
    """W(x) = Σ_i V_i(x[:, states_i]) from the solved grids ``<grid_dir>/<subsystem>.pt``.

    Used for ``dclf_grid`` when no fitted checkpoint (``dclf.json``) exists yet; with one it is the
    same function ``ndclf.neural.load_grid_dclf`` builds (sum combination).
    """
    import torch

    from ndclf.grid_solver.value_grid import ValueGrid
    from ndclf.systems import get_system

    system = get_system(cfg.system)
    parts = []
    for sub in cfg.subsystems:
        states = list(system.subsystem_spec(sub.name).states)
        parts.append((states, ValueGrid.load(Path(cfg.grid_dir) / f"{sub.name}.pt")))

    def W(x):
        return sum(g(x[:, idx].double()) for idx, g in parts).to(torch.float32)
    return W


def run_variant(config: str, shaping: str, gamma: float, seed: int, args) -> list[dict]:
    """Train one (variant, seed) run and return its evaluation curve."""
    from ndclf.commands.train import prepare
    from ndclf.config import load_config
    from ndclf.rl.checkpoint import has_checkpoint, load_checkpoint
    from ndclf.rl.train import run_dir_for, train

    overrides = [f"rl.shaping={shaping}", f"rl.gamma={gamma}", f"rl.seed={seed}",
                 f"rl.frames={args.frames}", f"rl.eval_every={args.eval_every}",
                 f"rl.checkpoint_every={args.frames}", f"rl.log_dir={args.out / 'runs'}",
                 f"rl.progress={'true' if args.progress else 'false'}"] + list(args.overrides)
    cfg = load_config(config, overrides)
    run_dir = run_dir_for(cfg)
    curve_file = run_dir / "evals.json"
    if curve_file.is_file() and has_checkpoint(run_dir) and \
            load_checkpoint(run_dir)["frames"] >= args.frames:
        return json.loads(curve_file.read_text())
    potential = None
    if shaping == "dclf_grid" and not (Path(cfg.checkpoint_path) / "dclf.json").is_file():
        from ndclf.config import save_resolved
        from ndclf.rl.train import preflight
        potential = grid_potential(cfg)
        preflight(cfg, check_source=False)
        save_resolved(cfg, run_dir / "config.yaml")
    else:
        prepare(cfg)
    result = train(cfg, potential=potential)
    _atomic_write(curve_file, json.dumps(result.evals))
    return result.evals


def summarize(curves: dict, threshold: float, budget: int) -> dict:
    """Per variant: seeds reaching ``threshold`` success within ``budget`` frames, and stats."""
    out = {}
    for variant, per_seed in curves.items():
        first, final = {}, {}
        for seed, evals in per_seed.items():
            hits = [e["frames"] for e in evals
                    if e["success_rate"] >= threshold and e["frames"] <= budget]
            first[seed] = hits[0] if hits else None
            final[seed] = evals[-1]["success_rate"] if evals else None
        finals = [v for v in final.values() if v is not None]
        out[variant] = {
            "seeds": len(per_seed),
            "seeds_reaching_threshold": sum(v is not None for v in first.values()),
            "first_frames_reaching_threshold": first,
            "final_success_rate": final,
            "mean_final_success_rate": sum(finals) / len(finals) if finals else None,
            "min_final_success_rate": min(finals) if finals else None,
        }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/dubins.yaml")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--variants", nargs="+", default=["dclf:0.9", "none:0.99"],
                        help="<shaping>:<gamma> pairs (shaping: none|dclf|dclf_grid|clvf)")
    parser.add_argument("--frames", type=int, default=12_000)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--out", type=Path, default=Path("outputs/dubins_seeds"))
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="config override shared by every run")
    parser.add_argument("--progress", action="store_true", help="show each run's progress bar")
    args = parser.parse_args(argv)

    variants = []
    for v in args.variants:
        shaping, _, gamma = v.partition(":")
        if not gamma:
            parser.error(f"variant {v!r} must look like <shaping>:<gamma>")
        variants.append((shaping, float(gamma)))
    args.out.mkdir(parents=True, exist_ok=True)
    curves: dict = {}
    rows = []
    for seed in args.seeds:
        for shaping, gamma in variants:
            name = f"{shaping}:{gamma}"
            print(f"[{name} seed {seed}] training {args.frames} frames", file=sys.stderr)
            evals = run_variant(args.config, shaping, gamma, seed, args)
            curves.setdefault(name, {})[str(seed)] = evals
            for e in evals:
                rows.append({"variant": name, "seed": seed, **e})
            last = evals[-1]
            print(f"[{name} seed {seed}] final success_rate={last['success_rate']:.3f} "
                  f"mean_return={last['mean_return']:.3f}", file=sys.stderr)
            # rewrite the raw files after every run so a killed experiment keeps its data
            _atomic_write(args.out / "curves.json", json.dumps(curves, indent=1))
            if rows:
                tmp = args.out / "curves.csv.tmp"
                with tmp.open("w", newline="") as f:
                    w = csv.DictWriter(f, fieldnames=list(rows[0]))
                    w.writeheader()
                    w.writerows(rows)
                os.replace(tmp, args.out / "curves.csv")
    summary = summarize(curves, args.threshold, args.frames)
    summary["settings"] = {"frames": args.frames, "eval_every": args.eval_every,
                           "threshold": args.threshold, "seeds": args.seeds,
                           "overrides": args.overrides, "config": args.config}
    _atomic_write(args.out / "summary.json", json.dumps(summary, indent=2))
    print(f"{'variant':<16} {'seeds >= thr':>12} {'mean final':>10} {'min final':>10}  first frames")
    for name in curves:
        s = summary[name]
        print(f"{name:<16} {s['seeds_reaching_threshold']:>5}/{s['seeds']:<6} "
              f"{s['mean_final_success_rate']:>10.3f} {s['min_final_success_rate']:>10.3f}  "
              f"{s['first_frames_reaching_threshold']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
