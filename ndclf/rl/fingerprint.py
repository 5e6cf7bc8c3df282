"""Fingerprints of what a run's numbers depend on beyond its config: W's files and the system.

A run is reproducible from its resolved config only if the files W is read from and the system
definition are the ones it ran with. :func:`run_fingerprint` records them:

* ``W``: the SHA-256 of every file W comes from (``rl.shaping`` and, with a guide,
  ``rl.explore.potential``), keyed ``checkpoint_dir/<file>`` or ``grid_dir/<file>`` (relative, so
  a moved checkout keeps its fingerprints): the files the kind's registry entry names
  (:attr:`ndclf.potentials.PotentialKind.files`: ``dclf.json`` and the subsystem networks for
  ``dclf``; ``check.json`` too for ``dclf_certified``; ``dclf.json`` and the subsystem grids
  ``<name>.pt`` for ``dclf_grid``; ``reach_<name>.pt`` for ``reach``; ``full.pt`` for ``clvf``;
  ``reach_full.pt`` for ``reach_full``). A missing file is recorded as ``"missing"``. A grid
  file (``grid_dir/…``, written by :meth:`~ndclf.grid_solver.value_grid.ValueGrid.save`) is
  hashed by what it holds, not by its bytes (:func:`grid_content_sha256`): its values and its
  metadata without the solve's timings, so solving the same grid again (a fresh clone runs
  ``ndclf solve``) keeps the records that read it.
* ``W_bytes``: the byte SHA-256 of those grid files, which records written before content hashes
  hold under ``W``; :func:`fingerprint_changes` accepts either.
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


#: metadata keys of a grid file that say how a solve went (timings, a progress bar), not what
#: it computed; left out of :func:`grid_content_sha256`, at any depth
_VOLATILE_GRID_KEYS = frozenset({"wall_time", "progress"})


def _without_volatile(node):
    if isinstance(node, dict):
        return {k: _without_volatile(v) for k, v in node.items() if k not in _VOLATILE_GRID_KEYS}
    if isinstance(node, list):
        return [_without_volatile(v) for v in node]
    return node


def grid_content_sha256(path: Path) -> str:
    """The SHA-256 (hex) of a grid file's content: its values (dtype, shape and bytes) and its
    metadata without the keys in :data:`_VOLATILE_GRID_KEYS`. Two solves that computed the same
    grid get the same hash whatever their wall time. A file that is not a grid file (or cannot
    be read as one) gets :func:`file_sha256`; a missing one :data:`MISSING`."""
    import torch
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
        values, meta = data["values"], json.loads(data["metadata"])
    except FileNotFoundError:
        return MISSING
    except Exception:  # not a ValueGrid file: fall back to its bytes
        return file_sha256(path)
    h = hashlib.sha256()
    h.update(f"{values.dtype}{tuple(values.shape)}".encode())
    h.update(values.detach().contiguous().numpy().tobytes())
    h.update(json.dumps(_without_volatile(meta), sort_keys=True, allow_nan=True).encode())
    return h.hexdigest()


def _w_hash(key: str, path: Path) -> str:
    return grid_content_sha256(path) if key.startswith("grid_dir/") else file_sha256(path)


def w_files(cfg, kind: str) -> dict[str, Path]:
    """``{key: path}`` of the files W of ``kind`` is read from: what its registry entry says
    (:attr:`ndclf.potentials.PotentialKind.files`)."""
    from ndclf.potentials import w_files as kind_files
    return kind_files(cfg, kind)


def _w_paths(cfg) -> dict[str, Path]:
    """``{key: path}`` of every file W is read from: the shaping potential's and, with a guide,
    the guide's."""
    kinds = [cfg.rl.shaping]
    explore = getattr(cfg.rl, "explore", None)
    if explore is not None and getattr(explore, "guide", "none") != "none":
        kinds.append(getattr(explore, "potential", None) or cfg.rl.shaping)
    files: dict[str, Path] = {}
    for kind in kinds:
        if kind and kind != "none":
            files.update(w_files(cfg, kind))
    return dict(sorted(files.items()))


def w_fingerprint(cfg) -> dict[str, str]:
    """``{key: sha256}`` of every file W is read from (shaping and guide potentials): grid files
    by their content (:func:`grid_content_sha256`), the others by their bytes."""
    return {key: _w_hash(key, path) for key, path in _w_paths(cfg).items()}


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
    """``{"system", "env", "W"}`` of a run config (module docstring), plus ``W_bytes`` when W
    reads grid files, computed once per config object (the W a run starts with is the W it ran
    with); a copy, as plain data."""
    if "_fingerprint" not in cfg.__dict__:
        paths = _w_paths(cfg)
        fp = {"system": system_fingerprint(cfg), "env": env_fingerprint(cfg),
              "W": {key: _w_hash(key, path) for key, path in paths.items()}}
        # the grid files' byte hashes, which records from before content hashes hold under W
        # (the files of checkpoint_dir are hashed by their bytes in W already)
        on_disk = {key: file_sha256(path) for key, path in paths.items()
                   if key.startswith("grid_dir/")}
        if on_disk:
            fp["W_bytes"] = on_disk
        cfg.__dict__["_fingerprint"] = fp
    return json.loads(json.dumps(cfg.__dict__["_fingerprint"]))


def fingerprint_changes(old: Optional[dict], new: Optional[dict]) -> list[str]:
    """What differs between a recorded fingerprint and the current one, one line per key
    (``"W checkpoint_dir/x1_theta.pt: content changed"``, ``"env.dt: 0.01 -> 0.02"``); empty
    when they agree. Only keys both sides hold are compared (a field added to the env settings
    later keeps its behaviour through its default; W left out of a report is not compared); a
    current W file that is missing is not a change either (nothing to compare it with). A
    recorded W hash matches the current file's content hash or, for a record written before
    grid files were hashed by content, its byte hash (``new["W_bytes"]``).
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
    # a record written before grid files were hashed by content holds their byte hashes
    nbytes = new.get("W_bytes") if isinstance(new.get("W_bytes"), dict) else {}
    if isinstance(ow, dict) and isinstance(nw, dict):
        for key in sorted(set(ow) & set(nw)):
            if nw[key] != MISSING and ow[key] not in (nw[key], nbytes.get(key)):
                out.append(f"W {key}: " + ("was missing" if ow[key] == MISSING
                                           else "content changed"))
    return out
