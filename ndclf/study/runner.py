"""Run a study: every (variant × seed) through the same ``train`` as ``ndclf train``.

:func:`plan_study` loads the config, builds every run's config (study overrides, then the
command line's ``--set``, then the variant's overrides, then ``rl.seed`` / ``rl.log_dir`` /
``rl.progress``), checks all of them before anything runs (bad settings, missing W files, a
recorded result that is bad or stale: :class:`~ndclf.config.ConfigError` naming each record
and why, unless ``--rebuild``), and sorts the runs into finished (a valid
``runs/<variant>/seed<k>.json`` in the results folder whose settings and fingerprint match: this
is the record a fresh clone has) and pending. A record that differs only by a smaller
``rl.frames`` is pending too: raising a study's budget continues its runs (from their
checkpoints where the run folders still hold them) instead of refusing them. :func:`execute`
runs the pending ones on

* ``"local"``: a process pool (``spawn``), one run per worker process, one thread each;
* ``"ray"``: one Ray task per run with ``num_cpus=study.cpus_per_run`` (and ``num_gpus=1`` when
  ``rl.device`` is CUDA); ``ray.init(address)`` joins a cluster, no address starts a local one.
  Workers return the run's record to the driver, which writes the result files, so the results
  folder is on the driver's machine whatever the cluster.

Each worker takes the run folder's lock first. A run whose folder another process holds (a
second study on the same variant, say) goes to the end of the queue, so the free runs start
first, and is then waited for. The worker resumes a killed run from its checkpoint
(``train(cfg, resume=True)``) when the run folder holds one written with the same settings and
fingerprint, returns a run finished meanwhile as it is, else starts it afresh.
:func:`summarize` then writes ``summary.json``, ``table.md``, the plots and the all-systems
``../summary.json``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Callable, Optional, Sequence

from ndclf.files import atomic_write_text
from ndclf.study import results as res


#: seconds a run waits for a run folder's lock held by another process before it gives up
#: (``ndclf study --lock-timeout``); a run of the study beside it may take hours
LOCK_TIMEOUT = 12 * 3600.0


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: everything a worker needs (picklable, plain data).

    Attributes:
        config_path: the experiment YAML (absolute); overrides: all ``key=value`` overrides of
            the run; variant, seed: what it is; cwd: the driver's working directory (relative
            paths in the config resolve against it); gpus: GPUs a Ray task asks for;
            rebuild: the run replaces a bad or stale record (``--rebuild``), and its run folder
            where that holds a checkpoint of other settings; defer_if_busy: a run folder locked
            by another process makes the worker raise :class:`RunBusy` at once instead of
            waiting (the driver puts the run at the end of the queue, to wait there);
            lock_timeout: seconds the worker waits for a lock held by another process before
            the run fails (``--lock-timeout``); idle_ok: ``rl`` settings without effect in
            this run that the study's shared settings gave it (warned about when planned, so
            not refused: :meth:`~ndclf.rl.settings.RLSettings.idle_settings`).
    """

    config_path: str
    overrides: tuple
    variant: str
    seed: int
    cwd: str
    gpus: float = 0.0
    rebuild: bool = False
    defer_if_busy: bool = False
    lock_timeout: float = LOCK_TIMEOUT
    idle_ok: tuple = ()

    @property
    def label(self) -> str:
        """``<variant>/seed<k>``."""
        return f"{self.variant}/seed{self.seed}"


@dataclass
class StudyPlan:
    """A planned study: the base config, its study settings, the runs, where results go."""

    config_path: str
    cfg: object
    variants: list
    results_dir: Path
    log_root: Path
    pending: list[RunSpec] = field(default_factory=list)
    finished: dict = field(default_factory=dict)  # (variant, seed) -> record
    #: pending runs whose record was made at a smaller ``rl.frames`` (continued, not refused)
    extended: set = field(default_factory=set)
    #: pending runs that replace a bad or stale record (``--rebuild``): (variant, seed) -> why
    rebuilt: dict = field(default_factory=dict)
    #: finished records without a fingerprint (written before fingerprints): accepted as they are
    legacy: int = 0
    #: write the all-systems ``<results>/../summary.json`` (not when ``--results`` names the
    #: folder: nothing is written outside it)
    aggregate: bool = True
    #: records on disk of a planned variant at seeds the plan does not name (``--seeds`` or the
    #: variant's own seeds leave them out): variant -> sorted seeds; reported, not read
    unplanned: dict = field(default_factory=dict)

    @property
    def study(self):
        """The ``study:`` settings."""
        return self.cfg.study

    @property
    def total(self) -> int:
        """Runs in the study: finished or pending, each (variant, seed) once (while a study
        runs, a run that just finished is in both until :func:`execute` returns)."""
        return len({(s.variant, s.seed) for s in self.pending} | set(self.finished))


