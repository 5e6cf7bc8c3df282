"""The fixes of the decomposed reach potential's plateau, on the tuning seeds (issue 22).

Reads the committed study records ``results/<system>/runs/<variant>/seed<k>.csv`` of the given
variants on the same seeds (default: Dubins, seeds 0-2: the reach shaping at 0.9 and 0.99, with
the smooth maximum at both, with the greedy guide, with a fading β; the paper's DCLF at 0.99 with
and without a fading β; the guide alone; the unshaped runs at 0.9 and 0.99, the tuned baseline
being 0.99), and

* prints one markdown row per variant: steps to the criterion per seed ("never": not within the
  budget), their mean (a seed that never met it counted at its run's budget, the ``rl.frames``
  of the record's JSON, marked "≥"), and the
  metric at ``--at`` steps (the early lift), at the end and at its best (means over seeds);
* writes ``--png``: the success-rate curves (IQM over the seeds with 95% bootstrap bands, as
  ``ndclf study`` draws them) of those variants on env steps.

A variant missing a seed's record is refused by name (nothing is written), so the figure never
mixes seed sets. Usage::

    python examples/diagnosis/reach_fixes.py --png results/dubins/reach_fixes.png

Any system's records work the same way, e.g. Lunar Lander's PPO rows: ``--system lunar_lander
--metric mean_return --threshold 200 --budget 1000000 --variants ppo-dclf-g0.98-b100``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Optional

from ndclf.rl.records import evals_from_csv
from ndclf.study.plots import plot_curves
from ndclf.study.stats import censored, first_reaching

VARIANTS = ["sac-reach-g0.9", "sac-reach-smoothmax-g0.9", "sac-none-g0.9", "sac-reach-g0.99",
            "sac-reach-smoothmax-g0.99", "sac-reach-g0.99-guide", "sac-reach-g0.99-decay",
            "sac-dclf-g0.99", "sac-dclf-g0.99-decay", "sac-none-g0.99-guide", "sac-none-g0.99"]


def value_at(curve: list[dict], metric: str, frames: int) -> Optional[float]:
    """``metric`` of the last evaluation at or before ``frames`` env steps (None: none yet), the
    curve read as a step function, as the study's figures draw it."""
    before = [e[metric] for e in curve if e["frames"] <= frames]
    return before[-1] if before else None


def load(results: Path, system: str, variants: list[str], seeds: list[int]) -> dict:
    """``{variant: [curve per seed]}``; FileNotFoundError naming every missing record."""
    missing = [f"{v}/seed{k}" for v in variants for k in seeds
               if not (results / system / "runs" / v / f"seed{k}.csv").is_file()]
    if missing:
        raise FileNotFoundError(f"no record for {', '.join(missing)} in {results / system}")
    return {v: [evals_from_csv((results / system / "runs" / v / f"seed{k}.csv").read_text())
                for k in seeds] for v in variants}


def budgets(results: Path, system: str, variants: list[str], seeds: list[int],
            given: Optional[int]) -> dict:
    """``{variant: [budget per seed]}``: each run's ``rl.frames`` from its record's JSON, else
    ``given`` (``--budget``). ValueError naming the record where neither says it, or where
    ``given`` differs from the record."""
    out = {}
    for v in variants:
        out[v] = []
        for k in seeds:
            path = results / system / "runs" / v / f"seed{k}.json"
            frames = (int(json.loads(path.read_text())["config"]["rl"]["frames"])
                      if path.is_file() else None)
            if frames is None and given is None:
                raise ValueError(f"{v}/seed{k}: no {path.name} to read the budget from; give "
                                 f"--budget")
            if frames is not None and given is not None and frames != given:
                raise ValueError(f"{v}/seed{k}: --budget {given} but the run's rl.frames is "
                                 f"{frames} ({path})")
            out[v].append(given if frames is None else frames)
    return out


def rows(curves: dict, metric: str, threshold: float, budget, at: int) -> list[dict]:
    """One summary per variant: per-seed steps (the study's :func:`first_reaching`, so a float32
    18/20 counts as 0.9), their mean (never → that run's budget: ``budget`` is an int for every
    run or ``{variant: [per seed]}``), and the means over seeds of the metric at ``at`` steps, at
    the end and at its best."""
    out = []
    for name, runs in curves.items():
        steps = [first_reaching(c, metric, threshold) for c in runs]
        counted = censored(steps, budget[name] if isinstance(budget, dict) else budget)
        early = [value_at(c, metric, at) for c in runs]
        out.append({"variant": name, "steps": steps, "mean_steps": sum(counted) / len(counted),
                    "lower_bound": any(s is None for s in steps),
                    "at": None if None in early else sum(early) / len(early),
                    "final": sum(c[-1][metric] for c in runs) / len(runs),
                    "best": sum(max(e[metric] for e in c) for c in runs) / len(runs)})
    return out


def markdown(table_rows: list[dict], seeds: list[int], metric: str, at: int) -> str:
    """The rows as a markdown table."""
    head = " | ".join(f"seed {k}" for k in seeds)
    lines = [f"| variant | {head} | mean steps | {metric} at {at} | final {metric} | "
             f"best {metric} |", "|---|" + "---|" * len(seeds) + "---|---|---|---|"]
    fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
    for r in table_rows:
        per = " | ".join("never" if s is None else str(s) for s in r["steps"])
        mean = ("≥ " if r["lower_bound"] else "") + f"{r['mean_steps']:.0f}"
        lines.append(f"| {r['variant']} | {per} | {mean} | {fmt(r['at'])} | {fmt(r['final'])} | "
                     f"{fmt(r['best'])} |")
    return "\n".join(lines)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--system", default="dubins")
    parser.add_argument("--variants", nargs="+", default=VARIANTS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--metric", default="success_rate")
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--budget", type=int, default=None,
                        help="env steps of every run (default: each record's rl.frames)")
    parser.add_argument("--at", type=int, default=5000,
                        help="also report the metric at this many env steps (the early lift)")
    parser.add_argument("--png", default=None, help="write the curves here")
    args = parser.parse_args(argv)
    curves = load(Path(args.results), args.system, args.variants, args.seeds)
    bounds = budgets(Path(args.results), args.system, args.variants, args.seeds, args.budget)
    table_rows = rows(curves, args.metric, args.threshold, bounds, args.at)
    print(markdown(table_rows, args.seeds, args.metric, args.at))
    if args.png:
        plot_curves(curves, args.metric, args.threshold, "frames", Path(args.png),
                    title=f"{args.system}: the reach plateau's fixes, seeds "
                          f"{', '.join(map(str, args.seeds))}")
    return table_rows


if __name__ == "__main__":
    main()
