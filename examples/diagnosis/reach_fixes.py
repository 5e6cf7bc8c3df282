"""The fixes of the decomposed reach potential's plateau, on the tuning seeds (issue 22).

Reads the committed study records ``results/<system>/runs/<variant>/seed<k>.csv`` of the given
variants on the same seeds (default: Dubins, seeds 0-2: the reach shaping at 0.9 and 0.99, with
the smooth maximum at both, with the greedy guide, with a fading β; the paper's DCLF at 0.99 with
and without a fading β; the guide alone; the unshaped runs at 0.9 and 0.99, the tuned baseline
being 0.99), and

* prints one markdown row per variant: steps to the criterion per seed ("never": not within the
  budget), their mean (a seed that never met it counted at the budget, marked "≥"), final and
  best success rate (means over seeds);
* writes ``--png``: the success-rate curves (IQM over the seeds with 95% bootstrap bands, as
  ``ndclf study`` draws them) of those variants on env steps.

A variant missing a seed's record is refused by name (nothing is written), so the figure never
mixes seed sets. Usage::

    python examples/diagnosis/reach_fixes.py --png results/dubins/reach_fixes.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import Optional

from ndclf.study.plots import plot_curves
from ndclf.study.stats import first_reaching

VARIANTS = ["sac-reach-g0.9", "sac-reach-smoothmax-g0.9", "sac-none-g0.9", "sac-reach-g0.99",
            "sac-reach-smoothmax-g0.99", "sac-reach-g0.99-guide", "sac-reach-g0.99-decay",
            "sac-dclf-g0.99", "sac-dclf-g0.99-decay", "sac-none-g0.99-guide", "sac-none-g0.99"]


def read_curve(path: Path) -> list[dict]:
    """The evaluation rows of one run's CSV, every value a float."""
    with path.open() as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def steps_to(curve: list[dict], metric: str, threshold: float) -> Optional[int]:
    """Env steps of the first evaluation with ``metric >= threshold`` (None: never), by the
    study's own rule (:func:`ndclf.study.stats.first_reaching`: older records hold float32 rates,
    18/20 as 0.8999999762, which count as 0.9)."""
    hit = first_reaching(curve, metric, threshold)
    return None if hit is None else int(hit)


def load(results: Path, system: str, variants: list[str], seeds: list[int]) -> dict:
    """``{variant: [curve per seed]}``; FileNotFoundError naming every missing record."""
    missing = [f"{v}/seed{k}" for v in variants for k in seeds
               if not (results / system / "runs" / v / f"seed{k}.csv").is_file()]
    if missing:
        raise FileNotFoundError(f"no record for {', '.join(missing)} in {results / system}")
    return {v: [read_curve(results / system / "runs" / v / f"seed{k}.csv") for k in seeds]
            for v in variants}


def rows(curves: dict, metric: str, threshold: float, budget: int) -> list[dict]:
    """One summary per variant: per-seed steps, their mean (never → budget), final and best."""
    out = []
    for name, runs in curves.items():
        steps = [steps_to(c, metric, threshold) for c in runs]
        counted = [budget if s is None else s for s in steps]
        out.append({"variant": name, "steps": steps, "mean_steps": sum(counted) / len(counted),
                    "lower_bound": any(s is None for s in steps),
                    "final": sum(c[-1][metric] for c in runs) / len(runs),
                    "best": sum(max(e[metric] for e in c) for c in runs) / len(runs)})
    return out


def markdown(table_rows: list[dict], seeds: list[int]) -> str:
    """The rows as a markdown table."""
    head = " | ".join(f"seed {k}" for k in seeds)
    lines = [f"| variant | {head} | mean steps | final success | best success |",
             "|---|" + "---|" * len(seeds) + "---|---|---|"]
    for r in table_rows:
        per = " | ".join("never" if s is None else str(s) for s in r["steps"])
        mean = ("≥ " if r["lower_bound"] else "") + f"{r['mean_steps']:.0f}"
        lines.append(f"| {r['variant']} | {per} | {mean} | {r['final']:.2f} | {r['best']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--system", default="dubins")
    parser.add_argument("--variants", nargs="+", default=VARIANTS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--metric", default="success_rate")
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--budget", type=int, default=30000, help="env steps of every run")
    parser.add_argument("--png", default=None, help="write the curves here")
    args = parser.parse_args(argv)
    curves = load(Path(args.results), args.system, args.variants, args.seeds)
    table_rows = rows(curves, args.metric, args.threshold, args.budget)
    print(markdown(table_rows, args.seeds))
    if args.png:
        plot_curves(curves, args.metric, args.threshold, "frames", Path(args.png),
                    title=f"{args.system}: the reach plateau's fixes, seeds "
                          f"{', '.join(map(str, args.seeds))}")
    return table_rows


if __name__ == "__main__":
    main()
