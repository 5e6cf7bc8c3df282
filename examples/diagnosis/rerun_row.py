"""Re-run a committed study run at its recorded seed and compare it with the committed curve.

    python examples/diagnosis/rerun_row.py SYSTEM VARIANT SEED [--frames N] [--out DIR]
        [--tolerance] [--at COMMIT --at COMMIT … --json PATH --covers VARIANT:AGAINST …]

Reads ``results/<SYSTEM>/runs/<VARIANT>/seed<SEED>.json`` (the run's resolved config), trains
that config again with ``ndclf train`` into ``--out`` (default ``/tmp/ndclf-rerun``) and compares
its ``evals.csv`` (every column but ``wall_time``) with the committed ``seed<SEED>.csv``. With
``--frames N`` only the first N frames are trained and the curve's prefix is compared: no update
or schedule depends on the budget (SAC/PPO updates and β schedules go by frames so far).

Two comparisons, both printed as one JSON line ``{"run", "frames", "evaluations_compared",
"identical", "within_tolerance", "first_eval_max_rel_diff", "criterion_frames"}``:

* **bit for bit** (``identical``; the exit code without ``--tolerance``): a tool for the machine
  the row was recorded on. The floating-point results of an RL run are identical only on the
  same CPU model, BLAS and thread count: on another CPU the curves part within a few
  evaluations (measured on an AMD EPYC against the committed Dubins ``sac-dclf-g0.99`` seed 0:
  the first evaluation within 1e-5 relative, the second 3.4e-3 apart in mean_return, the third
  7.7e-3; success rates equal), so ``identical: false`` there says nothing about the code;
* **within tolerance** (``within_tolerance``; the exit code with ``--tolerance``), what holds on
  any x86-64 machine (:func:`equivalent`): the first evaluation's metrics within a relative
  :data:`RTOL` (1e-3, 100× the cross-CPU difference measured above; the first evaluation comes
  after at most one batch of updates, before chaotic training dynamics amplify rounding), and the
  frame of the first evaluation meeting the study's criterion within one evaluation of the
  committed one (both within the compared prefix, or both not). This holds where the first
  evaluation comes after few updates (Dubins: 1000 frames, one batch past
  ``init_random_frames``); where it comes after thousands (the drone's first evaluation, at
  5000 frames), runs on two CPUs have parted before it (measured: drone ``sac-none-g0.97``
  seed 0, 4% apart in mean_return, 158 vs 155 training episodes), and only the bit-for-bit
  comparison on one machine says anything.

**Equivalence of two commits** (``--at A --at B``; issue 38): the same short run at each commit,
on this machine: a detached ``git worktree`` of each commit below ``--out``, the record's config
trained there with that commit's code (``PYTHONPATH`` and working folder the worktree), and the
curves compared bit for bit with each other (``identical``: all equal), and each with the
committed row within tolerance. ``--json PATH`` writes the equivalence record (``kind:
"equivalence"``, the full commits, each curve, this machine's provenance, ``covers``: the study
comparisons it vouches for, from ``--covers VARIANT:AGAINST``, and ``--note``); a study's
report reads those in ``results/<system>/equivalence/`` (:func:`ndclf.study.results.commit_check`).
Exit code 1 when the curves differ.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
#: the relative tolerance of the first evaluation across machines (module docstring)
RTOL = 1e-3
#: columns that are not compared: wall-clock time is not a result
IGNORED = ("wall_time",)


def _rows(path: Path, frames: int | None) -> list[dict]:
    """The evaluation rows of ``path`` up to ``frames``, without ``wall_time`` (text, as
    written)."""
    rows = list(csv.DictReader(Path(path).open()))
    return [{k: v for k, v in r.items() if k not in IGNORED} for r in rows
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


def _num(v) -> float | None:
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _criterion_frames(rows: list[dict], metric: str, threshold: float) -> int | None:
    for r in rows:
        v = _num(r.get(metric))
        if v is not None and v >= threshold - 1e-6 * max(1.0, abs(threshold)):
            return int(float(r["frames"]))
    return None


def equivalent(new: list[dict], old: list[dict], *, metric: str = "success_rate",
               threshold: float = 0.9, rtol: float = RTOL) -> dict:
    """The cross-machine check of a rerun's curve ``new`` against the committed ``old`` (its
    prefix): ``{"first_eval_max_rel_diff", "first_eval_within", "criterion_frames": [new, old],
    "criterion_within_one_eval", "within_tolerance"}``.

    The first evaluation: every numeric column, relative difference ``|a − b| / max(|a|, |b|)``
    (0 where both are 0) at most ``rtol``, at the same frame count. The criterion (``metric >=
    threshold``): the first evaluation meeting it in each curve at most one evaluation
    interval apart; a curve that does not meet it counts as meeting it one interval after its
    last evaluation (so a rerun that meets it at the last compared evaluation matches a committed
    prefix that does not yet)."""
    if not new or not old:
        return {"first_eval_max_rel_diff": None, "first_eval_within": False,
                "criterion_frames": [None, None], "criterion_within_one_eval": False,
                "within_tolerance": False}
    worst = 0.0 if new[0].get("frames") == old[0].get("frames") else math.inf
    for key in set(new[0]) & set(old[0]):
        a, b = _num(new[0][key]), _num(old[0][key])
        if a is None or b is None:
            worst = worst if (a is None) == (b is None) else math.inf
            continue
        scale = max(abs(a), abs(b))
        worst = max(worst, abs(a - b) / scale if scale else 0.0)
    frames = [int(float(r["frames"])) for r in old]
    step = min((b - a for a, b in zip(frames, frames[1:])), default=frames[0])
    fn, fo = (_criterion_frames(c, metric, threshold) for c in (new, old))
    end_n, end_o = (int(float(c[-1]["frames"])) + step for c in (new, old))
    near = abs((end_n if fn is None else fn) - (end_o if fo is None else fo)) <= step
    within = worst <= rtol
    return {"first_eval_max_rel_diff": worst, "first_eval_within": within,
            "criterion_frames": [fn, fo], "criterion_within_one_eval": near,
            "within_tolerance": within and near}


def _train(record: dict, out: Path, frames: int | None, code: Path | None) -> list[dict]:
    """Train the record's config into ``out`` with the code at ``code`` (None: this checkout,
    the importing interpreter's ``ndclf``) and return its evaluation rows."""
    out.mkdir(parents=True, exist_ok=True)
    config = out / "config.yaml"
    config.write_text(yaml.safe_dump(record["config"], sort_keys=False))
    sets = ["--set", f"rl.log_dir={out / 'runs'}", "--set", "rl.progress=false"]
    if frames:
        sets += ["--set", f"rl.frames={frames}"]
    env, cwd = dict(os.environ), None
    env["OMP_NUM_THREADS"] = "1"
    if code is not None:
        env["PYTHONPATH"] = str(code)
        cwd = str(code)
    done = subprocess.run([sys.executable, "-m", "ndclf", "train", str(config), "--overwrite",
                           *sets], capture_output=True, text=True, env=env, cwd=cwd)
    if done.returncode:
        raise RuntimeError(f"ndclf train failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return _rows(next((out / "runs").rglob("evals.csv")), None)


def _worktree(commit: str, base: Path) -> tuple[str, Path, bool]:
    """``(full sha, folder, made)`` of a detached worktree of ``commit`` below ``base``
    (``made``: created now, so :func:`_drop_worktree` removes it after the run)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{commit}^{{commit}}"],
                         capture_output=True, text=True, check=True).stdout.strip()
    folder = base / "code" / sha[:12]
    if (folder / "ndclf").is_dir():
        return sha, folder, False
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(folder), sha],
                   capture_output=True, text=True, check=True)
    return sha, folder, True


def _drop_worktree(folder: Path) -> None:
    """Remove a worktree this tool made (its run folders stay below ``--out``)."""
    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(folder)],
                   capture_output=True, text=True)


def _cover(text: str) -> dict:
    """``VARIANT[@C1,C2]:AGAINST[@C3]`` as a ``covers`` entry: the study comparison, and the
    commits each side ran on where its records do not say (records written before
    provenance; known from the commit history, as ``--note`` says)."""
    out = {}
    for side, part in zip(("variant", "against"), text.split(":", 1) + [""]):
        name, _, commits = part.partition("@")
        if not name:
            raise SystemExit(f"--covers {text!r}: expected VARIANT[@COMMITS]:AGAINST[@COMMITS]")
        out[side] = name
        if commits:
            out[f"{side}_commits"] = [c for c in commits.split(",") if c]
    return out


def _same_machine(record: dict):
    """Whether the committed row's provenance names this kind of machine
    (:func:`ndclf.provenance.same_machine`); None for a row recorded without provenance."""
    sys.path.insert(0, str(ROOT))
    from ndclf.provenance import provenance, same_machine
    recorded = record.get("provenance") or (record.get("result") or {}).get("provenance")
    return None if not isinstance(recorded, dict) else same_machine(recorded, provenance())


def _criterion(record: dict) -> tuple[str, float]:
    c = ((record.get("config") or {}).get("study") or {}).get("criterion") or {}
    return str(c.get("metric", "success_rate")), float(c.get("threshold", 0.9))


def main(argv=None) -> int:
    """Entry point (module docstring); returns the exit code."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Bit-for-bit equality (the default exit code) holds only on the machine the row "
               "was recorded on (same CPU model, BLAS, thread count); on another machine use "
               "--tolerance (first evaluation within 1e-3 relative, criterion within one "
               "evaluation).")
    parser.add_argument("system")
    parser.add_argument("variant")
    parser.add_argument("seed", type=int)
    parser.add_argument("--frames", type=int, default=None,
                        help="train only this many frames and compare the curve's prefix")
    parser.add_argument("--out", default="/tmp/ndclf-rerun", help="run folders go below it")
    parser.add_argument("--tolerance", action="store_true",
                        help="exit 0 when the curve is within the cross-machine tolerance of "
                             "the committed one (default: only when bit-identical, which holds "
                             "on the recording machine alone)")
    parser.add_argument("--at", action="append", default=[], metavar="COMMIT",
                        help="run at this commit (a git worktree of it; repeat for two or more): "
                             "the curves must be bit-identical to each other (same machine)")
    parser.add_argument("--json", metavar="PATH", help="write the equivalence record here")
    parser.add_argument("--covers", action="append", default=[], metavar="VARIANT:AGAINST",
                        help="a study comparison this equivalence vouches for (repeatable); "
                             "VARIANT@C1,C2:AGAINST@C3 also states the commits a side ran on "
                             "where its records predate provenance")
    parser.add_argument("--note", default="", help="a sentence for the record: why, what is known")
    args = parser.parse_args(argv)

    if args.frames is not None and args.frames < 1:
        parser.error(f"--frames must be an integer >= 1 (frames to train and compare), got "
                     f"{args.frames}")
    folder = Path("results") / args.system / "runs" / args.variant
    missing = _missing(Path("results"), args.system, args.variant, args.seed)
    if missing:
        print(f"rerun_row: {missing}", file=sys.stderr)
        return 2
    folder = ROOT / "results" / args.system / "runs" / args.variant
    record = json.loads((folder / f"seed{args.seed}.json").read_text())
    old = _rows(folder / f"seed{args.seed}.csv", args.frames)
    metric, threshold = _criterion(record)
    out = Path(args.out) / args.system / args.variant / f"seed{args.seed}"
    run = f"{args.system}/{args.variant}/seed{args.seed}"
    try:
        if args.at:
            curves = {}
            for commit in args.at:
                sha, code, made = _worktree(commit, Path(args.out))
                try:
                    curves[sha] = _train(record, out / sha[:12], args.frames, code)
                finally:
                    if made:
                        _drop_worktree(code)
        else:
            curves = {"working tree": _train(record, out, args.frames, None)}
    except (RuntimeError, subprocess.CalledProcessError) as exc:
        print(getattr(exc, "stderr", None) or exc, file=sys.stderr)
        return 2
    first = next(iter(curves.values()))
    same = all(c == first for c in curves.values()) and (bool(args.at) or first == old)
    checks = {sha: equivalent(c, old, metric=metric, threshold=threshold)
              for sha, c in curves.items()}
    within = all(c["within_tolerance"] for c in checks.values())
    line = {"run": run, "frames": args.frames or int(old[-1]["frames"]),
            "evaluations_compared": len(old), "identical": same, "within_tolerance": within,
            "first_eval_max_rel_diff": max(c["first_eval_max_rel_diff"] for c in
                                           checks.values()),
            "criterion_frames": {k[:12]: v["criterion_frames"] for k, v in checks.items()},
            "same_machine_as_row": _same_machine(record)}
    if not args.at and line["same_machine_as_row"] is False and not same:
        print("rerun_row: the committed row was recorded on another kind of machine (its "
              "provenance's CPU, libraries or threads differ): 'identical: false' says nothing "
              "about the code there; see within_tolerance", file=sys.stderr)
    print(json.dumps(line))
    if args.json:
        sys.path.insert(0, str(ROOT))
        from ndclf.files import atomic_write_text
        from ndclf.provenance import provenance
        covers = [_cover(c) for c in args.covers]
        given = list(sys.argv[1:] if argv is None else argv)  # the command, without --out
        shown = [a for i, a in enumerate(given)
                 if a != "--out" and (i == 0 or given[i - 1] != "--out")]
        rec = {"kind": "equivalence", "format_version": 1, "run": run,
               "command": "python examples/diagnosis/rerun_row.py " + " ".join(shown),
               "frames": line["frames"], "commits": list(curves),
               "identical": same if args.at else None,
               "tolerance": {"first_eval_rtol": RTOL, "criterion": "within one evaluation",
                             "metric": metric, "threshold": threshold},
               "vs_committed_row": checks, "covers": covers, "note": args.note,
               "curves": curves, "provenance": provenance()}
        atomic_write_text(args.json, json.dumps(rec, indent=1) + "\n")
    ok = within if args.tolerance else same
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
