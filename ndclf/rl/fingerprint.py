"""Fingerprints of what a run's numbers depend on beyond its config: W's files and the system.

A run is reproducible from its resolved config only if the files W is read from and the system
definition are the ones it ran with. :func:`run_fingerprint` records them:

* ``W``: the SHA-256 of every file W comes from (``rl.shaping`` and, with a guide,
  ``rl.explore.potential``), keyed ``checkpoint_dir/<file>`` or ``grid_dir/<file>`` (relative, so
  a moved checkout keeps its fingerprints): ``dclf.json`` and the subsystem networks for
  ``dclf``; ``check.json`` too for ``dclf_certified``; ``dclf.json`` and the subsystem grids
  ``<name>.pt`` (``dclf_grid``) or ``reach_<name>.pt`` (``reach``); ``full.pt`` (``clvf``);
  ``reach_full.pt`` (``reach_full``). A missing file is recorded as ``"missing"``.
* ``system``: the system's name and, for a user's own system (``file.py:function`` or
  ``package.module:function``), the SHA-256 of the model file's source; built-in systems are
  part of the package (``"source": "built-in"``).
* ``env``: the resolved env settings (every field of the task's settings dataclass, defaults
  included), so a run whose ``rl.env`` was typed sparsely still names its dt, gains and limits.

The fingerprint goes into the run folder's ``config.yaml`` (``fingerprint:``), its
``result.json`` and a study's record; :func:`fingerprint_changes` names what differs. Records
written before fingerprints existed have none: they are *legacy*, accepted (callers say so).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Optional

#: the value recorded for a file W should come from that is not on disk
MISSING = "missing"
#: kinds of W read through ``<checkpoint_dir>/dclf.json``, and the prefix of the per-subsystem
#: file each needs besides it (None: the fitted networks named in dclf.json)
_DCLF_KINDS = {"dclf": None, "dclf_certified": None, "dclf_grid": "", "reach": "reach_"}
#: kinds of W read from one grid file in ``grid_dir``
_GRID_KINDS = {"clvf": "full.pt", "reach_full": "reach_full.pt"}


def file_sha256(path: Path) -> str:
    """The SHA-256 (hex) of a file's bytes, or :data:`MISSING`."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return MISSING
    return h.hexdigest()


def w_files(cfg, kind: str) -> dict[str, Path]:
    """``{key: path}`` of the files W of ``kind`` is read from (module docstring)."""
    ck, gd = Path(cfg.checkpoint_path), Path(cfg.grid_dir)
    out: dict[str, Path] = {}
    if kind in _GRID_KINDS:
        out[f"grid_dir/{_GRID_KINDS[kind]}"] = gd / _GRID_KINDS[kind]
    elif kind in _DCLF_KINDS:
        meta_path = ck / "dclf.json"
        out["checkpoint_dir/dclf.json"] = meta_path
        try:
            subs = json.loads(meta_path.read_text()).get("subsystems") or []
        except (OSError, ValueError, AttributeError):
            subs = []
        prefix = _DCLF_KINDS[kind]
        for e in subs if isinstance(subs, list) else []:
            if not isinstance(e, dict) or "name" not in e:
                continue
            if prefix is None:
                name = str(e.get("file") or f"{e['name']}.pt")
                out[f"checkpoint_dir/{name}"] = ck / name
            else:
                out[f"grid_dir/{prefix}{e['name']}.pt"] = gd / f"{prefix}{e['name']}.pt"
        if kind == "dclf_certified":
            out["checkpoint_dir/check.json"] = ck / "check.json"
    return out


def w_fingerprint(cfg) -> dict[str, str]:
    """``{key: sha256}`` of every file W is read from (shaping and guide potentials)."""
    kinds = [cfg.rl.shaping]
    explore = getattr(cfg.rl, "explore", None)
    if explore is not None and getattr(explore, "guide", "none") != "none":
        kinds.append(getattr(explore, "potential", None) or cfg.rl.shaping)
    files: dict[str, Path] = {}
    for kind in kinds:
        if kind and kind != "none":
            files.update(w_files(cfg, kind))
    return {key: file_sha256(path) for key, path in sorted(files.items())}


