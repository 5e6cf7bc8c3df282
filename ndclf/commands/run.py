"""``ndclf run dubins``: the main job, end to end, on its embedded default.

The job trains the best recipe the study found (:data:`JOBS`) and its tuned baseline side by
side, one ``ndclf train`` process per core, on the same seed and frame budget:

1. loads ``configs/<name>.yaml`` (or ``--config``) with the job's overrides and any ``--set``
   on top (applied to both runs);
2. makes what the recipe's W needs when it is missing, as its kind's registry entry says
   (:mod:`ndclf.potentials`; the fitted DCLF: ``ndclf solve`` + ``ndclf fit``; reach-time
   grids: ``ndclf solve --only reach_…``, about 2 min for the Dubins 3D grid on one core),
   reusing what is on disk;
3. runs both trainings at once (``<log_dir>/main_job/<label>/…``, TensorBoard in each), then
   prints each run's steps to the study criterion (``study.criterion`` of the config), writes
   ``<log_dir>/main_job/<experiment>_comparison.png`` (both evaluation curves) and ends with the
   recipe's line ``final eval: success_rate=<float> mean_return=<float> frames=<int>``.

``--only recipe|baseline`` trains one of the two (in this process).
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class MainJob:
    """A recipe and its baseline, sharing ``common`` overrides (budget, evaluation cadence)."""

    recipe: list = field(default_factory=list)
    baseline: list = field(default_factory=list)
    common: list = field(default_factory=list)
    note: str = ""


#: per system: what ``ndclf run NAME`` trains (a few minutes each on a 2-core CPU, in parallel)
JOBS = {
    "dubins": MainJob(
        recipe=["rl.algo=sac", "rl.shaping=reach_full", "rl.gamma=0.99"],
        baseline=["rl.algo=sac", "rl.shaping=none", "rl.gamma=0.99"],
        common=["rl.frames=15000", "rl.eval_every=1000", "rl.checkpoint_every=5000"],
        note="shaped by the full minimum time to reach (β 50) vs the tuned unshaped baseline, "
             "both at discount 0.99; study, fresh seeds 100-109: 0.37x [0.30, 0.52] the "
             "baseline's steps to 0.9 success"),
}
#: the recipe's overrides per system (kept for callers of the single-run default)
DEFAULTS = {name: job.recipe + job.common for name, job in JOBS.items()}
LABELS = ("recipe", "baseline")


def add_arguments(parser) -> None:
    """Arguments of ``ndclf run``."""
    parser.add_argument("name", choices=sorted(JOBS), help="which main job to run")
    parser.add_argument("--config", default=None,
                        help="experiment YAML (default configs/<name>.yaml, else the "
                             "package's own config of that name)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value (repeatable; both runs)")
    parser.add_argument("--resume", action="store_true", help="resume the training runs")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    parser.add_argument("--only", choices=LABELS, default=None,
                        help="train only the recipe or only the baseline (in this process)")


def _run_command(name: str, argv: list) -> None:
    """Run ``ndclf <name> ARGV`` in-process with that command's own default arguments."""
    import argparse
    import importlib

    from ndclf.config import ConfigError

    module = importlib.import_module(f"ndclf.commands.{name}")
    parser = argparse.ArgumentParser(prog=f"ndclf {name}")
    module.add_arguments(parser)
    code = int(module.main(parser.parse_args([str(a) for a in argv])) or 0)
    if code:
        raise ConfigError(f"`ndclf {name} {' '.join(map(str, argv))}` failed with exit code {code}")


def ensure_potential(cfg, config_path: Path, overrides: list) -> None:
    """Make the files ``cfg.rl.shaping`` (and ``rl.explore.potential``) need when missing, as
    their registry entries say: reuse the fitted DCLF or solve and fit it (kinds that read the
    networks), then solve the kinds' missing grids (those the config asks ``ndclf solve`` for)."""
    from ndclf.potentials import kind_of

    kinds = [kind_of(k) for k in dict.fromkeys(
        (cfg.rl.shaping, cfg.rl.explore.potential or cfg.rl.shaping)) if k != "none"]
    if not kinds:
        return
    sets = [a for o in overrides for a in ("--set", o)]
    meta = Path(cfg.checkpoint_path) / "dclf.json"
    if any(kind.fit for kind in kinds):
        if meta.is_file():
            print(f"reusing the fitted DCLF in {cfg.checkpoint_path}", file=sys.stderr)
        else:
            grids = [Path(cfg.grid_dir) / f"{s.name}.pt" for s in cfg.subsystems]
            if not grids or not all(p.is_file() for p in grids):
                print(f"solving the subsystem CLVFs of {config_path}", file=sys.stderr)
                _run_command("solve", [config_path, *sets])
            print(f"fitting the DCLF networks of {config_path}", file=sys.stderr)
            _run_command("fit", [config_path, *sets])
    gdir = Path(cfg.grid_dir)
    wanted = [job.stem for kind in kinds if not kind.fit for job in kind.grids(cfg)
              if not (gdir / f"{job.stem}.pt").is_file()]
    wanted = list(dict.fromkeys(wanted))
    if wanted:
        print(f"solving {', '.join(wanted)} for {config_path}", file=sys.stderr)
        _run_command("solve", [config_path, *sets, *[a for w in wanted for a in ("--only", w)]])


