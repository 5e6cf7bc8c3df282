"""Provenance of a record: which code, which libraries and which machine made it.

Floating-point results of an RL run are identical only on the same code, libraries, CPU and
thread count, so every record the package writes (a run's ``result.json``, a study's per-run
JSON, ``control.json`` rows, the benchmarks' ``--json`` files, the equivalence records of
``examples/diagnosis/rerun_row.py``) carries :func:`provenance`. It names no person and no host:

* ``code``: ``commit`` (the git commit of the checkout the ``ndclf`` package is imported from;
  None where it is not a git checkout, e.g. a wheel install), ``dirty`` (whether the code paths
  :data:`CODE_PATHS` differ from that commit, untracked files under them included; None without
  git), ``diff_sha256`` (SHA-256 of ``git diff HEAD`` over those paths plus the names and bytes
  of their untracked files; None when clean), ``package`` (the installed ``ndclf`` version).
  Only the code paths count: a study writes its results into the same checkout while it runs,
  and those files do not change the numbers;
* ``versions``: ``python``, ``torch``, ``torchrl``, ``tensordict``, ``gymnasium``, ``numpy``
  (None for one that is not installed);
* ``cpu``: ``model`` (``model name`` of ``/proc/cpuinfo``, else :func:`platform.processor`),
  ``machine`` (``x86_64`` …), ``logical_cores``, and where ``/proc/cpuinfo`` says them
  ``family``, ``model_number``, ``stepping`` and ``flags_sha256`` (SHA-256 of the sorted ISA
  flags: which SIMD paths the libraries can take). A model name alone can hide two CPUs: every
  AMD EPYC of a cloud machine reads ``AMD EPYC``, across generations whose vector units round
  differently;
* ``threads``: torch's intra-op thread count and ``OMP_NUM_THREADS`` as set (None if unset);
* ``torch_determinism``: ``deterministic_algorithms``, ``cudnn_deterministic``,
  ``cudnn_benchmark``.

:func:`provenance` is computed once per process (the code a process imported does not change
under it) and returned as a fresh copy; the threads and determinism flags are read at each call.
Stdlib only at module level (floor 0, like :mod:`ndclf.files`); torch is imported lazily.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Optional

#: the paths of the checkout whose state the ``code`` section describes (what the numbers
#: depend on; a study's results and the docs are left out)
CODE_PATHS = ("ndclf", "pyproject.toml", "requirements.txt")
#: libraries whose versions are recorded
LIBRARIES = ("torch", "torchrl", "tensordict", "gymnasium", "numpy")
#: the fields of :func:`cpu_identity`, compared by :func:`same_machine` where both hold them
IDENTITY_KEYS = ("family", "model_number", "stepping", "flags_sha256")
#: what :func:`commits_of` says for a record without provenance
UNRECORDED = "unrecorded"


def _git(root: Path, *args: str) -> Optional[str]:
    """``git -C root args…``'s stdout, or None when git fails or is missing."""
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.decode("utf-8", "surrogateescape") if done.returncode == 0 else None


def package_root() -> Path:
    """The folder holding the imported ``ndclf`` package (the checkout's root in a clone)."""
    return Path(__file__).resolve().parent.parent


def code_state(root: Optional[Path] = None) -> dict:
    """The ``code`` section (module docstring) of the checkout at ``root`` (default:
    :func:`package_root`)."""
    root = Path(root) if root is not None else package_root()
    out = {"commit": None, "dirty": None, "diff_sha256": None, "package": _package_version()}
    commit = _git(root, "rev-parse", "HEAD")
    if commit is None or not (root / ".git").exists():
        return out
    out["commit"] = commit.strip()
    diff = _git(root, "diff", "HEAD", "--binary", "--", *CODE_PATHS)
    untracked = _git(root, "ls-files", "--others", "--exclude-standard", "-z", "--", *CODE_PATHS)
    if diff is None or untracked is None:
        return out
    h = hashlib.sha256(diff.encode("utf-8", "surrogateescape"))
    names = sorted(n for n in untracked.split("\0") if n)
    for name in names:
        h.update(b"\0untracked\0" + name.encode("utf-8", "surrogateescape") + b"\0")
        try:
            h.update((root / name).read_bytes())
        except OSError:
            h.update(b"<unreadable>")
    out["dirty"] = bool(diff) or bool(names)
    out["diff_sha256"] = h.hexdigest() if out["dirty"] else None
    return out


def _package_version() -> Optional[str]:
    from importlib import metadata
    try:
        return metadata.version("ndclf")
    except metadata.PackageNotFoundError:
        return None


