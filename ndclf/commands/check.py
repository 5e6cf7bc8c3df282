"""``ndclf check CONFIG``: the fraction of full states where W can decrease (Assumption 1).

Loads the fitted DCLF from ``checkpoint_path`` and, when the solved grids are present, the
grid-backed W too; samples full states uniformly in the subsystem boxes and reports, for the sum
W = Σᵢ Vᵢ and the max W = maxᵢ Vᵢ, the fraction with min_u ∇W·f(x, u) + γW <= tol (see
:mod:`ndclf.neural.decrease_check`), and for each the certified level c of
:mod:`ndclf.control.certify` (the largest sublevel set {W < c} on which the subsystems' admissible
control sets intersect, at the same samples) with the fraction of the sampled box it covers. Prints
a table and writes ``<checkpoint_path>/check.json``.

An existing ``check.json`` is never silently replaced. Made with the same settings (samples,
seed, tolerance, exempt states), its entries that this call does not recompute (the grid ones
under ``--no-grids``, say) are kept and the recomputed ones replaced; made with other settings,
it is refused before any work, naming both settings and the entries that would be lost, unless
``--overwrite`` (the new report then replaces the whole file).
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
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a check.json made with other settings (--samples, --seed, "
                             "decrease_tol) instead of refusing")


#: the report fields that say how a check was made: entries merge only when all of them agree
SETTINGS = ("system", "samples", "seed", "decrease_tol", "exempt")


def existing_report(path: Path):
    """The ``check.json`` at ``path`` as a dict (None when there is none).

    Raises:
        ConfigError: the file exists but is not a JSON object with a ``results`` mapping.
    """
    from ndclf.config import ConfigError
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path} cannot be read as JSON ({exc}); move it away or pass "
                          f"--overwrite to replace it") from None
    if not isinstance(data, dict) or not isinstance(data.get("results"), dict):
        raise ConfigError(f"{path} is not a check report (no `results` mapping); move it away or "
                          f"pass --overwrite to replace it")
    return data


def merge_reports(old, new: dict, path: Path, overwrite: bool) -> dict:
    """The report to write at ``path``: ``new`` with the entries of ``old`` (the file there,
    None if none) that ``new`` did not recompute, when both were made with the same
    :data:`SETTINGS`; ``new`` alone with ``overwrite``.

    Raises:
        ConfigError: ``old`` was made with other settings and not ``overwrite``: names the
            differing settings and the entries that would be lost.
    """
    from ndclf.config import ConfigError
    if old is None or overwrite:
        return new
    differ = [f"{k} {old.get(k)!r} -> {new.get(k)!r}" for k in SETTINGS if old.get(k) != new.get(k)]
    if differ:
        entries = [f"{b}/{c}" for b, res in old["results"].items()
                   for c in (res if isinstance(res, dict) else {})]
        raise ConfigError(
            f"{path} was made with other settings ({'; '.join(differ)}); writing this check "
            f"would replace its entries {', '.join(entries) or '(none)'}. Run with the file's "
            f"settings (--samples {old.get('samples')} --seed {old.get('seed')}) to update it, "
            f"or pass --overwrite to replace it")
    return {**new, "results": {**old["results"], **new["results"]}}


def exemption(cfg, system):
    """States exempt from the certificate, and a sentence saying which.

    A system that cannot stop at its goal (a ``full_grid`` with a ``target_offset``: the Dubins
    car's SCIS circle of radius m) exempts the states whose position is within m of the goal,
    where its CLVF target is 0 too; every other system exempts nothing.
    """
    offset = (cfg.full_grid.solver or {}).get("target_offset", 0.0) if cfg.full_grid else 0.0
    if not offset:
        return None, "none"
    pos = [i for i, name in enumerate(system.state_names) if not system.periodic[i]]

    def exempt(x):
        return (x[:, pos] - system.goal[pos].to(x)).norm(dim=-1) <= offset
    return exempt, (f"states with |{', '.join(system.state_names[i] for i in pos)}| "
                    f"<= {offset:.6g} (SCIS level)")


def format_table(report: dict) -> str:
    """One line per (backend, combination)."""
    lines = [f"{'W':<14}{'holds':>8}{'subsys hold':>13}{'holds | subsys':>16}{'median rho':>13}"
             f"{'cert. level':>13}{'cert. frac':>12}"]
    for backend, res in report["results"].items():
        for combine, r in res.items():
            cert = r.get("certified", {})
            lines.append(f"{backend + '/' + combine:<14}{r['fraction']:>8.4f}"
                         f"{r.get('subsystems_hold', float('nan')):>13.4f}"
                         f"{r.get('fraction_where_subsystems_hold', float('nan')):>16.4f}"
                         f"{r['residual_quantiles'][1]:>13.4g}"
                         f"{cert.get('level', float('nan')):>13.4g}"
                         f"{cert.get('covered_fraction', float('nan')):>12.4f}")
    return "\n".join(lines)


def main(args) -> int:
    """Entry point of ``ndclf check``."""
    import torch

    from ndclf.config import load_config
    from ndclf.control import certified_level
    from ndclf.neural.decrease_check import check_dclf, sample_full_states
    from ndclf.files import atomic_write_text
    from ndclf.files import json_safe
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
    out = Path(cfg.checkpoint_path) / "check.json"
    exempt, exempt_note = exemption(cfg, system)
    old = existing_report(out) if not getattr(args, "overwrite", False) else None
    grids = [Path(cfg.grid_dir) / f"{e['name']}.pt" for e in entries]
    with_grids = not args.no_grids and all(p.is_file() for p in grids)
    # refused before any work: the report this call makes, less its results
    merge_reports(old, {"system": cfg.system, "samples": args.samples, "seed": args.seed,
                        "decrease_tol": tol, "exempt": exempt_note, "results": {}}, out,
                  getattr(args, "overwrite", False))
    results = {"network": check_dclf(load_dclf(cfg.checkpoint_path), system, entries,
                                     args.samples, args.seed, tol)}
    if with_grids:
        results["grid"] = check_dclf(load_grid_dclf(cfg.checkpoint_path, cfg.grid_dir), system,
                                     entries, args.samples, args.seed, tol)
    boxes = [(e["states"], e["architecture"]["lo"], e["architecture"]["hi"]) for e in entries]
    states = sample_full_states(system, boxes, args.samples,
                                torch.Generator().manual_seed(args.seed))
    gamma = min(float(e["gamma"]) for e in entries)
    tols = [tol * float(e["architecture"]["scale"]) for e in entries]
    backends = {"network": load_dclf(cfg.checkpoint_path)}
    if "grid" in results:
        backends["grid"] = load_grid_dclf(cfg.checkpoint_path, cfg.grid_dir)
    for backend, W in backends.items():
        for combine in ("sum", "max"):
            results[backend][combine]["certified"] = certified_level(
                W.with_combine(combine), system, states.double(), gamma=gamma, tol=tols,
                exempt=exempt)
    report = {"system": cfg.system, "samples": args.samples, "seed": args.seed,
              "decrease_tol": tol, "exempt": exempt_note, "results": results}
    written = merge_reports(old, json_safe(report), out, getattr(args, "overwrite", False))
    kept = sorted(set(written["results"]) - set(results))
    atomic_write_text(out, json.dumps(written, indent=1))
    if kept:
        print(f"{out}: kept the {', '.join(kept)} entries of the earlier check (same settings, "
              f"not recomputed now)", file=sys.stderr)
    print(f"{cfg.system}: decrease check on {args.samples} full states "
          f"(rho = min_u grad W . f + gamma W <= tol)")
    print(format_table(report))
    return 0
