"""The run folder's rules: one writer at a time, no silent overwrite, resume only the same run.

* :func:`run_lock` — a lock file ``<run_dir>.lock`` (beside the folder) taken with
  ``O_CREAT | O_EXCL``, holding the owner's identity: ``<pid> <host> <start> <boot>``, the start
  time of the process (clock ticks after boot, ``/proc/<pid>/stat`` field 22) and the boot id
  (``/proc/sys/kernel/random/boot_id``), so a pid reused by an unrelated process (after a
  reboot, in another container) does not pass for the owner. A second ``ndclf train`` on the
  same folder is refused while the owner lives; a lock left by a dead process (or by a pid now
  running another process) is taken over, and so is an empty or unparseable lock file older
  than :data:`LOCK_GRACE` seconds (its writer died between creating and writing it); a lock
  file that cannot be read is refused, naming it. ``train`` itself takes the lock too
  (re-entrant within one process). :func:`lock_owner` says who holds a folder.
* :func:`check_run_folder` — a folder that already holds a trained run (``checkpoint.pt`` or
  ``result.json``) is refused unless ``resume`` (continue it) or ``overwrite`` (replace it).
* :func:`config_changes` — on resume, the resolved config must equal the saved ``config.yaml``
  except for a larger (or equal) ``rl.frames`` and the cosmetic ``rl.progress``; and its
  fingerprint (W's files, the system's source, the resolved env settings: :func:`run_config`)
  must match.

All checks only read; :func:`clear_run_folder` (for ``overwrite``) is the one function that
deletes, and the command calls it only after every check passed.
"""

from __future__ import annotations

import os
import shutil
import socket
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Optional

import yaml

from ndclf.rl.run_config import RunConfig

#: fields that may differ on resume (path in the resolved config, or a section's one-element
#: prefix -> rule); the ``study:`` section only plans runs (a study's overrides land in ``rl``)
RESUMABLE = {("rl", "frames"): "larger", ("rl", "progress"): "any", ("rl", "tb_images"): "any",
             ("study",): "any"}
#: sections that are free-form mappings, not settings dataclasses: a key present on one side
#: only is a change there (elsewhere it is a setting added to the code since the run started,
#: whose default keeps the run's behaviour, the project's rule for extending configs)
FREE_FORM = (("rl", "env"), ("full_grid", "solver"))
#: files whose presence marks a run that trained
RUN_MARKERS = ("checkpoint.pt", "result.json")


class RunFolderError(ValueError):
    """The run folder is in use, holds a run that would be overwritten, or resume changes it."""


def lock_path(run_dir: str | os.PathLike) -> Path:
    """``<run_dir>.lock``."""
    run_dir = Path(run_dir)
    return run_dir.with_name(run_dir.name + ".lock")


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs. A zombie (it has exited; its parent has not yet reaped it)
    does not: its lock is stale. The zombie check reads ``/proc`` where there is one."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:  # not a pid this system can have
        return False
    try:  # /proc/<pid>/stat: "pid (comm) state ..."; comm may hold spaces and parentheses
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


#: seconds an empty or unparseable lock file is taken for one being written (its creator
#: writes its identity right after creating it); older, it is stale
LOCK_GRACE = 10.0


def _start_time(pid: int) -> str | None:
    """Process ``pid``'s start time in clock ticks after boot (``/proc/<pid>/stat`` field 22),
    as text; None where it cannot be read."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _boot_id() -> str:
    """This boot's id (``/proc/sys/kernel/random/boot_id``), ``-`` where there is none."""
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip() or "-"
    except OSError:
        return "-"


def _identity() -> str:
    """This process's lock line: ``<pid> <host> <start> <boot>``."""
    pid = os.getpid()
    return f"{pid} {socket.gethostname()} {_start_time(pid) or '-'} {_boot_id()}\n"


@dataclass(frozen=True)
class LockOwner:
    """Who a lock file names: ``pid``, ``host``, ``start`` (process start, clock ticks after
    boot) and ``boot`` (boot id); ``start``/``boot`` None in a lock written before they were
    recorded, ``pid`` None when the file was empty or unparseable."""

    path: Path
    pid: Optional[int]
    host: Optional[str] = None
    start: Optional[str] = None
    boot: Optional[str] = None

    def describe(self) -> str:
        """``process <pid> on host <host>`` (``an unknown process`` without a pid)."""
        if self.pid is None:
            return "an unknown process (empty lock file)"
        return f"process {self.pid}" + (f" on host {self.host}" if self.host else "")

    def alive(self) -> bool:
        """Whether the named process still runs and is the one that wrote the lock: the pid
        runs, and where the lock records a start time of this boot, the pid's start time
        matches it (else the pid was reused). An empty lock counts as alive while younger than
        :data:`LOCK_GRACE` seconds."""
        if self.pid is None:
            try:
                age = time.time() - self.path.stat().st_mtime
            except OSError:
                return False
            return age < LOCK_GRACE
        if self.pid == os.getpid():
            return True
        if not _alive(self.pid):
            return False
        if self.boot not in (None, "-") and self.boot != _boot_id() and _boot_id() != "-":
            return False  # written before a reboot: its process is gone
        if self.start not in (None, "-"):
            now = _start_time(self.pid)
            if now is not None and now != self.start:
                return False  # the pid now runs another process
        return True


