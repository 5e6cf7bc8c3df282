"""A prepared run: every check once, W loaded once, the training env built once.

``ndclf train``, ``ndclf study``'s workers and the examples take one path to a training run::

    prepared = prepare(cfg, resume=False, overwrite=False)   # checks; writes nothing
    with prepared.locked():                                   # the run folder's lock
        prepared.record()                                     # config.yaml (+ fingerprint)
        result = train(prepared)                              # ndclf.rl.train

:func:`prepare` checks, in this order, everything that can fail before work starts, each as a
:class:`~ndclf.validation.ConfigError` naming the field or file: the RL settings (and batch
sizes against ``rl.num_envs``), the env settings (by building the training env, which the run then
uses), the files W is read from (``rl.shaping``; the table :mod:`ndclf.rl.potentials`), W itself
(loaded once, matched against the config's system: name and state dimension), and the run
folder (in use by another process, holding a run, or resumed with a changed
config: :func:`ndclf.rl.run_folder.check_run_folder`).
"""

from __future__ import annotations

import dataclasses
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Optional

from ndclf.rl.potentials import (ShapingSourceError, check_shaping_source, load_potential,
                                 potential_mismatch, shaping_source)
from ndclf.rl.run_folder import (RunFolderError, check_run_folder, clear_run_folder, holds_run,
                                 run_config, run_lock)
from ndclf.rl.run_config import RunConfig
from ndclf.validation import ConfigError, field_message, to_dict

EnvFactory = Callable[[int, int], "object"]  # (num_envs, seed) -> EnvBase

__all__ = ["PreparedRun", "prepare", "check_run", "run_dir_for", "default_env_factory",
           "check_rl_settings", "load_checked_potential", "record_config", "EnvFactory",
           "RunConfig"]


def run_dir_for(cfg: RunConfig) -> Path:
    """``<rl.log_dir>/<experiment>/<rl.run_name>``: ``<algo>-<shaping>-seed<k>``, with the
    combination inserted before the seed when ``rl.combine`` is not the shaping kind's default."""
    return Path(cfg.rl.log_dir) / cfg.experiment / cfg.rl.run_name


def default_env_factory(cfg: RunConfig) -> EnvFactory:
    """``(num_envs, seed) -> make_env(cfg.system, num_envs, cfg.env_settings, device, seed)``
    (the env settings the config parsed ``rl.env`` into at load)."""
    def factory(num_envs: int, seed: int):
        from ndclf.rl.envs import make_env
        return make_env(cfg.system, num_envs, settings=cfg.env_settings, device=cfg.rl.device,
                        seed=seed)
    return factory


def check_rl_settings(cfg: RunConfig) -> None:
    """``rl`` itself: every field's check, the collector batch a multiple of ``num_envs``
    (:func:`ndclf.rl.agent.frames_per_batch`), no setting without effect
    (:meth:`~ndclf.rl.settings.RLSettings.idle_settings`; those named in
    ``cfg.__dict__["_idle_ok"]``, a study's shared settings it warned about, pass), and a
    memory estimate within the machine's (:func:`ndclf.rl.costs.check_run_costs`).

    Raises:
        ConfigError: ``rl.<field>: …``.
    """
    from ndclf.rl.agent import frames_per_batch
    from ndclf.rl.settings import idle_message
    try:
        cfg.rl.validate()
        frames_per_batch(cfg.rl)
    except ConfigError:
        raise
    except ValueError as exc:
        raise _rl_error(exc) from exc
    allowed = getattr(cfg, "__dict__", {}).get("_idle_ok", ())  # a study's warned ones
    for name, why in cfg.rl.idle_settings():
        if name not in allowed:
            raise ConfigError(idle_message(cfg.rl, name, why))
    from ndclf.rl.costs import check_run_costs
    check_run_costs(cfg)  # replay buffer, env batches, evaluation: above the machine's memory


def _rl_error(exc: ValueError) -> ConfigError:
    """``exc`` as ``rl.<field>: …`` where its message starts with an ``RLSettings`` field, else
    ``rl: …``."""
    from ndclf.rl.settings import RLSettings
    return ConfigError(field_message("rl", exc, [f.name for f in dataclasses.fields(RLSettings)]))