# ---------------------------------------------------------------------------- the worker
def _resume_conflicts(cfg, run_dir: Path) -> list[str]:
    """Why ``cfg`` may not resume the checkpoint in ``run_dir`` (empty: it may, the resume rule
    of ``ndclf train --resume``: the same settings, or a larger ``rl.frames``): no checkpoint,
    no readable ``config.yaml``, or the settings and fingerprint changes that are not allowed."""
    import yaml

    from ndclf.config import to_dict
    from ndclf.rl.checkpoint import has_checkpoint
    from ndclf.rl.run_folder import config_changes, run_config
    if not has_checkpoint(run_dir):
        return ["no checkpoint"]
    try:
        old = yaml.safe_load((run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return ["config.yaml missing or unreadable"]
    if not isinstance(old, dict):
        return ["config.yaml is not a mapping"]
    new = run_config(cfg, to_dict)
    return config_changes({**res.comparable(old), "fingerprint": old.get("fingerprint")},
                          {**res.comparable(new), "fingerprint": new["fingerprint"]})


#: seconds between two tries at a run folder's lock held by another process
LOCK_POLL = 5.0
#: seconds between two "still waiting" lines
LOCK_REPORT_EVERY = 600.0


class RunBusy(RuntimeError):
    """A run's folder is locked by another live process (a study beside this one on the same
    variant, or ``ndclf train``): raised by :func:`run_one` for a spec with ``defer_if_busy``,
    so that the driver starts the other runs first and comes back to this one."""


class LockWaitTimeout(RuntimeError):
    """A run waited ``lock_timeout`` seconds for its run folder's lock and gave up."""


@contextmanager
def _wait_for_lock(run_dir: Path, label: str, poll: float = LOCK_POLL, wait: bool = True,
                   timeout: float = LOCK_TIMEOUT, report_every: float = LOCK_REPORT_EVERY,
                   clock: Callable[[], float] = time.monotonic):
    """Hold the run folder's lock for the block, waiting while another live process holds it
    (another study or ``ndclf train`` on the same run: once it is done, this one finds the run
    finished or resumable instead of clearing it under a writer). Says that it waits and for
    whom (the holder's pid, host and lock file), again every ``report_every`` seconds, and gives
    up after ``timeout`` seconds. ``wait=False``: raise :class:`RunBusy` instead of waiting.

    Raises:
        RunBusy: ``wait`` is False and the lock is held.
        LockWaitTimeout: still held after ``timeout`` seconds (names the holder).
        LockFileError: the lock file cannot be read (refused at once, not waited on).
    """
    from ndclf.rl.run_folder import LockFileError, RunFolderError, run_lock
    start = clock()
    said = None
    while True:
        try:
            lock = run_lock(run_dir)
            lock.__enter__()
        except LockFileError:
            raise
        except RunFolderError as exc:
            if not wait:
                raise RunBusy(str(exc)) from None
            waited = clock() - start
            if waited >= timeout:
                raise LockWaitTimeout(
                    f"gave up after waiting {waited:.0f} s for the lock: {exc} (the wait limit "
                    f"is ndclf study --lock-timeout, {timeout:g} s)") from None
            if said is None or clock() - said >= report_every:
                what = "waiting" if said is None else f"still waiting ({waited:.0f} s)"
                print(f"[{label}] {what}: {exc}; gives up after {timeout:g} s "
                      f"(--lock-timeout)", file=sys.stderr, flush=True)
                said = clock()
            time.sleep(min(poll, max(timeout - waited, 0.0)) or poll)
            continue
        break
    try:
        yield
    finally:
        lock.__exit__(None, None, None)


def run_one(spec: RunSpec) -> dict:
    """Train one run (resuming it from its checkpoint where possible) and return its record
    ``{"variant", "seed", "system", "config", "result", "resumed", "resume_reason",
    "provenance", "fingerprint"}`` (``result``: the run's ``result.json``, evaluation curve and
    provenance included; ``resume_reason``: :func:`resume_reason`, None when not resumed;
    ``provenance``: the run's, :func:`ndclf.provenance.provenance`; ``fingerprint``: W's files,
    the system's source and the resolved env settings it ran with). One thread.

    The run folder's lock is taken first, waiting while another process holds it (or, with
    ``spec.defer_if_busy``, raising :class:`RunBusy`), and held while the folder is read,
    cleared (a run killed before its first checkpoint) and trained in.

    Raises:
        RunBusy: ``spec.defer_if_busy`` and another process holds the run folder's lock.
        RuntimeError: the run folder holds a checkpoint of other settings (and not
            ``spec.rebuild``), or the run did not finish.
    """
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch
    torch.set_num_threads(1)
    if spec.cwd and os.path.isdir(spec.cwd):
        os.chdir(spec.cwd)
    from ndclf.config import load_config, to_dict
    from ndclf.rl.fingerprint import run_fingerprint
    from ndclf.rl.records import read_result
    from ndclf.rl.run import prepare, run_dir_for
    from ndclf.rl.train import train

    cfg = load_config(spec.config_path, list(spec.overrides))
    cfg.__dict__["_idle_ok"] = tuple(spec.idle_ok)  # warned about by the plan
    run_dir = run_dir_for(cfg)
    # Everything below holds the run folder's lock: it is read, cleared and trained in by one
    # process at a time (another study on the same folder waits, then finds the run done).
    with _wait_for_lock(run_dir, spec.label, wait=not spec.defer_if_busy,
                        timeout=spec.lock_timeout):
        conflicts = _resume_conflicts(cfg, run_dir)
        resume = not conflicts
        done = read_result(run_dir) if resume else None
        finished_by_other = done is not None and bool(done.get("finished")) and \
            int(done.get("total_frames", 0)) >= cfg.rl.frames
        reason = resume_reason(run_dir, cfg.rl.frames, finished_by_other) if resume else None
        if finished_by_other:
            result = done  # finished meanwhile (e.g. by a study running beside this one)
        else:
            # a run killed before its first checkpoint has nothing to resume: start it afresh;
            # one with a checkpoint of other settings is replaced only with --rebuild
            if not resume and (run_dir / "checkpoint.pt").is_file() and not spec.rebuild:
                raise RuntimeError(
                    f"{spec.label}: run folder {run_dir} holds a checkpoint of other settings "
                    f"({'; '.join(conflicts[:4])}); pass --rebuild to replace it, or give this "
                    f"study run folders of its own (--set study.log_dir=DIR)")
            prepared = prepare(cfg, resume=resume, overwrite=not resume and run_dir.exists(),
                               view=res.comparable)  # the resume rule of _resume_conflicts
            prepared.record()
            train(prepared)
            result = read_result(run_dir)
    if result is None or not result.get("finished"):
        raise RuntimeError(f"{spec.label}: train returned but {run_dir}/result.json is not "
                           f"marked finished")
    from ndclf.provenance import provenance
    return {"variant": spec.variant, "seed": spec.seed, "system": res.system_label(cfg),
            "config": to_dict(cfg), "result": result, "resumed": resume,
            "resume_reason": reason, "provenance": result.get("provenance") or provenance(),
            "fingerprint": result.get("fingerprint") or run_fingerprint(cfg)}


def resume_reason(run_dir: Path, frames: int, finished_by_other: bool) -> str:
    """Why a study's worker resumed a run instead of starting it (the record's
    ``resume_reason``): another process finished it meanwhile (another study lane or ``ndclf
    train``), its budget was raised (the checkpoint's ``config.yaml`` has a smaller
    ``rl.frames`` than ``frames``), or it was stopped before it finished (a study stopped,
    killed or restarted) and continues from its checkpoint."""
    import yaml
    if finished_by_other:
        return ("finished by another process (another study lane or ndclf train on the same run "
                "folder); this record is that run's")
    try:
        old = yaml.safe_load((run_dir / "config.yaml").read_text()) or {}
        old_frames = int((old.get("rl") or {}).get("frames"))
    except (OSError, ValueError, TypeError, AttributeError, yaml.YAMLError):
        old_frames = None
    try:
        at = int(json.loads((run_dir / "checkpoint.json").read_text()).get("frames"))
    except (OSError, ValueError, TypeError, AttributeError):
        at = None
    where = f" at {at} frames" if at is not None else ""
    if old_frames is not None and old_frames < frames:
        return f"budget raised: rl.frames {old_frames} -> {frames}, continued from the " \
               f"checkpoint{where}"
    return f"stopped before it finished (study stopped, killed or restarted): continued from " \
           f"the checkpoint{where}"


def _init_worker() -> None:
    """Set up a pool worker: one thread, and a watchdog that ends the worker when the driver
    process dies (killed, crashed), so that no run goes on training unrecorded."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch
    torch.set_num_threads(1)
    _exit_with_parent()


def _exit_with_parent() -> None:
    """Start a daemon thread that waits on the parent process's sentinel and ends this process
    (``os._exit``) the moment the parent is gone. Checkpoints are written atomically, so the run
    resumes from its last one; its lock file is detected as stale by the next study."""
    import multiprocessing as mp
    import threading

    parent = mp.parent_process()
    if parent is None:  # not a multiprocessing child (e.g. a Ray worker): nothing to watch
        return

    def watch() -> None:
        parent.join()
        os._exit(70)

    threading.Thread(target=watch, name="ndclf-parent-watchdog", daemon=True).start()


class StudyStopped(Exception):
    """The driver received SIGTERM (or SIGHUP): running runs were stopped, finished ones are
    recorded; the same command continues the study. ``signum``: the signal's number."""

    def __init__(self, signum: int):
        import signal
        self.signum = int(signum)
        super().__init__(f"stopped by {signal.Signals(signum).name}")


def _stop_on_signals():
    """Turn SIGTERM / SIGHUP into :class:`StudyStopped` in the main thread while a study runs (so
    its pool is torn down instead of the driver vanishing). Returns a function restoring the
    previous handlers; a no-op off the main thread."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    def handler(signum, frame):
        raise StudyStopped(signum)

    previous = {getattr(signal, n): signal.signal(getattr(signal, n), handler)
                for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)}

    def restore() -> None:
        for sig, h in previous.items():
            signal.signal(sig, h)
    return restore


# ---------------------------------------------------------------------------- planning
def run_overrides(cfg, variant, seed: int, cli_overrides: Sequence[str], log_root: Path
                  ) -> list[str]:
    """All overrides of one run, in the order they apply (later wins): the study's shared
    ``overrides``, the command line's ``--set``, the variant's, then seed, log folder and
    progress bar (set by the runner)."""
    return [*cfg.study.overrides, *cli_overrides, *variant.override_list(),
            f"rl.seed={seed}", f"rl.log_dir={json.dumps(str(log_root / variant.name))}",
            "rl.progress=false"]


def _shared_idle(cfg, variant, run_cfg, say: bool = True) -> tuple:
    """The ``rl`` settings without effect in ``variant``'s runs
    (:meth:`~ndclf.rl.settings.RLSettings.idle_settings`) that the variant's own overrides do
    not set: the config's or the study's shared settings, idle for this variant only. Each is
    warned about once, here, and returned (the runs accept them); one the variant sets itself is
    refused by the run's checks, as ``ndclf train`` refuses it."""
    from ndclf.rl.settings import idle_message
    keys = [item.split("=", 1)[0].strip() for item in variant.override_list()]
    shared = []
    for name, why in run_cfg.rl.idle_settings():
        path = f"rl.{name}"
        if any(path == k or path.startswith(k + ".") for k in keys):
            continue  # the variant's own setting: refused
        shared.append(name)
        if say:
            print(f"study {cfg.experiment}: variant {variant.name!r}: warning: "
                  f"{idle_message(run_cfg.rl, name, why)} (set by the config or the study's "
                  f"shared overrides, not by this variant)", file=sys.stderr)
    return tuple(shared)


def _preflight_message(cfg) -> Optional[str]:
    """What ``ndclf train`` would reject about ``cfg`` before work starts, or None: the RL and
    env settings and the files W is read from (:func:`ndclf.rl.run.check_run`; W is loaded
    only by the run itself)."""
    from ndclf.rl.run import check_run
    try:
        check_run(cfg)
    except ValueError as exc:  # ConfigError, ShapingSourceError's message names the fix
        return str(exc)
    return None


def plan_study(config_path: str, cli_overrides: Sequence[str] = (),
               variant_names: Optional[Sequence[str]] = None,
               preflight_runs: bool = True, *, rebuild: bool = False,
               results_dir: Optional[str] = None) -> StudyPlan:
    """Load, check and plan a study (see the module docstring); writes nothing.

    Every record of the planned variants' seeds is read and validated
    (:func:`~ndclf.study.results.load_run`) and compared with the run it stands for: its
    settings (:func:`~ndclf.study.results.comparable`) and its fingerprint (W's files, the
    system's source, the resolved env settings; a record without one is legacy and accepted,
    counted in ``plan.legacy``). A bad or stale record is refused, naming its path and why,
    unless ``rebuild``: then exactly those runs are pending again (``plan.rebuilt``).

    Args:
        preflight_runs: False skips the checks that only matter for running (the files W is
            read from, the env settings): for reporting on recorded runs, e.g. on a machine
            without the grids.
        rebuild: re-run the bad and stale records instead of refusing them.
        results_dir: the results folder given on the command line (``--results``): it wins
            over ``study.results_dir``, and nothing is written outside it (no all-systems
            ``../summary.json``).

    Raises:
        ConfigError: no ``study:`` section, an unknown variant name, ``rl.seed`` in the
            command line's overrides, a run config that fails validation or
            preflight (naming the variant), or bad or stale records (without ``rebuild``).
    """
    from ndclf.config import ConfigError, load_config, to_dict
    from ndclf.rl.fingerprint import fingerprint_changes, run_fingerprint

    for o in cli_overrides:  # rl.log_dir is honoured (the run folders' root derives from it)
        if o.split("=", 1)[0].strip() == "rl.seed":
            raise ConfigError(f"--set {o}: rl.seed is set by the study for every run (seeds come "
                              f"from --seeds, study.seeds, study.first_seed and a variant's own "
                              f"seeds / first_seed)")
    path = str(Path(config_path).resolve())
    cfg = load_config(path, list(cli_overrides))
    if cfg.study is None:
        raise ConfigError(f"{config_path}: no `study:` section (variants, seeds, criterion); "
                          f"see ndclf/study_settings.py")
    study = cfg.study
    try:
        variants = study.select(list(variant_names) if variant_names else None)
    except KeyError as exc:
        raise ConfigError(f"--variants: {exc.args[0]}") from exc
    folder = results_dir or study.results_dir
    results = Path(folder or Path("results") / res.system_label(cfg))
    log_root = Path(study.log_dir or Path(cfg.rl.log_dir) / "study")
    plan = StudyPlan(config_path=config_path, cfg=cfg, variants=variants,
                     results_dir=results, log_root=log_root, aggregate=results_dir is None)
    cwd = os.getcwd()
    refused: list[str] = []
    largest = None  # (bytes, variant, costs) of the run with the largest memory estimate
    for v in variants:
        now_fp = None
        for i, seed in enumerate(study.seeds_of(v)):  # the variant's own seeds, if it names any
            ov = run_overrides(cfg, v, seed, cli_overrides, log_root)
            try:
                run_cfg = load_config(path, ov)
            except ConfigError as exc:
                raise ConfigError(f"study variant {v.name!r}: {exc}") from exc
            # settings other than the seed are the same for every seed: check them once
            if i == 0:
                idle_ok = _shared_idle(cfg, v, run_cfg, say=preflight_runs)
            run_cfg.__dict__["_idle_ok"] = idle_ok
            if i == 0:
                if preflight_runs:
                    msg = _preflight_message(run_cfg)
                    if msg:
                        raise ConfigError(f"study variant {v.name!r}: {msg}")
                    from ndclf.rl.costs import run_costs
                    costs = run_costs(run_cfg)
                    size = sum(b for b, _, _ in costs.values())
                    if largest is None or size > largest[0]:
                        largest = (size, v.name, costs)
                now_fp = run_fingerprint(run_cfg)
            json_path = res.run_paths(results, v.name, seed)[1]
            rec, problem = res.load_run(results, v.name, seed)
            why = f"bad record: {problem}" if problem else None
            now = to_dict(run_cfg)
            if rec is not None:
                changed = fingerprint_changes(rec.get("fingerprint"), now_fp)
                if changed:
                    why = f"stale: its fingerprint differs ({'; '.join(changed[:6])})"
                elif res.budget_raised(rec["config"], now):
                    plan.extended.add((v.name, seed))  # continued to the raised budget below
                else:
                    diff = res.config_differences(res.comparable(rec["config"]),
                                                  res.comparable(now))
                    if diff:
                        why = f"stale: it was run with other settings ({', '.join(diff[:8])})"
                    else:
                        plan.finished[(v.name, seed)] = rec
                        plan.legacy += rec.get("fingerprint") is None
                        continue
            if why and not rebuild:
                refused.append(f"{json_path}: {why}")
                continue
            if why:
                plan.rebuilt[(v.name, seed)] = why
            gpus = 1.0 if str(run_cfg.rl.device).startswith("cuda") else 0.0
            plan.pending.append(RunSpec(path, tuple(ov), v.name, seed, cwd, gpus,
                                        rebuild=bool(why), idle_ok=idle_ok))
    if refused:
        raise ConfigError(
            f"study {cfg.experiment}: {len(refused)} record(s) cannot be used:\n  "
            + "\n  ".join(refused[:20]) + ("\n  …" if len(refused) > 20 else "")
            + "\npass --rebuild to re-run exactly these runs (each record is replaced when its "
              "new run finishes; a run folder holding a checkpoint of other settings is replaced "
              "too), rename the variant, or use another --results folder with run folders of "
              "its own (--set study.log_dir=DIR)")
    if largest is not None and plan.pending:
        from ndclf.rl.costs import cost_line
        print(f"study {cfg.experiment}: largest run (variant {largest[1]!r}), per worker: "
              f"{cost_line(largest[2])}", file=sys.stderr)
    plan.unplanned = unplanned_records(results, variants, study)
    # seed-major order: a study stopped part-way has covered every variant on its first seeds
    plan.pending.sort(key=lambda spec: spec.seed)
    return plan


def unplanned_records(results: Path, variants, study) -> dict:
    """Seeds of each variant recorded in ``results`` (:func:`~ndclf.study.results.recorded_seeds`)
    that the study's seeds for it (:meth:`seeds_of`) leave out: ``{variant: [seeds, sorted]}``,
    only the variants that have any. A report covers the planned seeds only, so these are named,
    not silently dropped."""
    out = {}
    for v in variants:
        planned = set(study.seeds_of(v))
        found = [k for k in res.recorded_seeds(results, v.name) if k not in planned]
        if found:
            out[v.name] = found
    return out


def unplanned_note(plan: "StudyPlan") -> Optional[str]:
    """One line naming the records this study's report leaves out (:func:`unplanned_records`),
    or None when there are none."""
    if not plan.unplanned:
        return None
    items = [f"{name} seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"
             for name, seeds in sorted(plan.unplanned.items())]
    n = sum(len(s) for s in plan.unplanned.values())
    return (f"note: {n} record(s) in {plan.results_dir} lie outside the seeds this study names "
            f"and are not in its table: {'; '.join(items)} (--seeds K, study.seeds or the "
            f"variant's own seeds / first_seed decide which seeds a report covers)")


# ---------------------------------------------------------------------------- execution
def _settle(spec: RunSpec, get_value: Callable, resubmit: Callable, on_done: Callable,
            on_error: Callable, on_busy: Callable) -> None:
    """Hand one ended run to the driver's callbacks: ``on_done(spec, get_value())``, or
    ``on_error(spec, exc)`` when the run (or ``on_done``) raised. A run that was busy
    (:class:`RunBusy`, which Ray wraps as the ``cause`` of its error) with
    ``spec.defer_if_busy`` is given to ``resubmit`` instead, as a spec whose worker waits for
    the lock this time, after ``on_busy(that spec, the RunBusy)``."""
    try:
        value = get_value()
    except Exception as exc:
        cause = getattr(exc, "cause", None)  # Ray's error is a RunBusy too, with its traceback
        busy = cause if isinstance(cause, RunBusy) else exc
        if isinstance(busy, RunBusy) and spec.defer_if_busy:
            later = replace(spec, defer_if_busy=False)
            on_busy(later, busy)
            resubmit(later)
        else:  # a failed run does not stop the others
            on_error(spec, exc)
        return
    try:
        on_done(spec, value)
    except Exception as exc:
        on_error(spec, exc)


#: times a run whose worker process died (killed, out of memory) is started again, from its
#: checkpoint where it has one, before it is reported failed
WORKER_DEATH_RETRIES = 2


def _worker_loop(conn) -> None:
    """A study worker process: run :func:`run_one` for each spec received on ``conn`` and send
    back ``("ok", record)`` or ``("error", exception)``; ends on ``None`` (or when the driver is
    gone: :func:`_init_worker`)."""
    _init_worker()
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            return
        if spec is None:
            return
        try:
            reply = ("ok", run_one(spec))
        except Exception as exc:  # the driver decides (busy: requeue; else: failed)
            reply = ("error", exc)
        try:
            conn.send(reply)
        except Exception:  # an exception that does not pickle: its type and message
            conn.send(("error", RuntimeError(f"{type(reply[1]).__name__}: {reply[1]}")))


class _Worker:
    """One worker process of :func:`_run_local` and the spec it runs (None: idle)."""

    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_loop, args=(child,), daemon=True,
                                name="ndclf-study-worker")
        self.proc.start()
        child.close()
        self.spec: Optional[RunSpec] = None

    def stop(self, force: bool) -> None:
        """Ask the process to end (``force``: terminate it) and reap it."""
        if force:
            self.proc.terminate()
        else:
            try:
                self.conn.send(None)
            except (OSError, ValueError):
                pass
        self.proc.join(timeout=10)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=10)
        self.conn.close()


