"""``ndclf run dubins``: the main job, end to end, on its embedded default.

1. loads ``configs/<name>.yaml`` (or ``--config``) with the embedded defaults of :data:`DEFAULTS`
   (shaped SAC on a small budget) and any ``--set`` overrides on top;
2. reuses the fitted networks in the config's checkpoint folder when ``dclf.json`` is there,
   otherwise runs ``ndclf solve`` (unless the subsystem grids exist) and ``ndclf fit``;
3. trains, evaluates, prints where the TensorBoard logs are and ends with the line
   ``final eval: success_rate=<float> mean_return=<float> frames=<int>``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

#: per system: overrides applied before the user's ``--set`` (a few minutes on a 2-core CPU)
DEFAULTS = {
    "dubins": ["rl.algo=sac", "rl.shaping=dclf", "rl.frames=6000", "rl.eval_every=3000",
               "rl.checkpoint_every=3000"],
}


def add_arguments(parser) -> None:
    """Arguments of ``ndclf run``."""
    parser.add_argument("name", choices=sorted(DEFAULTS), help="which main job to run")
    parser.add_argument("--config", default=None,
                        help="experiment YAML (default configs/<name>.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value (repeatable)")
    parser.add_argument("--resume", action="store_true", help="resume the training run")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _run_command(name: str, config: Path) -> None:
    """Run ``ndclf <name> CONFIG`` in-process with that command's own default arguments."""
    from ndclf.config import ConfigError

    module = importlib.import_module(f"ndclf.commands.{name}")
    parser = argparse.ArgumentParser(prog=f"ndclf {name}")
    module.add_arguments(parser)
    code = int(module.main(parser.parse_args([str(config)])) or 0)
    if code:
        raise ConfigError(f"`ndclf {name} {config}` failed with exit code {code}")


def ensure_potential(cfg, config_path: Path) -> None:
    """Reuse the fitted DCLF if present, else solve (or reuse grids) and fit it."""
    if cfg.rl.shaping == "none":
        return
    meta = Path(cfg.checkpoint_path) / "dclf.json"
    if meta.is_file():
        print(f"reusing the fitted DCLF in {cfg.checkpoint_path}", file=sys.stderr)
    else:
        grids = [Path(cfg.grid_dir) / f"{s.name}.pt" for s in cfg.subsystems]
        if not grids or not all(p.is_file() for p in grids):
            print(f"solving the subsystem CLVFs of {config_path}", file=sys.stderr)
            _run_command("solve", config_path)
        print(f"fitting the DCLF networks of {config_path}", file=sys.stderr)
        _run_command("fit", config_path)
    if cfg.rl.shaping == "clvf" and not (Path(cfg.grid_dir) / "full.pt").is_file():
        print(f"solving the full CLVF of {config_path}", file=sys.stderr)
        _run_command("solve", config_path)


def main(args) -> int:
    """Entry point of ``ndclf run``."""
    from ndclf.commands.train import run_training
    from ndclf.config import load_config

    config_path = Path(args.config or Path("configs") / f"{args.name}.yaml")
    overrides = DEFAULTS[args.name] + list(args.overrides)
    if args.no_progress:
        overrides.append("rl.progress=false")
    cfg = load_config(config_path, overrides)
    ensure_potential(cfg, config_path)
    return run_training(cfg, resume=args.resume)
