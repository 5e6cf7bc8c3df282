"""The ``ndclf`` command line:
``ndclf solve | fit | check | train | run | identify | scale | bench``.

Each sub-command lives in ``ndclf/commands/<name>.py`` (``ndclf bench <what>`` in
``ndclf/bench/<what>.py``) and exposes ``add_arguments(parser)`` and ``main(args) -> int``; this
module only wires them up, so that ``ndclf --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "solve": "Solve the grid CLVF of every subsystem a config names; write grids and a report.",
    "fit": "Fit the neural CLVFs of every subsystem (after solve); write checkpoints and a report.",
    "check": "Measure the fraction of full states where the DCLF W can decrease (Assumption 1).",
    "train": "Train one RL run (SAC or PPO, shaped or not) from a config.",
    "study": "Run a config's study (variants x seeds, resumable, local or Ray) and its statistics.",
    "run": "The main job on its embedded default: solve/fit (or reuse), train shaped SAC, "
           "evaluate.",
    "identify": "Identify a model's parameters from rollouts of the real environment.",
    "control": "Run the DCLF (or a grid value) as a CLF-QP/greedy controller on the RL envs; "
               "no learning.",
    "scale": "Measure the shaping term at beta=1 against the env reward (random actions): "
             "pick beta.",
}
BENCHES = {
    "grid": "Grid solver against hj_reachability: point-updates/s, ratio, max difference.",
    "env": "Batched environment throughput against a Gymnasium env stepped in Python.",
    "dclf": "W and grad W evaluation time: neural DCLF against grid interpolation.",
    "rl": ("SAC update throughput against Stable-Baselines3; shaping overhead; PPO env steps/s "
           "on Lunar Lander against a pinned commit."),
    "control": "Closed-loop CLF-QP/greedy controller throughput against the env step alone.",
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command (each module adds its own arguments)."""
    parser = argparse.ArgumentParser(prog="ndclf", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # the module names stay literal (the layer test reads them)
    _add_modules(sub, COMMANDS, lambda name: importlib.import_module(f"ndclf.commands.{name}"))
    bench = sub.add_parser("bench", help="Benchmarks against the named anchors.")
    _add_modules(bench.add_subparsers(dest="bench", required=True, metavar="WHAT"), BENCHES,
                 lambda name: importlib.import_module(f"ndclf.bench.{name}"))
    return parser


def _add_modules(subparsers, table: dict, load) -> None:
    """One sub-command per ``{name: help}`` of ``table``, with the arguments and entry point of
    the module ``load(name)``."""
    for name, help_text in table.items():
        p = subparsers.add_parser(name, help=help_text, description=help_text)
        module = load(name)
        module.add_arguments(p)
        p.set_defaults(_module=module)


def main(argv=None) -> int:
    """Entry point of the ``ndclf`` script; returns the process exit code."""
    from ndclf.config import ConfigError

    args = build_parser().parse_args(argv)
    try:
        return int(args._module.main(args) or 0)
    except ConfigError as exc:
        print(f"ndclf {args.command}: config error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