def _run_local(specs: list[RunSpec], workers: int, on_done: Callable, on_error: Callable,
               on_busy: Callable = lambda spec, exc: None,
               on_lost: Optional[Callable] = None) -> None:
    """Run :func:`run_one` for every spec on ``workers`` ``spawn`` worker processes, calling
    ``on_done(spec, value)`` / ``on_error(spec, exc)`` in the driver as each ends; a spec whose
    run was busy (:class:`RunBusy`) is queued again, to wait, after ``on_busy(spec, exc)``.

    Each worker is a process of its own: one that dies (SIGKILL, the out-of-memory killer) loses
    only its run, which is queued again (it resumes from its last checkpoint: the lock its dead
    worker left is stale) after ``on_lost(spec, why)`` (default: a line on stderr), at most
    :data:`WORKER_DEATH_RETRIES`
    times, then reported failed; the other workers go on, and their runs are recorded. On any
    exception in the driver (Ctrl-C, :class:`StudyStopped`) the workers are terminated at once
    and no further spec starts; a worker whose driver dies ends itself (:func:`_init_worker`)."""
    import multiprocessing as mp
    from collections import deque
    from multiprocessing.connection import wait

    if on_lost is None:
        def on_lost(spec: RunSpec, why: str) -> None:
            print(f"[{spec.label}] {why}; queued again (it resumes from its last checkpoint)",
                  file=sys.stderr, flush=True)
    ctx = mp.get_context("spawn")
    queue = deque(specs)
    deaths: dict = {}
    pool: list[_Worker] = []
    try:
        while queue or any(w.spec is not None for w in pool):
            for w in [w for w in pool if w.spec is None and not w.proc.is_alive()]:
                pool.remove(w)  # an idle worker that ended (killed between two runs)
                w.conn.close()
            for w in [w for w in pool if w.spec is None] + [None] * (workers - len(pool)):
                if not queue:  # hand out queued runs: idle workers first, then new ones
                    break
                if w is None:
                    w = _Worker(ctx)
                    pool.append(w)
                w.spec = queue.popleft()
                try:
                    w.conn.send(w.spec)
                except OSError:  # it died just now: the loop below sees its sentinel
                    pass
            busy = {w.conn: w for w in pool if w.spec is not None}
            busy.update({w.proc.sentinel: w for w in pool if w.spec is not None})
            for ready in wait(list(busy)):
                w = busy[ready]
                if w.spec is None:  # its conn and its sentinel were both ready: handled
                    continue
                spec, w.spec = w.spec, None
                try:
                    status, value = w.conn.recv() if w.conn.poll() else (None, None)
                except (EOFError, OSError):
                    status, value = None, None
                if status is None:  # the process died with the run
                    w.proc.join(timeout=10)
                    pool.remove(w)
                    w.conn.close()
                    code = w.proc.exitcode
                    why = (f"its worker process {w.proc.pid} died "
                           f"({_exit_text(code)}) while running it")
                    deaths[spec.label] = deaths.get(spec.label, 0) + 1
                    if deaths[spec.label] > WORKER_DEATH_RETRIES:
                        on_error(spec, RuntimeError(
                            f"{why}, {deaths[spec.label]} times; not started again"))
                    else:
                        on_lost(spec, why)
                        queue.append(replace(spec, defer_if_busy=False))
                    continue

                def get(status=status, value=value):
                    if status == "error":
                        raise value
                    return value
                _settle(spec, get, queue.append, on_done, on_error, on_busy)
    except BaseException:
        for w in pool:
            w.stop(force=True)
        raise
    for w in pool:
        w.stop(force=False)


