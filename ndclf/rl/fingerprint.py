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
* ``grids``: per grid file, :func:`grid_digest`: its content hash, dtype, shape, solve settings
  and block statistics. A grid solved again on another CPU differs from the recorded one in
  its last bits, so its content hash differs; :func:`fingerprint_changes` then accepts it when
  :func:`grids_close` says it is the same grid within tolerance (:data:`GRID_RTOL`), and names
  a real change (other settings, or values beyond the tolerance) as before. Records without
  ``grids`` are compared by hash alone.
* ``system``: the system's name and, for a user's own system (``file.py:function`` or
  ``package.module:function``), the SHA-256 of the model file's source and of every module it
  imports from its own folder or the config's folder, recursively (``modules``); built-in
  systems are part of the package (``"source": "built-in"``; its code is the record's commit,
  :mod:`ndclf.provenance`).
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

from ndclf.rl.run_config import RunConfig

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


#: grids are equal *within tolerance* when their solve settings are equal and every block
#: statistic of :func:`grid_digest` agrees within ``GRID_RTOL · scale + GRID_ATOL`` (scale: the
#: larger max |V| of the two). Rounding on another CPU (other SIMD paths, FMA, reduction
#: order) moves a solved grid by a few float32 ulps per node (~1e-7 of its scale; 1e-6 after
#: the accumulation of a march); a change of what is solved (target, horizon, box, scheme,
#: shape) moves it by far more than 1e-4 of its scale, or changes the settings.
GRID_RTOL = 1e-4
GRID_ATOL = 1e-12
#: at most this many blocks in :func:`grid_digest` (each axis split into equal parts)
GRID_BLOCKS = 256


def _load_grid(path: Path):
    """``(values, metadata)`` of a grid file (FileNotFoundError; ValueError if not a grid)."""
    import torch
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
        return data["values"], json.loads(data["metadata"])
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise ValueError(f"{path}: not a grid file ({exc})") from None


def _blocks(values) -> dict:
    """Block statistics of a grid's values: each axis split into up to ``k`` equal parts
    (``k = floor(GRID_BLOCKS ** (1 / ndim))``, at most the axis's nodes); per block the mean,
    min and max (lists, C order of the blocks), and ``scale`` = max |V|. Non-finite nodes
    are counted (``nonfinite``) and left out of the statistics."""
    import itertools

    import numpy as np
    import torch
    v = values.detach().to(dtype=torch.float64).cpu().numpy()
    finite = np.isfinite(v)
    k = max(1, int(GRID_BLOCKS ** (1.0 / max(v.ndim, 1)) + 1e-9))
    edges = [np.array_split(np.arange(n), min(k, n)) for n in v.shape]
    means, mins, maxs = [], [], []
    for parts in itertools.product(*edges):
        idx = np.ix_(*parts)
        block, ok = v[idx], finite[idx]
        if ok.any():
            b = block[ok]
            means.append(float(b.mean()))
            mins.append(float(b.min()))
            maxs.append(float(b.max()))
        else:
            means.append(None)
            mins.append(None)
            maxs.append(None)
    scale = float(np.abs(v[finite]).max()) if finite.any() else 0.0
    return {"parts": [len(e) for e in edges], "mean": means, "min": mins, "max": maxs,
            "scale": scale, "nonfinite": int((~finite).sum())}


def grid_digest(path: Path) -> dict:
    """What a record keeps of a grid file it depends on: ``{"sha256"`` (the content hash,
    :func:`grid_content_sha256`), ``"dtype"``, ``"shape"``, ``"settings"`` (the file's metadata
    without its timings: the solve's settings, grid, discount, target…), ``"blocks"``
    (:func:`_blocks`)``}``, so that a re-solve on another CPU can be compared *within
    tolerance* (:func:`grids_close`) rather than bit for bit. ``{"sha256": "missing"}`` for a
    missing file, ``{"sha256": <bytes hash>}`` for a file that is not a grid."""
    try:
        values, meta = _load_grid(path)
    except FileNotFoundError:
        return {"sha256": MISSING}
    except ValueError:
        return {"sha256": file_sha256(path)}
    return {"sha256": grid_content_sha256(path), "dtype": str(values.dtype),
            "shape": list(values.shape), "settings": _without_volatile(meta),
            "blocks": _blocks(values)}


