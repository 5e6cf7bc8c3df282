"""``ndclf train CONFIG [--set rl.gamma=0.9 ...] [--resume]``: train one RL run.

Loads and validates the config, checks everything that can fail before work starts (RL and env
settings, the W files that ``rl.shaping`` needs), writes the resolved config beside the run
(``<log_dir>/<experiment>/<algo>-<shaping>-seed<k>/config.yaml``), trains, and ends by printing
``final eval: success_rate=<float> mean_return=<float> frames=<int>``.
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
                        help="continue the run from its last checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def prepare(cfg, resume: bool = False):
    """Preflight checks (as :class:`ConfigError`) and the resolved config record; returns the
    run folder."""
    from ndclf.config import ConfigError, save_resolved
    from ndclf.rl.checkpoint import has_checkpoint
    from ndclf.rl.train import ShapingSourceError, preflight, run_dir_for

    try:
        preflight(cfg)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc
    except ValueError as exc:
        raise ConfigError(f"rl: {exc}") from exc
    run_dir = run_dir_for(cfg)
    if resume and not has_checkpoint(run_dir):
        raise ConfigError(f"--resume: no checkpoint to resume from in {run_dir}")
    save_resolved(cfg, run_dir / "config.yaml")
    return run_dir


def run_training(cfg, resume: bool = False) -> int:
    """Prepare, train and print the TensorBoard location and the final line; returns 0."""
    from ndclf.rl.train import train

    run_dir = prepare(cfg, resume)
    print(f"run folder: {run_dir}  (tensorboard --logdir {run_dir.parent})", file=sys.stderr)
    result = train(cfg, resume=resume)
    print(f"TensorBoard logs: {result.run_dir}  (view: tensorboard --logdir {result.run_dir.parent})")
    print(result.summary_line())
    return 0


def main(args) -> int:
    """Entry point of ``ndclf train``."""
    from ndclf.config import load_config

    overrides = list(args.overrides)
    if args.no_progress:
        overrides.append("rl.progress=false")
    cfg = load_config(args.config, overrides)
    return run_training(cfg, resume=args.resume)