def job_overrides(job: MainJob, label: str, user: list, log_root: str) -> list:
    """The ``--set`` list of one of the two runs: job, then user overrides, then its folder."""
    own = job.recipe if label == "recipe" else job.baseline
    return [*own, *job.common, *user, f"rl.log_dir={Path(log_root) / 'main_job' / label}"]


def steps_to_criterion(evals_csv: Path, metric: str, threshold: float):
    """First evaluation's frame count with ``metric >= threshold`` (None: never; the study's
    rule, :func:`ndclf.study.stats.first_reaching`), and the rows."""
    from ndclf.study.stats import first_reaching

    with evals_csv.open() as fh:
        rows = [{k: float(v) for k, v in r.items() if v not in ("", None)}
                for r in csv.DictReader(fh)]
    hit = first_reaching(rows, metric, threshold)
    return (None if hit is None else int(hit)), rows


def comparison_png(curves: dict, metric: str, threshold: float, path: Path, title: str) -> None:
    """Both runs' evaluation ``metric`` against frames, the criterion as a dashed line; the
    title is wrapped to fit the figure's width (never cut at its edges)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    for label, rows in curves.items():
        ax.plot([r["frames"] for r in rows], [r.get(metric, float("nan")) for r in rows],
                marker="o", ms=3, label=label)
    ax.axhline(threshold, color="gray", ls="--", lw=1, label=f"criterion {metric} ≥ {threshold}")
    ax.set_xlabel("env steps")
    ax.set_ylabel(metric)
    import textwrap
    ax.set_title(textwrap.fill(title, 78), fontsize=8)  # wrapped: whole inside the figure
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def _train_argv(config_path: Path, overrides: list, resume: bool, no_progress: bool) -> list:
    argv = [str(config_path), *[a for o in overrides for a in ("--set", o)]]
    if resume:
        argv.append("--resume")
    else:
        argv.append("--overwrite")
    if no_progress:
        argv.append("--no-progress")
    return argv


def main(args) -> int:
    """Entry point of ``ndclf run``."""
    from ndclf.config import load_config
    from ndclf.rl.run import run_dir_for

    job = JOBS[args.name]
    # configs/<name>.yaml here, else the package's own: load_config resolves the name (and copies
    # the shipped networks and grids here where missing, ndclf.config), so the job runs anywhere
    config_path = Path(args.config or Path("configs") / f"{args.name}.yaml")
    user = list(args.overrides) + (["rl.progress=false"] if args.no_progress else [])
    base = load_config(config_path, user)
    labels = [args.only] if args.only else list(LABELS)
    cfgs = {label: load_config(config_path, job_overrides(job, label, user, base.rl.log_dir))
            for label in labels}
    for label in labels:
        ensure_potential(cfgs[label], config_path, user)
    argvs = {label: _train_argv(config_path, job_overrides(job, label, user, base.rl.log_dir),
                                args.resume, args.no_progress) for label in labels}
    if args.only:
        _run_command("train", argvs[args.only])
    else:
        env = dict(os.environ, OMP_NUM_THREADS="1")
        procs = {}
        for label in labels:  # one process per core; the baseline's output goes to its folder
            run_dir = run_dir_for(cfgs[label])
            run_dir.parent.mkdir(parents=True, exist_ok=True)
            log = (run_dir.parent / f"{run_dir.name}.log").open("w")
            procs[label] = (subprocess.Popen([sys.executable, "-m", "ndclf", "train",
                                              *argvs[label]], stdout=log, stderr=subprocess.STDOUT,
                                             env=env), log)
            print(f"{label}: {' '.join(argvs[label][1:])}\n  log: {log.name}", file=sys.stderr)
        failed = []
        for label, (proc, log) in procs.items():
            if proc.wait() != 0:
                failed.append(f"{label} (exit {proc.returncode}, see {log.name})")
            log.close()
        if failed:
            print(f"ndclf run: training failed: {', '.join(failed)}", file=sys.stderr)
            return 1
    crit = base.study.criterion if base.study is not None else None
    metric = getattr(crit, "metric", "success_rate")
    threshold = float(getattr(crit, "threshold", 0.9))
    curves, steps = {}, {}
    for label in labels:
        steps[label], curves[label] = steps_to_criterion(run_dir_for(cfgs[label]) / "evals.csv",
                                                         metric, threshold)
    budget = int(curves[labels[0]][-1]["frames"]) if curves[labels[0]] else 0
    print(f"\n{args.name}: {job.note}")
    for label in labels:
        s = steps[label]
        print(f"  {label:8s} steps to {metric} >= {threshold}: "
              f"{'not met in ' + str(budget) if s is None else s}   TensorBoard: "
              f"{run_dir_for(cfgs[label])}")
    if len(labels) == 2 and None not in steps.values():
        print(f"  ratio recipe / baseline: {steps['recipe'] / steps['baseline']:.2f}")
    png = Path(base.rl.log_dir) / "main_job" / f"{base.experiment}_comparison.png"
    comparison_png(curves, metric, threshold, png, f"{args.name}: {job.note}")
    print(f"comparison plot: {png}")
    last = curves[labels[0]][-1] if curves[labels[0]] else {}
    print(f"final eval: success_rate={last.get('success_rate', float('nan')):.4f} "
          f"mean_return={last.get('mean_return', float('nan')):.4f} "
          f"frames={int(last.get('frames', 0))}")
    return 0
