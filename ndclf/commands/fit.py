"""``ndclf fit CONFIG``: fit the neural CLVF of every subsystem a config names (after ``solve``).

Reads ``<grid_dir>/<subsystem>.pt`` for each entry of ``subsystems``, trains one network per grid
(:func:`ndclf.neural.fit_subsystem`, settings from the ``fit:`` section), and writes the checkpoint
folder ``checkpoint_path`` (default ``checkpoints/<system>/``): ``dclf.json``, one ``<subsystem>.pt``
per network and ``report.md``. TensorBoard logs go to ``fit.log_dir`` (default
``<output_dir>/fit_logs``).
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_arguments(parser) -> None:
    """Arguments of ``ndclf fit``."""
    parser.add_argument("config", help="experiment YAML file (e.g. configs/drone.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value, e.g. fit.max_epochs=10")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def format_report(meta: dict) -> str:
    """A Markdown table of the validation figures of every subsystem network."""
    cols = ("rel_l2", "value_rmse", "value_max_error", "grad_cosine", "decrease_net",
            "decrease_grid", "decrease_net_where_grid", "fit_seconds", "epochs")
    lines = [f"# Fitted subsystem CLVFs: {meta['system']}", "",
             f"Held-out states uniform in each grid box; decrease = min_u ∇V·f + γV <= tol. "
             f"Combination: {meta['combine']}.", "",
             "| subsystem | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for e in meta["subsystems"]:
        m = e["metrics"]
        cells = []
        for c in cols:
            v = m.get(c)
            cells.append("n/a" if v is None else (f"{v:d}" if isinstance(v, int) else f"{v:.4g}"))
        lines.append(f"| {e['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def fit_config(cfg, progress: bool = True) -> dict:
    """Fit every subsystem of ``cfg`` and write the checkpoint folder; returns the metadata."""
    from ndclf.config import ConfigError, to_dict
    from ndclf.grid_solver import ValueGrid
    from ndclf.files import atomic_write_text
    from ndclf.neural.checkpoint import grid_hash, network_figures, save_checkpoint
    from ndclf.neural.fit import fit_subsystem
    from ndclf.systems import get_system

    if not cfg.subsystems:
        raise ConfigError(f"{cfg.experiment}: subsystems is empty; nothing to fit")
    system = get_system(cfg.system)
    settings = cfg.fit.replace(progress=progress and cfg.fit.progress)
    log_dir = Path(settings.log_dir) if settings.log_dir else cfg.output_path / "fit_logs"
    entries, nets = [], {}
    for sub in cfg.subsystems:
        path = Path(cfg.grid_dir) / f"{sub.name}.pt"
        if not path.is_file():
            raise FileNotFoundError(f"grid {path} does not exist; run `ndclf solve` first")
        vg = ValueGrid.load(path)
        spec = system.subsystem_spec(sub.name)
        subsystem = system.subsystem(sub.name)
        print(f"fitting {system.name}/{sub.name} on grid {vg.grid.shape} (gamma = {vg.gamma})",
              file=sys.stderr)
        result = fit_subsystem(vg, subsystem, settings, log_dir=log_dir, name=sub.name)
        net = result.network
        figures = network_figures(net, subsystem, vg.gamma, result.metrics["decrease_tol_abs"],
                                  count=settings.eval_samples)
        entries.append({
            "name": sub.name, "states": list(spec.states), "controls": list(spec.controls),
            "file": f"{sub.name}.pt", "architecture": net.architecture(), "gamma": vg.gamma,
            "grid": vg.grid.to_dict(), "grid_hash": grid_hash(vg), "grid_file": str(path),
            "grid_converged": vg.converged, "solver": vg.settings,
            "fit_settings": to_dict(settings), "metrics": result.metrics,
            "network_figures": figures})
        nets[sub.name] = net
    meta = {"system": system.name, "experiment": cfg.experiment, "state_dim": system.state_dim,
            "combine": settings.combine, "grid_dir": str(cfg.grid_dir), "subsystems": entries}
    save_checkpoint(cfg.checkpoint_path, meta, nets)
    atomic_write_text(Path(cfg.checkpoint_path) / "report.md", format_report(meta))
    return meta


def main(args) -> int:
    """Entry point of ``ndclf fit``."""
    from ndclf.config import load_config

    cfg = load_config(args.config, args.overrides)
    try:
        meta = fit_config(cfg, progress=not args.no_progress)
    except FileNotFoundError as exc:
        print(f"ndclf fit: {exc}", file=sys.stderr)
        return 1
    print(format_report(meta))
    print(f"wrote {cfg.checkpoint_path}/dclf.json")
    return 0