def _source_file(spec: str) -> Optional[Path]:
    """The Python file a non-built-in system spec is defined in (None if it cannot be found)."""
    from ndclf.systems.registry import is_file_spec
    target = spec.rsplit(":", 1)[0]
    if is_file_spec(spec):
        return Path(target)
    import importlib.util
    try:
        found = importlib.util.find_spec(target)
    except (ImportError, ValueError):
        return None
    return Path(found.origin) if found is not None and found.origin else None


def system_fingerprint(cfg) -> dict:
    """``{"name", "source"}``: ``"built-in"`` for the package's systems (and a bare name a
    caller's env factory stands for), else the SHA-256 of the model file (``"file"``: its
    name)."""
    from ndclf.systems import SYSTEM_NAMES
    spec = str(cfg.system)
    try:
        name = cfg.system_name
    except AttributeError:  # a bare config object (tests): the spec names it
        name = spec
    if spec in SYSTEM_NAMES or ":" not in spec:
        return {"name": name, "source": "built-in"}
    path = _source_file(spec)
    if path is None:
        return {"name": name, "source": MISSING, "file": spec}
    return {"name": name, "source": file_sha256(path), "file": path.name}


def env_fingerprint(cfg) -> Optional[dict]:
    """The resolved env settings (``cfg.env_settings``, parsed from ``rl.env`` at load) as plain
    data (None for a system without an RL env, or a bare config object without them)."""
    try:
        settings = cfg.env_settings
    except (AttributeError, KeyError, TypeError, ValueError):
        return None
    if not dataclasses.is_dataclass(settings):
        return None
    return json.loads(json.dumps(dataclasses.asdict(settings), default=str))


def run_fingerprint(cfg) -> dict:
    """``{"system", "env", "W"}`` of a run config (module docstring), computed once per config
    object (the W a run starts with is the W it ran with); a copy, as plain data."""
    if "_fingerprint" not in cfg.__dict__:
        cfg.__dict__["_fingerprint"] = {"system": system_fingerprint(cfg),
                                        "env": env_fingerprint(cfg), "W": w_fingerprint(cfg)}
    return json.loads(json.dumps(cfg.__dict__["_fingerprint"]))


def fingerprint_changes(old: Optional[dict], new: Optional[dict]) -> list[str]:
    """What differs between a recorded fingerprint and the current one, one line per key
    (``"W checkpoint_dir/x1_theta.pt: content changed"``, ``"env.dt: 0.01 -> 0.02"``); empty
    when they agree. Only keys both sides hold are compared (a field added to the env settings
    later keeps its behaviour through its default; W left out of a report is not compared); a
    current W file that is missing is not a change either (nothing to compare it with).
    ``old`` None (a legacy record): no changes."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return []
    out = []
    osys, nsys = old.get("system") or {}, new.get("system") or {}
    for key in sorted(set(osys) & set(nsys)):
        if osys[key] != nsys[key]:
            what = "model file source changed" if key == "source" else \
                f"{osys[key]!r} -> {nsys[key]!r}"
            out.append(f"system.{key}: {what}")
    oenv, nenv = old.get("env"), new.get("env")
    if isinstance(oenv, dict) and isinstance(nenv, dict):
        for key in sorted(set(oenv) & set(nenv)):
            if oenv[key] != nenv[key]:
                out.append(f"env.{key}: {oenv[key]!r} -> {nenv[key]!r}")
    ow, nw = old.get("W"), new.get("W")
    if isinstance(ow, dict) and isinstance(nw, dict):
        for key in sorted(set(ow) & set(nw)):
            if nw[key] != MISSING and ow[key] != nw[key]:
                out.append(f"W {key}: " + ("was missing" if ow[key] == MISSING
                                           else "content changed"))
    return out
