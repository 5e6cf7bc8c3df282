"""``ndclf train CONFIG [--set rl.gamma=0.9 ...] [--resume | --overwrite]``: train one RL run.

Loads and validates the config, prepares the run (:func:`ndclf.rl.run.prepare`: everything that
can fail before anything is written, W loaded once and the env built once), takes the run
folder's lock (:mod:`ndclf.rl.run_folder`), writes the resolved config beside the run
(``<log_dir>/<experiment>/<rl.run_name>/config.yaml``, see ``RLSettings.run_name``), trains, and
ends by printing ``final eval: success_rate=<float> mean_return=<float> frames=<int>``.
"""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    """Arguments of ``ndclf train``."""
    parser.add_argument("config", help="experiment YAML file (e.g. configs/dubins.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a config value, e.g. --set rl.gamma=0.9 (repeatable)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run from its last checkpoint (only rl.frames may grow)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a run that already exists in the run folder")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run_training(cfg, resume: bool = False, overwrite: bool = False) -> int:
    """Prepare (every check, W loaded once, env built once: :func:`ndclf.rl.run.prepare`), lock
    the run folder, record the config, train and print the final line; returns 0."""
    from ndclf.rl.run import prepare
    from ndclf.rl.train import train

    from ndclf.rl.costs import cost_line, run_costs
    print(cost_line(run_costs(cfg)), file=sys.stderr)  # refused above the machine's: prepare
    prepared = prepare(cfg, resume=resume, overwrite=overwrite)
    with prepared.locked():  # checks the folder again: another process may have run meanwhile
        prepared.record()
        print(f"run folder: {prepared.run_dir}  (tensorboard --logdir {prepared.run_dir.parent})",
              file=sys.stderr)
        result = train(prepared)
    print(f"TensorBoard logs: {result.run_dir}  "
          f"(view: tensorboard --logdir {result.run_dir.parent})")
    print(result.summary_line())
    return 0


def main(args) -> int:
    """Entry point of ``ndclf train``."""
    from ndclf.config import load_config

    overrides = list(args.overrides)
    if args.no_progress:
        overrides.append("rl.progress=false")
    cfg = load_config(args.config, overrides)
    return run_training(cfg, resume=args.resume, overwrite=getattr(args, "overwrite", False))