class LockFileError(RunFolderError):
    """A run folder's lock file exists but cannot be read (permissions, not a file)."""


def _read_owner(path: Path) -> Optional[LockOwner]:
    """The owner a lock file names (None: there is no lock file).

    Raises:
        LockFileError: the file exists but cannot be read.
    """
    try:
        text = path.read_text()
    except (FileNotFoundError, NotADirectoryError):  # no lock file (or no folder for one)
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise LockFileError(f"lock file {path} cannot be read ({exc}); delete it if no process "
                            f"uses the run folder {path.with_suffix('')}") from None
    fields = text.split()
    try:
        pid = int(fields[0])
    except (ValueError, IndexError):
        return LockOwner(path, None)
    if pid <= 0:
        return LockOwner(path, None)
    return LockOwner(path, pid, *(fields[1:4] + [None] * (3 - len(fields[1:4]))))


def lock_owner(run_dir: str | os.PathLike) -> Optional[LockOwner]:
    """The live process (other than this one) holding ``run_dir``'s lock, or None: no lock
    file, a stale one, or this process's own.

    Raises:
        LockFileError: the lock file cannot be read.
    """
    owner = _read_owner(lock_path(run_dir).resolve())
    if owner is None or owner.pid == os.getpid() or not owner.alive():
        return None
    return owner


def _in_use(run_dir, owner: LockOwner) -> RunFolderError:
    return RunFolderError(f"run folder {Path(run_dir)} is in use by {owner.describe()} (lock "
                          f"{owner.path}); wait for it to finish, or delete the lock file if no "
                          f"such process runs")


#: lock files this process holds -> how many nested ``run_lock`` blocks hold each
_HELD: dict[Path, int] = {}


@contextmanager
def run_lock(run_dir: str | os.PathLike) -> Iterator[Path]:
    """Hold the run folder's lock for the ``with`` block (see module docstring). Re-entrant in
    one process: a nested ``run_lock`` on a folder this process already holds (``ndclf train``
    locks, then calls ``train``, which locks too) shares the lock, and only the outermost block
    releases it.

    Raises:
        RunFolderError: another live process holds it (names the process and the lock file),
            or the lock's folder cannot be created (names it and ``rl.log_dir``).
        LockFileError: the lock file cannot be read.
    """
    path = lock_path(run_dir).resolve()
    if _HELD.get(path):
        _HELD[path] += 1
        try:
            yield path
        finally:
            _HELD[path] -= 1
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunFolderError(f"cannot create the run folder's parent {path.parent} "
                             f"({exc.strerror or exc}); set rl.log_dir to a folder that can be "
                             f"created") from None
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            owner = _read_owner(path)
            if owner is None:
                continue  # released just now
            if owner.pid != os.getpid() and not owner.alive():
                path.unlink(missing_ok=True)  # stale: its owner died (or its pid was reused)
                continue
            raise _in_use(run_dir, owner) from None
        except OSError as exc:
            raise RunFolderError(f"cannot create the lock file {path} ({exc.strerror or exc}); "
                                 f"set rl.log_dir to a writable folder") from None
        with os.fdopen(fd, "w") as fh:
            fh.write(_identity())
        break
    else:
        raise RunFolderError(f"run folder {Path(run_dir)}: its lock {path} changed hands three "
                             f"times while being taken; try again")
    _HELD[path] = 1
    try:
        yield path
    finally:
        del _HELD[path]
        path.unlink(missing_ok=True)


def holds_run(run_dir: str | os.PathLike) -> bool:
    """True when ``run_dir`` holds a trained run (a checkpoint or a result record)."""
    return any((Path(run_dir) / name).exists() for name in RUN_MARKERS)


def _flatten(data: Any, prefix: tuple = ()) -> dict:
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            out.update(_flatten(v, prefix + (k,)))
        return out or {prefix: {}}
    return {prefix: data}


