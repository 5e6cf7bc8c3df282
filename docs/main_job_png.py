"""Draw the README's main-job picture, docs/main_job_comparison.png, from committed records.

    python docs/main_job_png.py [--seed 0] [--frames 15000]

`ndclf run dubins` draws `runs/main_job/dubins_comparison.png` from its own two runs (the recipe,
SAC shaped by the full minimum time to reach at discount 0.99, and the tuned unshaped baseline at
0.99, one seed, 1.5e4 frames). This script draws the same picture with the same function
(`ndclf.commands.run.comparison_png`, the job's title and criterion) from the study's records of
those two variants (`results/dubins/runs/sac-reach_full-g0.99/seed<k>.csv` and
`sac-none-g0.99/seed<k>.csv`: runs of 3e4 frames with an evaluation every 1000, the same settings
otherwise), cut at ``--frames``, so that the README's picture regenerates without training.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    """Write docs/main_job_comparison.png; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="the seed of both runs (default 0)")
    parser.add_argument("--frames", type=int, default=15000,
                        help="cut the curves at this many env steps (the job's budget, 15000)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "main_job_comparison.png"))
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from ndclf.commands.run import JOBS, comparison_png, steps_to_criterion

    runs = ROOT / "results" / "dubins" / "runs"
    curves, steps = {}, {}
    for label, variant in (("recipe", "sac-reach_full-g0.99"), ("baseline", "sac-none-g0.99")):
        steps[label], rows = steps_to_criterion(runs / variant / f"seed{args.seed}.csv",
                                                "success_rate", 0.9)
        curves[label] = [r for r in rows if r["frames"] <= args.frames]
    title = f"dubins: {JOBS['dubins'].note} (study records, seed {args.seed})"
    comparison_png(curves, "success_rate", 0.9, Path(args.out), title)
    for label, s in steps.items():
        print(f"{label}: steps to success_rate >= 0.9: {s}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
