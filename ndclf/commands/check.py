"""``ndclf check CONFIG``: the fraction of full states where W can decrease (Assumption 1).

Loads the fitted DCLF from ``checkpoint_path`` and, when the solved grids are present, the
grid-backed W too; samples full states uniformly in the subsystem boxes and reports, for the sum
W = Σᵢ Vᵢ and the max W = maxᵢ Vᵢ, the fraction with min_u ∇W·f(x, u) + γW <= tol (see
:mod:`ndclf.neural.check`). Prints a table and writes ``<checkpoint_path>/check.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def add_arguments(parser) -> None:
    """Arguments of ``ndclf check``."""
    parser.add_argument("config", help="experiment YAML file (e.g. configs/drone.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value (repeatable)")
    parser.add_argument("--samples", type=int, default=20_000,
                        help="full states sampled (default 20000)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    parser.add_argument("--no-grids", action="store_true",
                        help="skip the grid-backed W even if the grids exist")


def format_table(report: dict) -> str:
    """One line per (backend, combination)."""
    lines = [f"{'W':<14}{'holds':>8}{'subsys hold':>13}{'holds | subsys':>16}{'median rho':>13}"]
    for backend, res in report["results"].items():
        for combine, r in res.items():
            lines.append(f"{backend + '/' + combine:<14}{r['fraction']:>8.4f}"
                         f"{r.get('subsystems_hold', float('nan')):>13.4f}"
                         f"{r.get('fraction_where_subsystems_hold', float('nan')):>16.4f}"
                         f"{r['residual_quantiles'][1]:>13.4g}")
    return "\n".join(lines)


def main(args) -> int:
    """Entry point of ``ndclf check``."""
    import torch

    from ndclf.config import load_config
    from ndclf.neural.check import check_dclf
    from ndclf.neural.checkpoint import json_safe, write_text
    from ndclf.neural.dclf import load_dclf, load_grid_dclf, read_metadata
    from ndclf.systems import get_system

    if args.samples < 1:
        print("ndclf check: --samples must be >= 1", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    cfg = load_config(args.config, args.overrides)
    system = get_system(cfg.system)
    try:
        meta = read_metadata(cfg.checkpoint_path)
    except FileNotFoundError as exc:
        print(f"ndclf check: {exc}", file=sys.stderr)
        return 1
    entries = meta["subsystems"]
    tol = cfg.fit.decrease_tol
    results = {"network": check_dclf(load_dclf(cfg.checkpoint_path), system, entries,
                                     args.samples, args.seed, tol)}
    grids = [Path(cfg.grid_dir) / f"{e['name']}.pt" for e in entries]
    if not args.no_grids and all(p.is_file() for p in grids):
        results["grid"] = check_dclf(load_grid_dclf(cfg.checkpoint_path, cfg.grid_dir), system,
                                     entries, args.samples, args.seed, tol)
    report = {"system": cfg.system, "samples": args.samples, "seed": args.seed,
              "decrease_tol": tol, "results": results}
    write_text(Path(cfg.checkpoint_path) / "check.json", json.dumps(json_safe(report), indent=1))
    print(f"{cfg.system}: decrease check on {args.samples} full states "
          f"(rho = min_u grad W . f + gamma W <= tol)")
    print(format_table(report))
    return 0