def library_versions() -> dict:
    """``{"python", "torch", "torchrl", "tensordict", "gymnasium", "numpy"}``: installed
    versions (None where not installed), read from the installed distributions."""
    from importlib import metadata
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _cpuinfo_first() -> dict:
    """The first processor's fields of ``/proc/cpuinfo`` (``{}`` where there is none)."""
    out: dict = {}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        if not line.strip():
            if out:
                break  # the end of the first processor's block
            continue
        key, _, value = line.partition(":")
        out.setdefault(key.strip(), value.strip())
    return out


def cpu_model() -> Optional[str]:
    """The CPU's model name: ``model name`` of ``/proc/cpuinfo`` (Linux), else
    :func:`platform.processor` (None where neither says)."""
    return _cpuinfo_first().get("model name") or platform.processor() or None


def cpu_identity() -> dict:
    """What tells two CPUs of one model name apart (module docstring): ``family``,
    ``model_number``, ``stepping`` (ints, as ``/proc/cpuinfo`` gives them) and ``flags_sha256``
    (hash of the sorted ``flags``, x86, or ``Features``, ARM); keys ``/proc/cpuinfo`` does not
    give are left out (``{}`` off Linux)."""
    info = _cpuinfo_first()
    out: dict = {}
    for key, name in (("cpu family", "family"), ("model", "model_number"),
                      ("stepping", "stepping")):
        try:
            out[name] = int(info[key])
        except (KeyError, ValueError):
            pass
    flags = info.get("flags") or info.get("Features")
    if flags:
        out["flags_sha256"] = hashlib.sha256(
            " ".join(sorted(flags.split())).encode()).hexdigest()
    return out


@functools.lru_cache(maxsize=None)
def _static() -> dict:
    return {"code": code_state(), "versions": library_versions(),
            "cpu": {"model": cpu_model(), "machine": platform.machine() or None,
                    "logical_cores": os.cpu_count(), **cpu_identity()}}


def _torch_state() -> dict:
    """The thread count and determinism flags of torch as this process has them (torch is
    imported only if some module imported it already or it is installed)."""
    torch = sys.modules.get("torch")
    if torch is None:
        try:
            import torch  # noqa: F811
        except ImportError:
            torch = None
    threads = {"torch": None if torch is None else int(torch.get_num_threads()),
               "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")}
    det = {"deterministic_algorithms": None, "cudnn_deterministic": None,
           "cudnn_benchmark": None}
    if torch is not None:
        det = {"deterministic_algorithms": bool(torch.are_deterministic_algorithms_enabled()),
               "cudnn_deterministic": bool(torch.backends.cudnn.deterministic),
               "cudnn_benchmark": bool(torch.backends.cudnn.benchmark)}
    return {"threads": threads, "torch_determinism": det}


def provenance() -> dict:
    """The provenance of a record written now (module docstring): ``{"code", "versions",
    "cpu", "threads", "torch_determinism"}``, plain JSON data, a fresh copy."""
    return {**copy.deepcopy(_static()), **_torch_state()}


def commits_of(record: Optional[dict]) -> list[str]:
    """The code commits a record ran on, in order, each once: its ``provenance`` and, for a
    run resumed on other code, the earlier ones (``provenance_before``), looked up in the
    record itself and in its ``result``. Commits are shortened to 7 hex digits; one of a dirty tree is marked
    with the first 8 hex digits of its diff's hash (``93b8c9b+dirty:1a2b3c4d``); a record
    without provenance gives ``["unrecorded"]``."""
    if not isinstance(record, dict):
        return [UNRECORDED]
    found: list = []
    for holder in (record, record.get("result") if isinstance(record.get("result"), dict)
                   else {}):
        for p in [*(holder.get("provenance_before") or []), holder.get("provenance")]:
            if isinstance(p, dict):
                found.append(p)
    out: list[str] = []
    for p in found:
        code = p.get("code") or {}
        sha = code.get("commit")
        label = UNRECORDED if not sha else str(sha)[:7]
        if sha and code.get("dirty"):
            label += f"+dirty:{str(code.get('diff_sha256') or '')[:8]}"
        if label not in out:
            out.append(label)
    return out or [UNRECORDED]


def same_machine(a: Optional[dict], b: Optional[dict]) -> bool:
    """Whether two provenances come from the same kind of machine and libraries (CPU model,
    architecture, library versions and torch's thread count, and the CPU's family, model
    number, stepping and ISA flags where both record them): what bit-for-bit equality of two
    runs can be expected on. False where either is missing."""
    if not isinstance(a, dict) or not isinstance(b, dict):
        return False
    keys = (("cpu", "model"), ("cpu", "machine"), ("threads", "torch"))
    if not all((a.get(s) or {}).get(k) == (b.get(s) or {}).get(k) for s, k in keys) or \
            a.get("versions") != b.get("versions"):
        return False
    ca, cb = a.get("cpu") or {}, b.get("cpu") or {}
    # records written before the CPU's identity was recorded hold only its model name
    return all(ca[k] == cb[k] for k in IDENTITY_KEYS if k in ca and k in cb)
