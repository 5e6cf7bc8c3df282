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


def _missing(results: Path, system: str, variant: str, seed: int) -> str | None:
    """Why ``results/<system>/runs/<variant>/seed<seed>.json`` cannot be read, naming what
    exists instead (None: it is there)."""
    def listing(folder: Path, pattern: str, strip: str = "") -> str:
        names = sorted(p.name[len(strip):].removesuffix(".json") for p in folder.glob(pattern))
        return ", ".join(names) or "(none)"
    runs = results / system / "runs"
    if not runs.is_dir():
        return (f"no study records for system {system!r} (no folder {runs}); recorded systems: "
                f"{', '.join(sorted(p.parent.name for p in results.glob('*/runs'))) or '(none)'}")
    if not (runs / variant).is_dir():
        return f"system {system!r} has no variant {variant!r}; recorded: {listing(runs, '*')}"
    if not (runs / variant / f"seed{seed}.json").is_file():
        return (f"variant {system}/{variant} has no record of seed {seed}; recorded seeds: "
                f"{listing(runs / variant, 'seed*.json', 'seed')}")
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("system")
    parser.add_argument("variant")
    parser.add_argument("seed", type=int)
    parser.add_argument("--frames", type=int, default=None,
                        help="train only this many frames and compare the curve's prefix")
    parser.add_argument("--out", default="/tmp/ndclf-rerun", help="run folders go below it")
    args = parser.parse_args(argv)

    if args.frames is not None and args.frames < 1:
        parser.error(f"--frames must be an integer >= 1 (frames to train and compare), got "
                     f"{args.frames}")
    folder = Path("results") / args.system / "runs" / args.variant
    missing = _missing(Path("results"), args.system, args.variant, args.seed)
    if missing:
        print(f"rerun_row: {missing}", file=sys.stderr)
        return 2
    record = json.loads((folder / f"seed{args.seed}.json").read_text())
    out = Path(args.out) / args.system / args.variant / f"seed{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    config = out / "config.yaml"
    config.write_text(yaml.safe_dump(record["config"], sort_keys=False))
    sets = ["--set", f"rl.log_dir={out / 'runs'}", "--set", "rl.progress=false"]
    if args.frames is not None:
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
