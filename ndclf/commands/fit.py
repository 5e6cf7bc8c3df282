"""``ndclf fit CONFIG``: fit the neural CLVF of every subsystem a config names (after ``solve``).

Reads ``<grid_dir>/<subsystem>.pt`` for each entry of ``subsystems``, trains one network per grid
(:func:`ndclf.neural.fit_subsystem`, settings from the ``fit:`` section), and writes the checkpoint
folder ``checkpoint_path`` (default ``checkpoints/<system>/``): ``dclf.json``, one
``<subsystem>.pt`` per network and ``report.md``. TensorBoard logs go to ``fit.log_dir`` (default
``<output_dir>/fit_logs``). A checkpoint folder another experiment or system made (its
``dclf.json`` says which) is refused before any fit, unless ``--overwrite``.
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
    parser.add_argument("--overwrite", action="store_true",
                        help="replace networks in the checkpoint folder that another experiment "
                             "or system made")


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


def system_source(cfg) -> str:
    """How the config names its system, as the checkpoint folder records it: the built-in name,
    or the file name / module of a user's own system (``my_robot.py:make_system``)."""
    from ndclf.systems import SYSTEM_NAMES
    from ndclf.systems.registry import is_file_spec
    spec = str(cfg.system)
    if spec in SYSTEM_NAMES:
        return spec
    if is_file_spec(spec):
        path, func = spec.rsplit(":", 1)
        return f"{Path(path).name}:{func}"
    return spec


def check_owner(cfg, overwrite: bool = False) -> None:
    """Refuse to overwrite a checkpoint folder that another experiment or system made: its
    ``dclf.json`` records ``experiment``, ``system`` and ``system_source``
    (:func:`system_source`; folders from before this record lack it, and were made by the
    built-in system of their name). ``overwrite`` replaces them anyway.

    Raises:
        ConfigError: naming the folder, what made it, and ``--overwrite``.
    """
    import json

    from ndclf.config import ConfigError
    from ndclf.systems import SYSTEM_NAMES

    path = Path(cfg.checkpoint_path) / "dclf.json"
    if overwrite or not path.is_file():
        return
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        meta = None
    if not isinstance(meta, dict):
        raise ConfigError(f"{path} is not a readable checkpoint record; pass --overwrite to "
                          f"replace the folder's networks, or set checkpoint_dir")
    system = meta.get("system")
    source = meta.get("system_source") or (system if system in SYSTEM_NAMES else None)
    mine = system_source(cfg)
    made = {"experiment": meta.get("experiment"), "system": source or system}
    now = {"experiment": cfg.experiment, "system": mine}
    diff = [k for k in made if made[k] != now[k]]
    if diff:
        raise ConfigError(
            f"{cfg.checkpoint_path} holds networks made by experiment "
            f"{made['experiment']!r} of system {made['system']!r}, not by this config "
            f"(experiment {cfg.experiment!r}, system {mine!r}): refusing to overwrite them; "
            f"set checkpoint_dir to a folder of this experiment, or pass --overwrite")


def fit_config(cfg, progress: bool = True, overwrite: bool = False) -> dict:
    """Fit every subsystem of ``cfg`` and write the checkpoint folder; returns the metadata.

    The folder must be this config's (:func:`check_owner`, checked before any fit) unless
    ``overwrite``; ``dclf.json`` records the experiment and the system's source."""
    from ndclf.config import ConfigError, to_dict
    from ndclf.grid_solver import ValueGrid
    from ndclf.files import atomic_write_text
    from ndclf.neural.checkpoint import grid_hash, network_figures, save_checkpoint
    from ndclf.neural.fit import fit_subsystem
    from ndclf.systems import get_system

    if not cfg.subsystems:
        raise ConfigError(f"{cfg.experiment}: subsystems is empty; nothing to fit")
    check_owner(cfg, overwrite)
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
    meta = {"system": system.name, "system_source": system_source(cfg),
            "experiment": cfg.experiment, "state_dim": system.state_dim,
            "combine": settings.combine, "grid_dir": str(cfg.grid_dir), "subsystems": entries}
    save_checkpoint(cfg.checkpoint_path, meta, nets)
    atomic_write_text(Path(cfg.checkpoint_path) / "report.md", format_report(meta))
    return meta


def main(args) -> int:
    """Entry point of ``ndclf fit``."""
    from ndclf.config import load_config

    cfg = load_config(args.config, args.overrides)
    try:
        meta = fit_config(cfg, progress=not args.no_progress,
                          overwrite=getattr(args, "overwrite", False))
    except FileNotFoundError as exc:
        print(f"ndclf fit: {exc}", file=sys.stderr)
        return 1
    print(format_report(meta))
    print(f"wrote {cfg.checkpoint_path}/dclf.json")
    return 0
