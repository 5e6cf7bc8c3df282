"""The kinds of W built from the decomposition's fitted networks or their grids: ``dclf``,
``dclf_grid``, ``dclf_certified`` (the paper's W = ΣVᵢ, or its max / smooth max).

All three read ``<checkpoint_path>/dclf.json`` (written by ``ndclf fit``), which names the
subsystems, their states, their networks and the CLVF decay rates γᵢ.
"""

from __future__ import annotations

import json
from pathlib import Path

from ndclf.potentials.registry import (GridJob, PotentialKind, ShapingSourceError,
                                       certified_level, register)

METADATA = "dclf.json"


def _meta_path(cfg) -> Path:
    return Path(cfg.checkpoint_path) / METADATA


def _subsystem_entries(cfg) -> list[dict]:
    """The ``subsystems`` of ``dclf.json`` that name a subsystem ([] when the file is missing
    or unreadable: its absence is reported by the check, not here)."""
    try:
        subs = json.loads(_meta_path(cfg).read_text()).get("subsystems") or []
    except (OSError, ValueError, AttributeError):
        return []
    return [e for e in subs if isinstance(e, dict) and "name" in e] if isinstance(subs, list) \
        else []


def network_files(cfg) -> dict[str, Path]:
    """``dclf.json`` and the subsystem networks it names (``checkpoint_dir/<file>``)."""
    ck = Path(cfg.checkpoint_path)
    out = {f"checkpoint_dir/{METADATA}": ck / METADATA}
    for e in _subsystem_entries(cfg):
        name = str(e.get("file") or f"{e['name']}.pt")
        out[f"checkpoint_dir/{name}"] = ck / name
    return out


def _grid_files(cfg) -> dict[str, Path]:
    """``dclf.json`` and the solved subsystem grids ``grid_dir/<name>.pt`` it names."""
    gd = Path(cfg.grid_dir)
    out = {f"checkpoint_dir/{METADATA}": _meta_path(cfg)}
    for e in _subsystem_entries(cfg):
        out[f"grid_dir/{e['name']}.pt"] = gd / f"{e['name']}.pt"
    return out


def _certified_files(cfg) -> dict[str, Path]:
    out = network_files(cfg)
    out["checkpoint_dir/check.json"] = Path(cfg.checkpoint_path) / "check.json"
    return out


def clvf_grid_jobs(cfg) -> list[GridJob]:
    """The subsystem CLVF grids the networks are fitted to (``ndclf solve``, then ``fit``)."""
    return [GridJob(s.name, "clvf", s.name) for s in cfg.subsystems]


def _require_meta(cfg, shaping: str, fix: str) -> Path:
    path = _meta_path(cfg)
    if not path.is_file():
        raise ShapingSourceError(f"rl.shaping={shaping!r} needs {path}, which does not exist: "
                                 f"{fix}, or set rl.shaping=none")
    return path


def _check_dclf(cfg) -> None:
    _require_meta(cfg, "dclf", "run `ndclf fit CONFIG` (after `ndclf solve CONFIG`)")


def _check_dclf_grid(cfg) -> None:
    _require_meta(cfg, "dclf_grid", "run `ndclf solve CONFIG` and `ndclf fit CONFIG`")
    gdir = Path(cfg.grid_dir)
    missing = [str(gdir / f"{e['name']}.pt") for e in _subsystem_entries(cfg)
               if not (gdir / f"{e['name']}.pt").is_file()]
    if missing:
        raise ShapingSourceError(f"rl.shaping='dclf_grid' needs the solved subsystem grids; "
                                 f"missing: {', '.join(missing)} (run `ndclf solve CONFIG`)")


def _certified_combine(cfg) -> str:
    return cfg.rl.combine or json.loads(_meta_path(cfg).read_text()).get("combine", "sum")


def _required_level(cfg) -> float:
    """c of ``rl.shaping: dclf_certified`` (ShapingSourceError naming the fix when missing)."""
    combine = _certified_combine(cfg)
    level = certified_level(cfg, "network", combine)
    if level is None:
        path = Path(cfg.checkpoint_path) / "check.json"
        raise ShapingSourceError(f"rl.shaping='dclf_certified' needs the certified level of the "
                                 f"{combine!r} combination in {path}: run `ndclf check CONFIG`, "
                                 f"or set rl.shaping=dclf")
    return level


def _check_certified(cfg) -> None:
    _require_meta(cfg, "dclf_certified", "run `ndclf fit CONFIG` and `ndclf check CONFIG`")
    _required_level(cfg)


def _load_dclf(cfg, combine):
    from ndclf.neural import load_dclf
    return load_dclf(cfg.checkpoint_path, combine=combine)


def _load_dclf_grid(cfg, combine):
    from ndclf.neural import load_grid_dclf
    return load_grid_dclf(cfg.checkpoint_path, grid_dir=cfg.grid_dir, combine=combine)


def _load_certified(cfg, combine):
    from ndclf.control import CertifiedW
    from ndclf.neural import load_dclf
    return CertifiedW(load_dclf(cfg.checkpoint_path, combine=combine), _required_level(cfg))


def clvf_decay_rate(cfg, W=None) -> float:
    """The smallest γᵢ of the fitted subsystem CLVFs (``dclf.json``), 1/s."""
    from ndclf.neural.dclf import read_metadata
    return min(float(e["gamma"]) for e in read_metadata(cfg.checkpoint_path)["subsystems"])


DCLF = register(PotentialKind(
    "dclf", combine="sum", files=network_files, sections=(), grids=clvf_grid_jobs,
    load=_load_dclf, fix=lambda c: "run `ndclf fit CONFIG` (after `ndclf solve CONFIG`)",
    check=_check_dclf, fit=True, check_backend="network", controls=("dclf-sum", "dclf-max"),
    decay_rate=clvf_decay_rate))
DCLF_GRID = register(PotentialKind(
    "dclf_grid", combine="sum", files=_grid_files, sections=("solver", "subsystems"),
    grids=clvf_grid_jobs, load=_load_dclf_grid,
    fix=lambda c: "run `ndclf solve CONFIG` and `ndclf fit CONFIG`", check=_check_dclf_grid,
    fit=True, check_backend="grid", controls=("dclf_grid-sum", "dclf_grid-max"),
    decay_rate=clvf_decay_rate))
DCLF_CERTIFIED = register(PotentialKind(
    "dclf_certified", combine="sum", files=_certified_files, sections=(), grids=clvf_grid_jobs,
    load=_load_certified, fix=lambda c: "run `ndclf fit CONFIG` and `ndclf check CONFIG`",
    check=_check_certified, fit=True, certified=True, check_backend="network"))
