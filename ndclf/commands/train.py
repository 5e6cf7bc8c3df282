"""``ndclf train CONFIG [--set rl.gamma=0.9 ...] [--resume | --overwrite]``: train one RL run.

Loads and validates the config, checks everything that can fail before anything is written (RL
and env settings; W loaded and matched against the system: files, system name, state dimension;
the run folder: in use, already holding a run, or resumed with a changed config), takes the run
folder's lock (:mod:`ndclf.rl.run_folder`), writes the resolved config beside the run
(``<log_dir>/<experiment>/<rl.run_name>/config.yaml``, see ``RLSettings.run_name``), trains, and
ends by printing ``final eval: success_rate=<float> mean_return=<float> frames=<int>``.
"""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    """Arguments of ``ndclf train``."""
    parser.add_argument("config", help="experiment YAML file (e.g. configs/dubins.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a config value, e.g. --set rl.gamma=0.9 (repeatable)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run from its last checkpoint (only rl.frames may grow)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a run that already exists in the run folder")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def load_shaping_potential(cfg):
    """W for ``rl.shaping``, loaded and checked against the config's system, or None.

    Raises:
        ConfigError: a missing, truncated or foreign file (names it; never torch's hints), a W of
            another system or state dimension.
    """
    from ndclf.config import ConfigError
    from ndclf.rl.train import ShapingSourceError, check_shaping_source, load_potential

    if cfg.rl.shaping == "none":
        return None
    try:
        check_shaping_source(cfg)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc
    except (ValueError, KeyError, TypeError, OSError) as exc:  # dclf.json unreadable
        raise ConfigError(f"rl.shaping={cfg.rl.shaping!r}: {_source_label(cfg)} is not a valid "
                          f"checkpoint ({_short(exc)}); re-run `ndclf fit CONFIG`") from None
    try:
        W = load_potential(cfg)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc
    except Exception as exc:  # noqa: BLE001 - torch.load/json raise many kinds; name the file
        raise ConfigError(f"rl.shaping={cfg.rl.shaping!r}: cannot load W from "
                          f"{_source_label(cfg)}: {_short(exc)}; re-create it (`ndclf fit "
                          f"CONFIG`, or `ndclf solve CONFIG` for grids)") from None
    _check_potential(cfg, W)
    return W


def _source_label(cfg) -> str:
    from ndclf.rl.train import shaping_source
    return str(shaping_source(cfg))