def _exit_text(code) -> str:
    """A worker's exit code in words (``killed by SIGKILL`` for -9)."""
    import signal
    if code is None:
        return "exit code unknown"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _run_ray(specs: list[RunSpec], workers: int, address: Optional[str], cpus: float,
             on_done: Callable, on_error: Callable,
             on_busy: Callable = lambda spec, exc: None) -> None:
    """:func:`_run_local` as one Ray task per spec (``num_cpus=cpus``, the spec's GPUs)."""
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the install
        from ndclf.config import ConfigError
        raise ConfigError("--backend ray needs Ray: pip install -e '.[ray]'") from exc
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
        started = True
    pending: dict = {}

    def submit(s: RunSpec) -> None:
        task = ray.remote(num_cpus=cpus, num_gpus=s.gpus, max_retries=0)(run_one)
        pending[task.remote(s)] = s

    try:
        for s in specs:
            submit(s)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                _settle(pending.pop(ref), partial(ray.get, ref), submit, on_done, on_error,
                        on_busy)
    except BaseException:
        for ref in pending:  # on a shared cluster the tasks would otherwise run on, unrecorded
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def execute(plan: StudyPlan, *, backend: Optional[str] = None, workers: Optional[int] = None,
            address: Optional[str] = None, progress: bool = True,
            lock_timeout: Optional[float] = None) -> list[tuple[str, str]]:
    """Run the plan's pending runs, writing each finished run's result files as it comes in.

    Args:
        backend: ``"local"`` | ``"ray"`` (default: ``study.backend``).
        workers: runs at once (default: ``study.workers``, else one per CPU core).
        address: a Ray cluster address (``--backend ray`` only; None: a local cluster).
        progress: show the study's progress bar (runs done / total, ETA).
        lock_timeout: seconds a run waits for a run folder another process holds before it
            fails (default :data:`LOCK_TIMEOUT`).
    Returns:
        ``[(run label, error message), …]`` of runs that failed (empty when all finished).
    """
    from ndclf.progress import progress_bar

    study = plan.study
    backend = backend or study.backend
    workers = workers or study.workers or os.cpu_count() or 1
    failures: list[tuple[str, str]] = []
    if not plan.pending:
        return failures
    from ndclf.config import save_resolved
    save_resolved(plan.cfg, plan.results_dir / "study.yaml")
    bar = progress_bar(total=plan.total, initial=len(plan.finished), unit="run",
                       disable=not progress, desc=f"study {res.system_label(plan.cfg)}",
                       dynamic_ncols=True)

    def on_done(spec: RunSpec, record: dict) -> None:
        res.write_run(plan.results_dir, record)
        plan.finished[(spec.variant, spec.seed)] = record
        fe = record["result"]["final_eval"] or {}
        bar.write(f"[{spec.label}] done{' (resumed)' if record.get('resumed') else ''}: "
                  f"success_rate={fe.get('success_rate', float('nan')):.3f} "
                  f"mean_return={fe.get('mean_return', float('nan')):.2f}")
        bar.update(1)

    def on_error(spec: RunSpec, exc: BaseException) -> None:
        failures.append((spec.label, f"{type(exc).__name__}: {exc}"))
        bar.write(f"[{spec.label}] FAILED: {type(exc).__name__}: {exc}")

    def on_busy(spec: RunSpec, exc: BaseException) -> None:
        bar.write(f"[{spec.label}] busy, run after the others: {exc}")

    # a run that another process holds goes to the end of the queue, once (run_one: RunBusy)
    specs = [replace(s, defer_if_busy=True,
                     **({} if lock_timeout is None else {"lock_timeout": float(lock_timeout)}))
             for s in plan.pending]
    restore = _stop_on_signals()
    try:
        n = max(1, min(workers, len(plan.pending)))
        if backend == "ray":
            _run_ray(specs, n, address, study.cpus_per_run, on_done, on_error, on_busy)
        else:
            _run_local(specs, n, on_done, on_error, on_busy)
    finally:
        restore()
        bar.close()
    plan.pending = [s for s in plan.pending if (s.variant, s.seed) not in plan.finished]
    return failures


