"""Re-run a committed study run at its recorded seed and compare its evaluations bit for bit.

    python examples/diagnosis/rerun_row.py SYSTEM VARIANT SEED [--frames N] [--out DIR]

Reads ``results/<SYSTEM>/runs/<VARIANT>/seed<SEED>.json`` (the run's resolved config), trains
that config again with ``ndclf train`` into ``--out`` (default ``/tmp/ndclf-rerun``), and compares
every column of ``evals.csv`` but ``wall_time`` with the committed ``seed<SEED>.csv``. With
``--frames N`` only the first N frames are trained and the curve's prefix is compared: no update
or schedule depends on the budget (SAC/PPO updates and β schedules go by frames so far). Prints
one JSON line ``{"run", "frames", "evaluations_compared", "identical"}`` and exits 1 when the
curves differ. Issue 24 used it to show that the refactor left committed rows unchanged.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import yaml


def _rows(path: Path, frames: int | None) -> list[dict]:
    """The evaluation rows of ``path`` up to ``frames``, without ``wall_time``."""
    rows = list(csv.DictReader(path.open()))
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows
            if frames is None or int(r["frames"]) <= frames]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("system")
    parser.add_argument("variant")
    parser.add_argument("seed", type=int)
    parser.add_argument("--frames", type=int, default=None,
                        help="train only this many frames and compare the curve's prefix")
    parser.add_argument("--out", default="/tmp/ndclf-rerun", help="run folders go below it")
    args = parser.parse_args(argv)

    folder = Path("results") / args.system / "runs" / args.variant
    record = json.loads((folder / f"seed{args.seed}.json").read_text())
    out = Path(args.out) / args.system / args.variant / f"seed{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    config = out / "config.yaml"
    config.write_text(yaml.safe_dump(record["config"], sort_keys=False))
    sets = ["--set", f"rl.log_dir={out / 'runs'}", "--set", "rl.progress=false"]
    if args.frames:
        sets += ["--set", f"rl.frames={args.frames}"]
    done = subprocess.run([sys.executable, "-m", "ndclf", "train", str(config), "--overwrite",
                           *sets], capture_output=True, text=True)
    if done.returncode:
        print(done.stderr[-2000:], file=sys.stderr)
        return done.returncode
    new = _rows(next((out / "runs").rglob("evals.csv")), None)
    old = _rows(folder / f"seed{args.seed}.csv", args.frames)
    same = new == old
    print(json.dumps({"run": f"{args.system}/{args.variant}/seed{args.seed}",
                      "frames": args.frames or int(old[-1]["frames"]),
                      "evaluations_compared": len(old), "identical": same}))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