def run_config(cfg: RunConfig, to_dict) -> dict:
    """What a run folder's ``config.yaml`` holds: the resolved config (``to_dict(cfg)``) and
    ``fingerprint`` (:func:`ndclf.rl.fingerprint.run_fingerprint`: W's file hashes, the system's
    source, the resolved env settings), the same dict its resume is compared with."""
    from ndclf.rl.fingerprint import run_fingerprint
    return {**to_dict(cfg), "fingerprint": run_fingerprint(cfg)}


def config_changes(saved: dict, new: dict) -> list[str]:
    """Differences between two resolved configs that a resume may not make, as
    ``"rl.gamma: 0.9 -> 0.99"`` lines (empty: the resume is allowed). A setting on one side
    only (added to the code after the run started) is not a change, except in the free-form
    sections :data:`FREE_FORM` (``rl.env``: a key typed on one side only). The ``fingerprint``
    entries are compared by :func:`~ndclf.rl.fingerprint.fingerprint_changes` (a saved config
    without one, from before fingerprints, is legacy: accepted)."""
    from ndclf.rl.fingerprint import fingerprint_changes
    changes = [f"fingerprint {c}" for c in fingerprint_changes(saved.get("fingerprint"),
                                                                new.get("fingerprint"))]
    saved = {k: v for k, v in saved.items() if k != "fingerprint"}
    new = {k: v for k, v in new.items() if k != "fingerprint"}
    a, b = _flatten(saved), _flatten(new)
    for key in sorted(set(a) | set(b), key=str):
        old, cur = a.get(key, "<absent>"), b.get(key, "<absent>")
        if old == cur:
            continue
        if (key not in a or key not in b) and not any(key[:len(p)] == p for p in FREE_FORM):
            continue  # a setting the code added (or dropped) since: its default keeps the run
        rule = RESUMABLE.get(key, RESUMABLE.get(key[:1]))
        if rule == "any":
            continue
        if rule == "larger" and isinstance(old, int) and isinstance(cur, int) and cur >= old:
            continue
        note = " (a resume may only raise it)" if rule == "larger" else ""
        changes.append(f"{'.'.join(map(str, key))}: {old!r} -> {cur!r}{note}")
    return changes


def check_run_folder(run_dir: str | os.PathLike, resolved: dict, *, resume: bool,
                     overwrite: bool, view=None) -> None:
    """Refuse what would lose or falsify a record (module docstring); reads only.

    Args:
        run_dir: the run folder. resolved: the new resolved config as plain data.
        resume: continue the run (needs its checkpoint and an unchanged config).
        overwrite: replace an existing run.
        view: ``config -> config``, the part of both configs a resume compares (None: all; the
            study passes :func:`ndclf.study.results.comparable`, which leaves out the sections
            the run's W does not come from).
    Raises:
        RunFolderError: naming the folder, the conflicting fields or the flag to pass.
    """
    run_dir = Path(run_dir)
    if resume and overwrite:
        raise RunFolderError("--resume and --overwrite exclude each other: resume continues the "
                             "run, overwrite replaces it")
    owner = lock_owner(run_dir)  # another live process writes there: say so first
    if owner is not None and not _HELD.get(lock_path(run_dir).resolve()):
        raise _in_use(run_dir, owner)
    if resume:
        if not (run_dir / "checkpoint.pt").is_file():
            raise RunFolderError(f"--resume: no checkpoint to resume from in {run_dir}")
        saved_path = run_dir / "config.yaml"
        if not saved_path.is_file():
            raise RunFolderError(f"--resume: {saved_path} is missing, so the run's settings are "
                                 f"unknown; start a new run with --overwrite")
        try:
            saved = yaml.safe_load(saved_path.read_text())
        except yaml.YAMLError as exc:
            raise RunFolderError(f"--resume: {saved_path} is not valid YAML ({exc})") from None
        saved = saved if isinstance(saved, dict) else {}
        if view is not None:  # compare only what the run's numbers depend on
            saved = {**view(saved), "fingerprint": saved.get("fingerprint")}
            resolved = {**view(resolved), "fingerprint": resolved.get("fingerprint")}
        changes = config_changes(saved, resolved)
        if changes:
            raise RunFolderError(
                f"--resume: the config differs from the run's saved {saved_path} (a resume may "
                f"only raise rl.frames): " + "; ".join(changes)
                + ". Start a new run (another rl.seed or experiment) or pass --overwrite")
        return
    if holds_run(run_dir) and not overwrite:
        raise RunFolderError(f"run folder {run_dir} already holds a run (checkpoint or result); "
                             f"pass --resume to continue it or --overwrite to replace it")


def clear_run_folder(run_dir: str | os.PathLike) -> None:
    """Delete the run folder's contents (``--overwrite``, after every check passed)."""
    run_dir = Path(run_dir)
    if run_dir.is_dir():
        shutil.rmtree(run_dir)
