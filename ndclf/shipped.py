"""What ships inside the package, so that a built-in name works from any folder.

The wheel holds the repository's ``configs/*.yaml``, ``checkpoints/<system>/`` (the fitted
networks, KB each) and the small solved grids a built-in job reads (``grids/<experiment>/``,
at present the Dubins car's full minimum time to reach, 1.4 MB) under ``ndclf/data/``; in a
clone, ``ndclf/data/configs`` and ``ndclf/data/checkpoints`` are links to the repository's own
folders, so there is one copy of each file.

* :func:`resolve_config` turns a built-in name (``dubins``) into a config path: the current
  folder's ``configs/<name>.yaml`` or ``<name>.yaml`` when one exists (an edited copy wins), else
  the package's. A path that exists is returned as it is.
* :func:`seed_artifacts` copies the shipped fitted networks and grids of a built-in config into
  the current folder's ``checkpoint_dir`` and ``grid_dir`` when they are missing there, so that
  every write (checkpoints, runs, results) goes to the current folder and nothing is written
  inside the installed package.

Standard library only (floor 0): the config loader calls both.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from typing import Optional

DATA = Path(__file__).resolve().parent / "data"
CONFIGS = DATA / "configs"
CHECKPOINTS = DATA / "checkpoints"
GRIDS = DATA / "grids"


def builtin_names() -> tuple[str, ...]:
    """The names of the shipped configs (``dubins``, ``drone``, ``lunar_lander``), sorted."""
    return tuple(sorted(p.stem for p in CONFIGS.glob("*.yaml")))


def shipped_config(name: str) -> Optional[Path]:
    """The package's config of built-in ``name`` (None if there is none)."""
    path = CONFIGS / f"{name}.yaml"
    return path if path.is_file() else None


def _bare_name(text: str) -> Optional[str]:
    """``name`` for ``name``, ``name.yaml`` and ``configs/name.yaml``; None for anything else."""
    p = Path(text)
    parts = p.parts
    if len(parts) == 2 and parts[0] == "configs" and p.suffix == ".yaml":
        return p.stem
    if len(parts) == 1 and p.suffix in ("", ".yaml"):
        return p.stem
    return None


def resolve_config(path) -> Path:
    """The config file ``path`` names: itself when it exists; for a built-in name (``dubins``,
    ``dubins.yaml`` or ``configs/dubins.yaml``) that is not a file here, ``./configs/<name>.yaml``
    or ``./<name>.yaml`` when one exists, else the package's shipped config. Otherwise ``path``
    unchanged (the loader then says it does not exist)."""
    p = Path(path)
    if p.is_file():
        return p
    name = _bare_name(str(path))
    if name is None:
        return p
    for local in (Path("configs") / f"{name}.yaml", Path(f"{name}.yaml")):
        if local.is_file():
            return local
    return shipped_config(name) or p


def is_shipped(path) -> bool:
    """Whether ``path`` is one of the package's own configs."""
    try:
        return Path(path).resolve().parent == CONFIGS.resolve()
    except OSError:
        return False


def _copy_missing(src: Path, dst: Path) -> list[str]:
    """Copy every file of folder ``src`` that ``dst`` lacks (atomically, each); returns their
    names. Nothing when ``src`` is missing or is ``dst`` itself."""
    if not src.is_dir() or (dst.exists() and dst.resolve() == src.resolve()):
        return []
    from ndclf.files import atomic_write

    copied = []
    for f in sorted(src.iterdir()):
        target = dst / f.name
        if f.is_file() and not target.exists():
            dst.mkdir(parents=True, exist_ok=True)
            atomic_write(target, lambda tmp, f=f: shutil.copyfile(f, tmp))
            copied.append(f.name)
    return copied


def seed_artifacts(experiment: str, system: str, checkpoint_dir, grid_dir) -> None:
    """Copy the shipped fitted networks of ``system`` into ``checkpoint_dir`` when that folder
    has no ``dclf.json``, and the shipped grids of ``experiment`` into ``grid_dir`` (each file
    that is missing there); says on stderr what it copied. Relative folders are the current
    folder's."""
    ckpt = Path(checkpoint_dir)
    if not (ckpt / "dclf.json").is_file():
        copied = _copy_missing(CHECKPOINTS / system, ckpt)
        if copied:
            print(f"ndclf: copied the shipped fitted networks of {system} to {ckpt}{os.sep}",
                  file=sys.stderr)
    copied = _copy_missing(GRIDS / experiment, Path(grid_dir))
    if copied:
        print(f"ndclf: copied the shipped grid(s) {', '.join(copied)} of {experiment} to "
              f"{grid_dir}{os.sep}", file=sys.stderr)