def grids_close(a: Optional[dict], b: Optional[dict]) -> bool:
    """Whether two :func:`grid_digest` results are the same grid within tolerance: equal
    content hashes, or equal dtype, shape, settings and non-finite count with every block's
    mean, min and max within ``GRID_RTOL · scale + GRID_ATOL`` (module constants)."""
    if not isinstance(a, dict) or not isinstance(b, dict):
        return False
    if a.get("sha256") == b.get("sha256") and a.get("sha256") not in (None, MISSING):
        return True
    if "blocks" not in a or "blocks" not in b:
        return False
    if (a["dtype"], a["shape"], a["settings"]) != (b["dtype"], b["shape"], b["settings"]):
        return False
    ba, bb = a["blocks"], b["blocks"]
    if ba.get("parts") != bb.get("parts") or ba.get("nonfinite") != bb.get("nonfinite"):
        return False
    tol = GRID_RTOL * max(abs(ba.get("scale", 0.0)), abs(bb.get("scale", 0.0))) + GRID_ATOL
    for key in ("mean", "min", "max"):
        xa, xb = ba.get(key) or [], bb.get(key) or []
        if len(xa) != len(xb):
            return False
        for x, y in zip(xa, xb):
            if (x is None) != (y is None) or (x is not None and abs(x - y) > tol):
                return False
    return True


def _w_hash(key: str, path: Path) -> str:
    return grid_content_sha256(path) if key.startswith("grid_dir/") else file_sha256(path)


def w_files(cfg: RunConfig, kind: str) -> dict[str, Path]:
    """``{key: path}`` of the files W of ``kind`` is read from: what its registry entry says
    (:attr:`ndclf.potentials.PotentialKind.files`)."""
    from ndclf.potentials import w_files as kind_files
    return kind_files(cfg, kind)


def _w_paths(cfg: RunConfig) -> dict[str, Path]:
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


def w_fingerprint(cfg: RunConfig) -> dict[str, str]:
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


#: at most this many own modules are followed from a model file (a guard, not a limit met)
MAX_OWN_MODULES = 200


def _module_file(base: Path, dotted: str) -> Optional[Path]:
    """The file of module ``dotted`` below ``base`` (``a/b.py`` or ``a/b/__init__.py``)."""
    if not dotted:
        return None
    stem = base.joinpath(*dotted.split("."))
    for cand in (stem.with_name(stem.name + ".py"), stem / "__init__.py"):
        if cand.is_file():
            return cand
    return None


def _imported(path: Path, roots: list[Path]) -> list[Path]:
    """The files of the modules ``path`` imports (``import a.b``, ``from a import b``, relative
    imports from its own folder) that lie in one of ``roots`` (and the ``__init__.py`` of the
    packages on the way). The ``ndclf`` package itself is left out (its code is the record's
    commit, :mod:`ndclf.provenance`)."""
    import ast
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (OSError, SyntaxError, ValueError, UnicodeDecodeError):
        return []
    wanted: list[tuple[Path, str]] = []  # (base folder, dotted name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            wanted += [(root, a.name) for a in node.names for root in roots]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the file's package folder, up level - 1 folders
                base = path.parent
                for _ in range(node.level - 1):
                    base = base.parent
                bases, mod = [base], node.module or ""
            else:
                bases, mod = roots, node.module or ""
            for base in bases:
                if mod:
                    wanted.append((base, mod))
                wanted += [(base, f"{mod}.{a.name}" if mod else a.name) for a in node.names]
    out: list[Path] = []
    for base, dotted in wanted:
        if dotted.split(".")[0] == "ndclf":
            continue
        parts = dotted.split(".")
        for i in range(1, len(parts) + 1):  # a.b imports a/__init__.py, then a/b
            found = _module_file(base, ".".join(parts[:i]))
            if found is not None and found not in out:
                out.append(found)
    return out


