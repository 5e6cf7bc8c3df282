"""``ndclf scale CONFIG [--set KEY=VALUE ...] [--episodes N] [--seed S] [--json PATH]``: pick β.

Builds the config's training env as ``ndclf train`` does (same env settings, same W from
``rl.shaping`` / ``rl.combine``, loaded and checked the same way), but with β = 1 and no clip,
runs N episodes of uniformly random actions and prints the median and mean magnitudes per step
of the env's own reward and of the shaping term at β = 1, the β* at which the medians are
equal, and, at the config's β (and clip), the ratio median|β·term| / median|r|. The measuring is
:func:`ndclf.rl.shaping_scale.shaping_scale` (units and conventions in
:mod:`ndclf.rl.shaping_scale`). ``--json PATH`` writes the figures, with the config path,
atomically.
"""

from __future__ import annotations

import json
import sys

#: seeds are below 2**62 (the env draws its per-reset generator seeds below 2**62): the one
#: seed bound, rl.seed's too
from ndclf.rl.settings import SEED_LIMIT  # noqa: E402


def add_arguments(parser) -> None:
    """Arguments of ``ndclf scale``."""
    parser.add_argument("config", help="experiment YAML file (e.g. configs/dubins.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value (repeatable)")
    parser.add_argument("--episodes", type=int, default=20,
                        help="random-action episodes measured (default 20)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the start states and the actions, in [0, 2**62) "
                             "(default 0)")
    parser.add_argument("--json", default=None, metavar="PATH", help="also write the figures here")


def format_report(fig: dict) -> str:
    """The printed figures, one per line."""
    combine = f", combine {fig['combine']}" if fig.get("combine") else ""
    clip = "" if fig["clip"] is None else f" (clip {fig['clip']:.6g})"
    return "\n".join([
        f"shaping {fig['shaping']}{combine}, mode {fig['shaping_mode']}; {fig['episodes']} "
        f"random-action episodes (seed {fig['seed']}), {fig['steps']} steps measured",
        f"|env reward| per step:        median {fig['env_reward_abs_median']:.6g}  "
        f"mean {fig['env_reward_abs_mean']:.6g}",
        f"|shaping term| at beta=1:     median {fig['term_abs_median']:.6g}  "
        f"mean {fig['term_abs_mean']:.6g}",
        f"beta* (medians equal):        {fig['beta_star']:.6g}",
        f"config beta:                  {fig['beta']:.6g}{clip}; median|beta*term| / "
        f"median|r| = {fig['ratio_at_beta']:.6g}",
    ])


def main(args) -> int:
    """Entry point of ``ndclf scale``."""
    import torch

    from ndclf.config import load_config
    from ndclf.files import atomic_write_text
    from ndclf.rl.run import load_checked_potential
    from ndclf.files import json_safe
    from ndclf.rl.shaping_scale import shaping_scale

    if args.episodes < 1:
        print(f"ndclf scale: --episodes must be an integer >= 1, got {args.episodes}",
              file=sys.stderr)
        return 2
    if not 0 <= args.seed < SEED_LIMIT:  # larger seeds would alias others in the env's generator
        print(f"ndclf scale: --seed must be an integer in [0, 2**62), got {args.seed}",
              file=sys.stderr)
        return 2
    if args.json:
        from pathlib import Path

        from ndclf.commands.control import _writable
        try:
            _writable(Path(args.json), "--json")
        except ValueError as exc:
            print(f"ndclf scale: {exc}", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    cfg = load_config(args.config, args.overrides)
    W = load_checked_potential(cfg)  # ConfigError naming the file, as for `ndclf train`
    try:
        fig = shaping_scale(cfg, args.episodes, args.seed, potential=W)
    except ValueError as exc:  # rl.shaping none, a non-finite W (ShapingError), an action spec
        print(f"ndclf scale: {exc}", file=sys.stderr)
        return 2
    print(format_report(fig))
    if args.json:
        record = {"config": str(args.config), "overrides": list(args.overrides),
                  **json_safe(fig)}
        atomic_write_text(args.json, json.dumps(record, indent=2, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0