def _short(exc: Exception) -> str:
    """The first line of an exception's message, without torch's ``weights_only`` advice."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    for marker in ("weights_only", "Weights only load failed"):
        if marker in text:
            text = text.split(marker)[0].rstrip(" .(") or "not a torch checkpoint"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load_checked_potential(cfg: RunConfig):
    """W for ``rl.shaping`` (None for ``none``), loaded once and matched against the config's
    system.

    Raises:
        ConfigError: a missing, truncated or foreign file (names it and the command that makes
            it; never torch's hints), a W of another system or state dimension.
    """
    if cfg.rl.shaping == "none":
        return None
    where = f"rl.shaping={cfg.rl.shaping!r}"
    try:
        check_shaping_source(cfg)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc
    except (ValueError, KeyError, TypeError, OSError) as exc:  # dclf.json unreadable
        raise ConfigError(f"{where}: {shaping_source(cfg)} is not a valid checkpoint "
                          f"({_short(exc)}); re-run `ndclf fit CONFIG`") from None
    try:
        W = load_potential(cfg)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc
    except Exception as exc:  # noqa: BLE001 - torch.load/json raise many kinds; name the file
        raise ConfigError(f"{where}: cannot load W from {shaping_source(cfg)}: {_short(exc)}; "
                          f"re-create it (`ndclf fit CONFIG`, or `ndclf solve CONFIG` for "
                          f"grids)") from None
    _check_potential_matches(cfg, W)
    return W


def _check_potential_matches(cfg: RunConfig, W) -> None:
    """W's system name (where it records one) and state dimension against ``cfg.system``."""
    from ndclf.systems import get_system

    problem = potential_mismatch(W, get_system(cfg.system))
    if problem:
        raise ConfigError(f"rl.shaping={cfg.rl.shaping!r} ({shaping_source(cfg)}): {problem}")


def _build_env(cfg: RunConfig, factory: EnvFactory):
    """``factory(rl.num_envs, rl.seed)``: builds the training env, which checks the env settings.

    Raises:
        ConfigError: ``rl.<field>: …`` or ``rl: …`` (a bad env setting or ``num_envs``).
    """
    try:
        return factory(cfg.rl.num_envs, cfg.rl.seed)
    except ConfigError:
        raise
    except ValueError as exc:
        raise _rl_error(exc) from exc


def check_run(cfg: RunConfig, env_factory: Optional[EnvFactory] = None) -> None:
    """The checks of :func:`prepare` that need no W loaded and no run folder: RL settings, env
    settings (the env is built and dropped) and the presence of the files W is read from (what
    a study's plan checks once per variant, before any run starts).

    Raises:
        ConfigError: naming the field, or the missing file and the command that makes it.
    """
    check_rl_settings(cfg)
    _build_env(cfg, env_factory or default_env_factory(cfg))
    try:
        check_shaping_source(cfg)
    except ShapingSourceError as exc:
        raise ConfigError(str(exc)) from exc


@dataclass
class PreparedRun:
    """A checked run, ready to train (:func:`prepare` makes it; :func:`ndclf.rl.train.train`
    consumes it).

    Attributes:
        cfg: the experiment config (``experiment``, ``system``, ``checkpoint_path``,
            ``grid_dir``, ``rl`` are read).
        run_dir: the run folder (:func:`run_dir_for`).
        potential: W of ``rl.shaping`` (None: unshaped), loaded once.
        env_factory: ``(num_envs, seed) -> EnvBase``, for the evaluation env and the raw
            training env.
        resume: continue from ``<run_dir>/checkpoint.pt``; overwrite: replace a finished run.
    """

    cfg: RunConfig
    run_dir: Path
    potential: object
    env_factory: EnvFactory
    resume: bool = False
    overwrite: bool = False
    view: Optional[Callable] = None
    _env: object = field(default=None, repr=False)

    def take_train_env(self):
        """The raw training env (``env_factory(rl.num_envs, rl.seed)``): the one built by the
        checks, handed out once; a second call builds another."""
        env, self._env = self._env, None
        if env is None:
            env = self.env_factory(self.cfg.rl.num_envs, self.cfg.rl.seed)
        return env

    def resolved_config(self) -> dict:
        """What ``config.yaml`` holds: the resolved config and its fingerprint
        (:func:`ndclf.rl.run_folder.run_config`)."""
        return run_config(self.cfg, to_dict)

    @contextmanager
    def locked(self) -> Iterator[Path]:
        """Hold the run folder's lock (re-entrant), and check the folder again under it: another
        process may have finished a run there meanwhile.

        Raises:
            ConfigError: another live process holds the lock, or the folder's state changed.
        """
        try:
            lock = run_lock(self.run_dir)
            path = lock.__enter__()
        except RunFolderError as exc:
            raise ConfigError(str(exc)) from exc
        try:
            self.check_folder()
            yield path
        finally:
            lock.__exit__(None, None, None)

    def check_folder(self) -> None:
        """The run folder against ``resume`` / ``overwrite`` (reads only).

        Raises:
            ConfigError: in use, holding a run, or resumed with changed settings.
        """
        try:
            check_run_folder(self.run_dir, self.resolved_config(), resume=self.resume,
                             overwrite=self.overwrite, view=self.view)
        except RunFolderError as exc:
            raise ConfigError(str(exc)) from exc

    def record(self) -> None:
        """Write ``config.yaml`` (resolved config + fingerprint) atomically; after an
        ``overwrite``, into an emptied folder. Both hold the run folder's lock (re-entrant), so a
        folder is never cleared under a run that another process is writing.

        Raises:
            ConfigError: another live process holds the folder's lock.
        """
        record_config(self.cfg, self.run_dir, self.overwrite)


def record_config(cfg: RunConfig, run_dir: Path, overwrite: bool = False) -> None:
    """:meth:`PreparedRun.record` for a config and folder (``config.yaml`` only)."""
    import yaml

    from ndclf.files import atomic_write_text
    try:
        with run_lock(run_dir):
            if overwrite and holds_run(run_dir):
                clear_run_folder(run_dir)
            atomic_write_text(run_dir / "config.yaml",
                              yaml.safe_dump(run_config(cfg, to_dict), sort_keys=False))
    except RunFolderError as exc:
        raise ConfigError(str(exc)) from exc


def prepare(cfg: RunConfig, *, resume: bool = False, overwrite: bool = False, view=None,
            env_factory: Optional[EnvFactory] = None, potential=None,
            check_folder: bool = True) -> PreparedRun:
    """Check everything that can fail before work starts (module docstring); write nothing.

    Args:
        cfg: an ``ExperimentConfig``.
        resume / overwrite: what the run does with an existing folder (exclusive).
        view: ``config -> config``, the part of both configs a resume compares (None: all; the
            study passes :func:`ndclf.study.results.comparable`).
        env_factory: ``(num_envs, seed) -> EnvBase`` (default :func:`default_env_factory`);
            tests use small envs.
        potential: W to shape with, already loaded (default: loaded here for ``rl.shaping``).
        check_folder: False skips the run-folder check (:meth:`PreparedRun.check_folder` runs
            it under the lock anyway).
    Returns:
        a :class:`PreparedRun`.
    Raises:
        ConfigError: naming the field, file or flag; FileNotFoundError: ``resume`` without a
            checkpoint when ``check_folder`` is False.
    """
    check_rl_settings(cfg)
    factory = env_factory or default_env_factory(cfg)
    env = _build_env(cfg, factory)  # checks the env settings; it is the run's training env
    if potential is None:
        potential = load_checked_potential(cfg)
    prepared = PreparedRun(cfg=cfg, run_dir=run_dir_for(cfg), potential=potential,
                           env_factory=factory, resume=resume, overwrite=overwrite, view=view,
                           _env=env)
    if check_folder:
        prepared.check_folder()
    elif resume and not (prepared.run_dir / "checkpoint.pt").is_file():
        raise FileNotFoundError(f"--resume: no checkpoint at {prepared.run_dir / 'checkpoint.pt'}")
    return prepared