def _short(exc: Exception) -> str:
    """The first line of an exception's message, without torch's ``weights_only`` advice."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    for marker in ("weights_only", "Weights only load failed"):
        if marker in text:
            text = text.split(marker)[0].rstrip(" .(") or "not a torch checkpoint"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _check_potential(cfg, W) -> None:
    from ndclf.config import ConfigError
    from ndclf.systems import get_system

    system = get_system(cfg.system)
    meta = getattr(W, "metadata", None) or {}
    name = meta.get("system") if isinstance(meta, dict) else None
    if name is None:
        name = getattr(W, "system_name", None) or None
    where = f"rl.shaping={cfg.rl.shaping!r} ({_source_label(cfg)})"
    if name and name != system.name:
        raise ConfigError(f"{where}: W was made for system {name!r}, but the config's system is "
                          f"{system.name!r}; point checkpoint_dir at {system.name}'s networks")
    dim = getattr(W, "state_dim", None)
    if dim is None and hasattr(W, "grid"):
        dim = W.grid.ndim
    if dim is not None and int(dim) != system.state_dim:
        raise ConfigError(f"{where}: W takes {dim}-dimensional states, but system "
                          f"{system.name!r} has {system.state_dim}")


def preflight_checks(cfg, resume: bool = False, overwrite: bool = False, view=None):
    """Every check before anything is written; returns ``(run_dir, W)`` (W None unshaped)."""
    from ndclf.config import ConfigError, field_message, to_dict
    from ndclf.rl.run_folder import RunFolderError, check_run_folder, run_config
    from ndclf.rl.train import ShapingSourceError, preflight, run_dir_for

    try:
        preflight(cfg, check_source=False)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc
    except ValueError as exc:
        raise ConfigError(field_message("rl", exc, _rl_fields())) from exc
    W = load_shaping_potential(cfg)
    run_dir = run_dir_for(cfg)
    try:
        check_run_folder(run_dir, run_config(cfg, to_dict), resume=resume, overwrite=overwrite,
                         view=view)
    except RunFolderError as exc:
        raise ConfigError(str(exc)) from exc
    return run_dir, W


def _rl_fields():
    import dataclasses

    from ndclf.rl.settings import RLSettings
    return [f.name for f in dataclasses.fields(RLSettings)]


def record(cfg, run_dir, overwrite: bool = False) -> None:
    """Write the resolved config with its fingerprint (:func:`ndclf.rl.run_folder.run_config`)
    as ``config.yaml``; after an ``overwrite``, into an emptied folder. Both happen holding the
    run folder's lock (re-entrant: a caller that holds it already keeps it), so a folder is
    never cleared under a run another process is writing.

    Raises:
        ConfigError: another live process holds the folder's lock.
    """
    import yaml

    from ndclf.config import ConfigError, to_dict
    from ndclf.files import atomic_write_text
    from ndclf.rl.run_folder import (RunFolderError, clear_run_folder, holds_run, run_config,
                                     run_lock)

    try:
        with run_lock(run_dir):
            if overwrite and holds_run(run_dir):
                clear_run_folder(run_dir)
            atomic_write_text(run_dir / "config.yaml",
                              yaml.safe_dump(run_config(cfg, to_dict), sort_keys=False))
    except RunFolderError as exc:
        raise ConfigError(str(exc)) from exc


def prepare(cfg, resume: bool = False, overwrite: bool = False, view=None):
    """Preflight checks (as :class:`ConfigError`) and the resolved config record; returns the
    run folder. The lock is held only while recording (:func:`record`): a caller that goes on
    to train holds it around both (:func:`run_training`, the study's worker). ``view``: what a
    resume compares (:func:`ndclf.rl.run_folder.check_run_folder`)."""
    run_dir, _ = preflight_checks(cfg, resume, overwrite, view)
    record(cfg, run_dir, overwrite)
    return run_dir


def run_training(cfg, resume: bool = False, overwrite: bool = False) -> int:
    """Check, lock the run folder, record, train and print the final line; returns 0."""
    from ndclf.config import ConfigError
    from ndclf.rl.run_folder import RunFolderError, run_lock
    from ndclf.rl.train import train

    run_dir, W = preflight_checks(cfg, resume, overwrite)
    try:
        lock = run_lock(run_dir)
        lock.__enter__()
    except RunFolderError as exc:
        raise ConfigError(str(exc)) from exc
    try:
        from ndclf.config import to_dict
        from ndclf.rl.run_folder import check_run_folder, run_config
        try:  # again under the lock: another process may have finished a run meanwhile
            check_run_folder(run_dir, run_config(cfg, to_dict), resume=resume,
                             overwrite=overwrite)
        except RunFolderError as exc:
            raise ConfigError(str(exc)) from exc
        record(cfg, run_dir, overwrite)
        print(f"run folder: {run_dir}  (tensorboard --logdir {run_dir.parent})", file=sys.stderr)
        result = train(cfg, resume=resume, potential=W)
    finally:
        lock.__exit__(None, None, None)
    print(f"TensorBoard logs: {result.run_dir}  (view: tensorboard --logdir {result.run_dir.parent})")
    print(result.summary_line())
    return 0


def main(args) -> int:
    """Entry point of ``ndclf train``."""
    from ndclf.config import load_config

    overrides = list(args.overrides)
    if args.no_progress:
        overrides.append("rl.progress=false")
    cfg = load_config(args.config, overrides)
    return run_training(cfg, resume=args.resume, overwrite=getattr(args, "overwrite", False))
