"""The potentials W a run can be shaped (or guided) by: one table, the only place a kind is named.

Each :class:`PotentialKind` says where its W comes from — the files it reads, the command that
makes them when they are missing, how it is loaded, the combination it uses by default — so
``rl.shaping``, ``rl.explore.potential``, the preflight checks and the loaders all dispatch
through :data:`KINDS`. A new potential is one entry here (plus its name in the ``Literal`` of
:attr:`ndclf.rl.settings.RLSettings.shaping`; a test checks that the two agree).

=================  ==========================================================  ==============
kind               W                                                           files
=================  ==========================================================  ==============
``dclf``           Σᵢ or maxᵢ of the fitted subsystem networks                 ``dclf.json``
``dclf_grid``      the same combination of the solved subsystem CLVF grids     ``<name>.pt``
``dclf_certified`` the neural DCLF clipped at its certified level c            ``check.json``
``clvf``           the full-dimensional CLVF grid                              ``full.pt``
``reach``          maxᵢ Tᵢ, the subsystems' minimum times to reach (s)         ``reach_<name>.pt``
``reach_full``     the full-system minimum time to reach (s)                   ``reach_full.pt``
=================  ==========================================================  ==============

Neural, grid and control layers are imported lazily (``rl`` sits above them; configs load fast).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import torch

from ndclf.rl.settings import default_combine

Tensor = torch.Tensor


class ShapingSourceError(FileNotFoundError):
    """The W that ``rl.shaping`` asks for is not on disk (names the missing file and the fix)."""


def _reach_fix(cfg, flag: str) -> str:
    """How to make the reach-time grids: ``ndclf solve`` writes those the config's ``reach:``
    section asks for (``flag``: ``"subsystems"`` or ``"full"``)."""
    reach = getattr(cfg, "reach", None)
    if reach is not None and getattr(reach, flag, False):
        return "run `ndclf solve CONFIG`"
    return (f"run `ndclf solve CONFIG` with `reach: {{{flag}: true}}` in the config (or "
            f"`ndclf control CONFIG --solve-reach`)")


def _metadata_file(cfg) -> Path:
    return Path(cfg.checkpoint_path) / "dclf.json"


def _certified_level(cfg, shaping: str = "dclf_certified") -> float:
    """c of ``rl.shaping: dclf_certified`` from ``<checkpoint_path>/check.json``."""
    path = Path(cfg.checkpoint_path) / "check.json"
    combine = cfg.rl.combine or json.loads(_metadata_file(cfg).read_text()).get("combine", "sum")
    try:
        level = json.loads(path.read_text())["results"]["network"][combine]["certified"]["level"]
    except (FileNotFoundError, KeyError, TypeError, json.JSONDecodeError):
        raise ShapingSourceError(f"rl.shaping='dclf_certified' needs the certified level of the "
                                 f"{combine!r} combination in {path}: run `ndclf check CONFIG`, "
                                 f"or set rl.shaping=dclf") from None
    return math.inf if level is None else float(level)


# ---------------------------------------------------------------------------- loaders
def _load_dclf(cfg, combine):
    from ndclf.neural import load_dclf
    return load_dclf(cfg.checkpoint_path, combine=combine)


def _load_dclf_grid(cfg, combine):
    from ndclf.neural import load_grid_dclf
    return load_grid_dclf(cfg.checkpoint_path, grid_dir=cfg.grid_dir, combine=combine)


def _load_dclf_certified(cfg, combine):
    from ndclf.control import CertifiedW
    from ndclf.neural import load_dclf
    return CertifiedW(load_dclf(cfg.checkpoint_path, combine=combine), _certified_level(cfg))


def _load_reach(cfg, combine):
    from ndclf.grid_solver.value_grid import ValueGrid
    from ndclf.neural.dclf import GridDCLF, read_metadata
    meta = read_metadata(cfg.checkpoint_path)
    grids = [ValueGrid.load(Path(cfg.grid_dir) / f"reach_{e['name']}.pt")
             for e in meta["subsystems"]]
    return GridDCLF(grids, [e["states"] for e in meta["subsystems"]], meta["state_dim"],
                    combine=combine or default_combine("reach"),
                    names=[e["name"] for e in meta["subsystems"]])


def _grid_loader(name: str):
    def load(cfg, combine):
        from ndclf.grid_solver.value_grid import ValueGrid
        return ValueGrid.load(Path(cfg.grid_dir) / name)
    return load


# ---------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class PotentialKind:
    """One kind of W.

    Attributes:
        name: the ``rl.shaping`` value.
        source: ``cfg -> Path``, the file whose absence means W cannot be built.
        fix: ``cfg -> str``, what to run when ``source`` is missing.
        load: ``(cfg, combine) -> W``, W on full states ``(B, n) -> (B,)`` (with
            ``value_and_grad`` for the controllers).
        subsystem_grids: prefix of the per-subsystem grid files it also needs (None: none).
        certified: it needs the certified level of ``ndclf check``.
    """

    name: str
    source: Callable
    fix: Callable
    load: Callable
    subsystem_grids: Optional[tuple[str, Callable]] = None
    certified: bool = False


KINDS: dict[str, PotentialKind] = {k.name: k for k in (
    PotentialKind("dclf", _metadata_file, lambda c: "run `ndclf fit CONFIG` (after `ndclf solve "
                  "CONFIG`)", _load_dclf),
    PotentialKind("dclf_grid", _metadata_file,
                  lambda c: "run `ndclf solve CONFIG` and `ndclf fit CONFIG`", _load_dclf_grid,
                  subsystem_grids=("", lambda c: "run `ndclf solve CONFIG`")),
    PotentialKind("clvf", lambda c: Path(c.grid_dir) / "full.pt",
                  lambda c: "add a `full_grid:` section and run `ndclf solve CONFIG`",
                  _grid_loader("full.pt")),
    PotentialKind("dclf_certified", _metadata_file,
                  lambda c: "run `ndclf fit CONFIG` and `ndclf check CONFIG`",
                  _load_dclf_certified, certified=True),
    PotentialKind("reach", _metadata_file,  # names the subsystems and their states
                  lambda c: f"run `ndclf fit CONFIG` and {_reach_fix(c, 'subsystems')}",
                  _load_reach,
                  subsystem_grids=("reach_", lambda c: _reach_fix(c, "subsystems"))),
    PotentialKind("reach_full", lambda c: Path(c.grid_dir) / "reach_full.pt",
                  lambda c: ("" if getattr(c, "full_grid", None) is not None else
                             "add a `full_grid:` section and ") + _reach_fix(c, "full"),
                  _grid_loader("reach_full.pt")),
)}


def kind_of(shaping: str) -> PotentialKind:
    """The table entry of ``shaping`` (ValueError naming the allowed kinds)."""
    try:
        return KINDS[shaping]
    except KeyError:
        allowed = ", ".join(repr(k) for k in ("none", *KINDS))
        raise ValueError(f"rl.shaping must be one of {allowed}; got {shaping!r}") from None


def shaping_source(cfg) -> Optional[Path]:
    """The file W is read from for ``cfg.rl.shaping`` (None for ``"none"``)."""
    if cfg.rl.shaping == "none":
        return None
    return kind_of(cfg.rl.shaping).source(cfg)


def check_shaping_source(cfg) -> None:
    """Raise :class:`ShapingSourceError` if the files ``rl.shaping`` needs are missing."""
    if cfg.rl.shaping == "none":
        return
    kind = kind_of(cfg.rl.shaping)
    path = kind.source(cfg)
    if not path.is_file():
        raise ShapingSourceError(f"rl.shaping={cfg.rl.shaping!r} needs {path}, which does not "
                                 f"exist: {kind.fix(cfg)}, or set rl.shaping=none")
    if kind.subsystem_grids is not None:
        prefix, fix = kind.subsystem_grids
        meta = json.loads(path.read_text())
        gdir = Path(cfg.grid_dir)
        missing = [str(gdir / f"{prefix}{e['name']}.pt") for e in meta.get("subsystems", [])
                   if not (gdir / f"{prefix}{e['name']}.pt").is_file()]
        if missing:
            raise ShapingSourceError(
                f"rl.shaping={cfg.rl.shaping!r} needs the solved subsystem grids; missing: "
                f"{', '.join(missing)} ({fix(cfg)})")
    if kind.certified:
        _certified_level(cfg)


def load_potential(cfg) -> Optional[Callable[[Tensor], Tensor]]:
    """W for ``cfg.rl.shaping`` (None for ``"none"``), combined by ``rl.combine`` where it
    applies (None: the kind's default); the files are checked first."""
    check_shaping_source(cfg)
    if cfg.rl.shaping == "none":
        return None
    W = kind_of(cfg.rl.shaping).load(cfg, cfg.rl.combine)
    if getattr(W, "combine", None) == "smoothmax":
        W.temperature = float(cfg.rl.combine_temperature)
    return W


def potential_mismatch(W, system) -> Optional[str]:
    """Why ``W`` does not fit ``system`` (a ``ControlAffineSystem``), or None: the system name W
    records (``metadata["system"]`` or ``system_name``) differs, or its state dimension
    (``state_dim``, or a grid's ``ndim``) does. The message names both sides and the fix."""
    meta = getattr(W, "metadata", None) or {}
    name = meta.get("system") if isinstance(meta, dict) else None
    if name is None:
        name = getattr(W, "system_name", None) or None
    if name and name != system.name:
        return (f"W was made for system {name!r}, but the config's system is {system.name!r}; "
                f"point checkpoint_dir at {system.name}'s networks")
    dim = getattr(W, "state_dim", None)
    if dim is None and hasattr(W, "grid"):
        dim = W.grid.ndim
    if dim is not None and int(dim) != system.state_dim:
        return (f"W takes {int(dim)}-dimensional states, but system {system.name!r} has "
                f"{system.state_dim}")
    return None