# ---------------------------------------------------------------------------- summary
def _variant_entry(study, v) -> dict:
    """A variant as ``study.json`` lists it; ``seeds`` (its seed ids) only for a variant that
    names its own ``seeds`` or ``first_seed`` (the others run the study's ``seeds``)."""
    entry = {"name": v.name, "overrides": v.overrides, "baseline": v.baseline, "claim": v.claim}
    if v.seeds is not None or v.first_seed is not None:
        entry["seeds"] = study.seeds_of(v)
    return entry


def summarize(plan: StudyPlan, plots: bool = True) -> list[dict]:
    """Rows of every variant of the study with finished runs (each variant's own seeds,
    :meth:`~ndclf.study.settings.StudySettings.seeds_of`; records of other seeds are left out,
    and bad ones of variants not planned this time, each named on stderr), written to
    ``summary.json``, ``table.md``, the PNG plots, the all-systems ``../summary.json`` (only
    where ``--results`` did not name the folder: ``plan.aggregate``) and the study's
    TensorBoard HParams folder (:func:`ndclf.study.hparams.hparams_dir`). Nothing is written
    when there is no row: an empty table never replaces one."""
    from ndclf.study.table import markdown_table

    study, system = plan.study, res.system_label(plan.cfg)
    rows, curves, finals = [], {}, {}
    for v in study.variants:  # every variant of the study, also those not run this time
        recs = []
        for seed in study.seeds_of(v):
            rec = plan.finished.get((v.name, seed))
            if rec is None:
                rec, problem = res.load_run(plan.results_dir, v.name, seed)
                if problem:  # not planned this time (or its rebuild failed): left out, and said
                    print(f"study {system}: left out of the report: "
                          f"{res.run_paths(plan.results_dir, v.name, seed)[1]}: {problem}",
                          file=sys.stderr)
            if rec is not None:
                recs.append(rec)
        if not recs:
            continue
        row = res.variant_row(system, v, recs, study.criterion, reps=study.bootstrap_reps,
                              config_path=plan.config_path)
        rows.append(row)
        curves[v.name] = [r["result"]["evals"] for r in sorted(recs, key=lambda r: r["seed"])]
        finals[v.name] = row["final_metric"]
    if not rows:  # never replace a results table with an empty one
        return rows
    comparisons = res.add_comparisons(rows, study.bootstrap_reps, study.comparisons,
                                      res.load_equivalences(plan.results_dir))
    unrecorded = 0
    for c in comparisons:  # a pair across commits needs an equivalence record (issue 38)
        if c["equivalence"] is not None or c["same_commit"] is True:
            continue
        if c["same_commit"] is None:
            unrecorded += 1
            continue
        print(f"study {system}: {c['variant']} vs {c['against']} ran on different commits "
              f"({', '.join(c['commits']['variant'])} vs {', '.join(c['commits']['against'])}) "
              f"and no equivalence record in {plan.results_dir / res.EQUIVALENCE_DIR} covers it",
              file=sys.stderr)
    if unrecorded:
        print(f"study {system}: {unrecorded} comparison(s) have a side whose commits are "
              f"unrecorded (records written before provenance) and no equivalence record",
              file=sys.stderr)
    out = plan.results_dir
    atomic_write_text(out / "summary.json", res.dump_json(rows))
    atomic_write_text(out / "table.md", markdown_table(rows))
    atomic_write_text(out / "study.json", res.dump_json({
        "config": plan.config_path, "system": system, "seeds": study.seed_list,
        "variants": [_variant_entry(study, v) for v in study.variants],
        "comparisons": [{"variant": c.variant, "against": c.against, "label": c.label}
                        for c in study.comparisons],
        "criterion": {"metric": study.criterion.metric, "threshold": study.criterion.threshold},
        "written": time.strftime("%Y-%m-%dT%H:%M:%S"), "argv": sys.argv}))
    if plots and rows:
        from ndclf.study import plots as pl
        from ndclf.study.stats import PLOT_REPS
        plot_reps = min(study.bootstrap_reps, PLOT_REPS)  # bands are drawn, not printed
        m, thr = study.criterion.metric, study.criterion.threshold
        for axis in pl.AXES:
            if axis == "sim_seconds" and any(r.get("budget_sim_seconds") is None for r in rows):
                continue
            bands = pl.variant_bands(curves, m, axis, plot_reps)
            pl.plot_curves(curves, m, thr, axis, out / f"curves_{axis}.png",
                           title=f"{system}: {m} vs {pl.AXES[axis]}", bands=bands)
            if comparisons:
                pl.plot_comparisons(curves, comparisons, m, thr, axis,
                                    out / f"comparisons_{axis}.png",
                                    title=f"{system}: comparisons, {m} vs {pl.AXES[axis]}",
                                    bands=bands)
        pl.plot_profile(finals, m, out / "profile.png", title=f"{system}: final {m}",
                        reps=plot_reps)
    if plan.aggregate:  # not with --results: nothing is written outside that folder
        root = out.resolve().parent
        atomic_write_text(root / "summary.json", res.dump_json(res.aggregate(root)))
    from ndclf.study.hparams import hparams_dir, write_study_hparams
    write_study_hparams(hparams_dir(plan), rows)  # TensorBoard HParams view of the variants
    return rows