def own_modules(path: Path, roots: list[Path]) -> dict[str, str]:
    """``{file: sha256}`` of the modules a model file imports from ``roots`` (its own folder,
    the config's folder), recursively, the model file itself left out; ``file`` is the path
    relative to the first root holding it (POSIX). At most :data:`MAX_OWN_MODULES` files."""
    path = Path(path).resolve()
    roots = [Path(r).resolve() for r in roots]
    seen: dict[Path, None] = {}
    todo = [path]
    while todo and len(seen) < MAX_OWN_MODULES:
        for found in _imported(todo.pop(), roots):
            found = found.resolve()
            if found != path and found not in seen:
                seen[found] = None
                todo.append(found)
    out = {}
    for f in seen:
        root = next((r for r in roots if f.is_relative_to(r)), f.parent)
        out[f.relative_to(root).as_posix()] = file_sha256(f)
    return dict(sorted(out.items()))


def system_fingerprint(cfg: RunConfig) -> dict:
    """``{"name", "source"}``: ``"built-in"`` for the package's systems (and a bare name a
    caller's env factory stands for), else the SHA-256 of the model file (``"file"``: its
    name) and ``"modules"``: :func:`own_modules` of it, the modules it imports from its own
    folder or the config's folder (recursively), each by its SHA-256, so that a change of a
    helper module changes the fingerprint too."""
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
    roots = [path.resolve().parent]
    base = cfg.__dict__.get("_base_dir") if hasattr(cfg, "__dict__") else None
    if base:
        roots.append(Path(base))
    return {"name": name, "source": file_sha256(path), "file": path.name,
            "modules": own_modules(path, roots)}


def env_fingerprint(cfg: RunConfig) -> Optional[dict]:
    """The resolved env settings (``cfg.env_settings``, parsed from ``rl.env`` at load) as plain
    data (None for a system without an RL env, or a bare config object without them)."""
    try:
        settings = cfg.env_settings
    except (AttributeError, KeyError, TypeError, ValueError):
        return None
    if not dataclasses.is_dataclass(settings):
        return None
    return json.loads(json.dumps(dataclasses.asdict(settings), default=str))


def run_fingerprint(cfg: RunConfig) -> dict:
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
            # content hash, solve settings and block statistics of each grid, so that a grid
            # re-solved on another CPU is compared within tolerance (grids_close)
            fp["grids"] = {key: grid_digest(paths[key]) for key in on_disk}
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
        if key == "modules" and isinstance(osys[key], dict) and isinstance(nsys[key], dict):
            om, nm = osys[key], nsys[key]
            for mod in sorted(set(om) | set(nm)):
                if om.get(mod) != nm.get(mod):
                    what = ("now imported" if mod not in om else "no longer imported"
                            if mod not in nm else "source changed")
                    out.append(f"system.modules {mod}: {what}")
        elif osys[key] != nsys[key]:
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
    og = old.get("grids") if isinstance(old.get("grids"), dict) else {}
    ng = new.get("grids") if isinstance(new.get("grids"), dict) else {}
    if isinstance(ow, dict) and isinstance(nw, dict):
        for key in sorted(set(ow) & set(nw)):
            if nw[key] != MISSING and ow[key] not in (nw[key], nbytes.get(key)):
                if ow[key] != MISSING and grids_close(og.get(key), ng.get(key)):
                    continue  # the same grid within tolerance (re-solved on another CPU)
                out.append(f"W {key}: " + ("was missing" if ow[key] == MISSING
                                           else "content changed"))
    return out
