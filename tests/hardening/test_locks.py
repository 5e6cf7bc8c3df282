"""Run folder locks (issue 39, blocks forever / false failures): a lock names its owner by pid
and process start time, so a reused pid is not taken for the owner; a study waits for a held
lock only a bounded time, naming whom it waits for; empty and unreadable lock files; the lock's
message wins over a resume's; a log folder that cannot be created is named."""

import argparse
import os
import time
from pathlib import Path

import pytest

from ndclf.config import ConfigError
from ndclf.rl import run_folder as rf
from ndclf.rl.run_folder import RunFolderError, lock_path, run_lock

from hardening_helpers import tiny_config

needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")


def _lock(tmp_path, text) -> Path:
    run = tmp_path / "runs" / "t" / "sac-none-seed0"
    lock_path(run).parent.mkdir(parents=True, exist_ok=True)
    lock_path(run).write_text(text)
    return run


def _train(path, resume=False):
    from ndclf.commands import train as train_cmd
    return train_cmd.main(argparse.Namespace(config=str(path), overrides=[], resume=resume,
                                             overwrite=False, no_progress=True))


@needs_proc
def test_a_lock_whose_pid_now_runs_another_process_is_stale(tmp_path):
    pid = os.getppid()  # a live process, but not the one that wrote the lock
    start = rf._start_time(pid)
    run = _lock(tmp_path, f"{pid} host {int(start) + 12345} -\n")
    assert rf.lock_owner(run) is None
    with run_lock(run):  # taken over, not refused
        assert lock_path(run).read_text().split()[:1] == [str(os.getpid())]
    _lock(tmp_path, f"{pid} host {start} -\n")  # the same process: held
    assert rf.lock_owner(run).pid == pid
    with pytest.raises(RunFolderError, match=rf"in use by process {pid} on host host"):
        with run_lock(run):
            pass


@needs_proc
def test_a_lock_of_an_earlier_boot_is_stale(tmp_path):
    pid = os.getppid()
    run = _lock(tmp_path, f"{pid} host {rf._start_time(pid)} 00000000-not-this-boot\n")
    assert rf.lock_owner(run) is None


def test_the_lock_records_the_owners_start_time(tmp_path):
    run = tmp_path / "runs" / "r"
    with run_lock(run):
        fields = lock_path(run).read_text().split()
    assert fields[0] == str(os.getpid()) and len(fields) == 4
    if os.path.isdir("/proc/self"):
        assert fields[2] == rf._start_time(os.getpid())


def test_a_study_waits_for_a_held_lock_a_bounded_time_naming_the_holder(tmp_path, capsys):
    from ndclf.study.runner import LockWaitTimeout, _wait_for_lock
    run = tmp_path / "runs" / "r"
    with run_lock(run):  # held by this process for the whole test ...
        held = dict(rf._HELD)
        rf._HELD.clear()  # ... as if by another process (the re-entrant count forgotten)
        start = rf._start_time(os.getppid()) or "-"
        lock_path(run).write_text(f"{os.getppid()} elsewhere {start} -\n")
        try:
            t = time.monotonic()
            with pytest.raises(LockWaitTimeout, match=rf"gave up after waiting \d+ s for the "
                                                      rf"lock: run folder .* is in use by "
                                                      rf"process {os.getppid()} on host "
                                                      rf"elsewhere.*--lock-timeout, 0.6 s"):
                with _wait_for_lock(run, "v/seed0", poll=0.1, timeout=0.6):
                    pass
            assert time.monotonic() - t < 10
        finally:
            rf._HELD.update(held)
    err = capsys.readouterr().err
    assert f"[v/seed0] waiting: run folder {run} is in use by process {os.getppid()}" in err
    assert "gives up after 0.6 s (--lock-timeout)" in err


def test_study_lock_timeout_reaches_every_run(tmp_path, monkeypatch):
    import ndclf.study.runner as runner
    seen = []
    monkeypatch.setattr(runner, "_run_local", lambda specs, *a, **k: seen.extend(specs))
    data = {"study": {"seeds": 1, "results_dir": str(tmp_path / "res"),
                      "criterion": {"metric": "success_rate", "threshold": 0.5},
                      "variants": [{"name": "a"}]}}
    path = tiny_config(tmp_path, **data)
    from ndclf.cli import main
    assert main(["study", str(path), "--lock-timeout", "7", "--no-plots", "--no-progress"]) == 1
    assert [s.lock_timeout for s in seen] == [7.0]  # (nothing ran: no records, rc 1)
    assert main(["study", str(path), "--lock-timeout", "0"]) == 2


def test_an_empty_lock_file_is_stale_once_older_than_the_grace_period(tmp_path):
    run = _lock(tmp_path, "")
    with pytest.raises(RunFolderError, match=r"in use by an unknown process \(empty lock file\)"):
        with run_lock(run):  # just created: its writer may be about to write its pid
            pass
    old = time.time() - 60
    os.utime(lock_path(run), (old, old))
    with run_lock(run):
        assert lock_path(run).read_text().split()[0] == str(os.getpid())
    _lock(tmp_path, "garbage")
    os.utime(lock_path(run), (old, old))
    with run_lock(run):
        pass


def test_an_unreadable_lock_file_is_refused_at_once_naming_it(tmp_path):
    from ndclf.study.runner import _wait_for_lock
    run = tmp_path / "runs" / "t" / "sac-none-seed0"
    lock_path(run).mkdir(parents=True)  # not a file: reading it fails
    with pytest.raises(rf.LockFileError, match=rf"lock file {lock_path(run)} cannot be read"):
        with run_lock(run):
            pass
    t = time.monotonic()
    with pytest.raises(rf.LockFileError):  # a study does not wait on it
        with _wait_for_lock(run, "v/seed0", poll=0.1, timeout=60):
            pass
    assert time.monotonic() - t < 5


def test_resume_of_a_held_run_says_who_holds_it(tmp_path):
    path = tiny_config(tmp_path)
    _lock(tmp_path, f"{os.getppid()} host\n")
    with pytest.raises(ConfigError, match=rf"in use by process {os.getppid()}"):
        _train(path, resume=True)


@pytest.mark.parametrize("where", ["under a file", "under /proc"])
def test_a_log_dir_that_cannot_be_created_is_named(tmp_path, where):
    (tmp_path / "FILE").write_text("a file")
    log_dir = tmp_path / "FILE" / "runs" if where == "under a file" else "/proc/ndclf/runs"
    path = tiny_config(tmp_path)
    from ndclf.config import load_config
    from ndclf.commands.train import run_training
    with pytest.raises(ConfigError, match=r"cannot create .*rl\.log_dir"):
        run_training(load_config(path, [f"rl.log_dir={log_dir}"]))
