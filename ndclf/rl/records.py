"""The plain-file record of one RL run: ``<run_dir>/evals.csv`` and ``<run_dir>/result.json``.

``train`` writes both atomically (temp file + ``os.replace``) after every evaluation and at the
end, so a finished run can be known, and its curve read, without TensorBoard or the checkpoint.

``evals.csv`` has one row per evaluation, columns :data:`EVAL_FIELDS`:

* ``frames``: env transitions collected so far (all envs together);
* ``sim_seconds``: seconds of simulated data, ``frames × dt`` (dt = the env's step in s: Dubins and
  drone ``rl.env.dt``, 0.01 s by default; Lunar Lander 0.02 s; a Gymnasium env's own ``dt``;
  empty where the dt is unknown, see :func:`step_seconds`);
* ``episodes``: training episodes finished so far (all envs together);
* ``wall_time``: seconds of wall-clock time spent in ``train`` so far (summed over resumes);
* the metrics of :mod:`ndclf.rl.evaluation` (``success_rate``, ``mean_return``,
  ``final_distance``, ``episode_length``), on the env's own reward.

``result.json``: ``{"run", "experiment", "system", "frames", "total_frames", "finished",
"updates", "episodes", "wall_time", "sim_seconds", "dt", "final_eval", "fingerprint", "provenance",
"evals"}`` and, for a run resumed on other code or another machine, ``"provenance_before"``: the
provenance (:func:`ndclf.provenance.provenance`: code commit, dirty flag and diff hash, library
versions, CPU model, threads, torch determinism flags) of each earlier part of the run, oldest
first.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Optional

from ndclf.files import atomic_write_text
from ndclf.rl.evaluation import METRICS

EVAL_FIELDS = ("frames", "sim_seconds", "episodes", "wall_time") + tuple(METRICS)
EVALS_FILE = "evals.csv"
RESULT_FILE = "result.json"
_INT_FIELDS = ("frames", "episodes")


def step_seconds(system: str, env=None) -> float:
    """Seconds of simulated time per env step of ``system`` (NaN where unknown).

    The system definition's ``env_dt`` where it has one (Lunar Lander: Gymnasium's 50 FPS,
    0.02 s). Otherwise the env's ``settings.dt`` or ``dt`` (the wrapped base env of a
    ``TransformedEnv`` is looked at first), or, for a Gymnasium env wrapped by TorchRL's
    ``GymEnv``, the Gymnasium env's own ``dt`` (``env.unwrapped.dt``, e.g. Pendulum-v1 0.05 s).
    """
    from ndclf.systems.registry import get_definition
    try:
        env_dt = get_definition(system).env_dt
    except KeyError:  # not a system spec (an env of a caller's own factory)
        env_dt = None
    if env_dt is not None:
        return float(env_dt)
    for obj in (getattr(env, "base_env", None), env):
        if obj is None:
            continue
        gym_env = getattr(obj, "_env", None)  # TorchRL's GymWrapper keeps the Gymnasium env here
        gym_env = getattr(gym_env, "unwrapped", gym_env)
        for holder in (getattr(obj, "settings", None), obj, gym_env):
            dt = getattr(holder, "dt", None)
            if isinstance(dt, (int, float)) and not isinstance(dt, bool) and math.isfinite(dt):
                return float(dt)
    return float("nan")


def sim_seconds(frames: int, dt: Optional[float]) -> Optional[float]:
    """``frames × dt`` in s, or None where the step ``dt`` is unknown (None or NaN), so the
    records say "unknown" (empty CSV cell, JSON null) rather than NaN."""
    if dt is None or not math.isfinite(dt):
        return None
    return frames * dt


def evals_to_csv(evals: list[dict]) -> str:
    """CSV text of evaluation records (columns :data:`EVAL_FIELDS`, missing values empty)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(EVAL_FIELDS), extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    w.writerows(evals)
    return buf.getvalue()


def evals_from_csv(text: str) -> list[dict]:
    """Evaluation records from :func:`evals_to_csv` text (ints for frames/episodes)."""
    out = []
    for row in csv.DictReader(io.StringIO(text)):
        rec = {}
        for k, v in row.items():
            if v in ("", None):
                rec[k] = None
            elif k in _INT_FIELDS:
                rec[k] = int(float(v))
            else:
                rec[k] = float(v)
        out.append(rec)
    return out


def write_run_record(run_dir: str | os.PathLike, evals: list[dict], meta: dict) -> None:
    """Write ``evals.csv`` and ``result.json`` (``meta`` + ``evals``) atomically."""
    run_dir = Path(run_dir)
    atomic_write_text(run_dir / EVALS_FILE, evals_to_csv(evals))
    from ndclf.files import json_safe

    payload = {**meta, **provenance_fields(run_dir), "evals": evals}
    atomic_write_text(run_dir / RESULT_FILE, json.dumps(json_safe(payload), indent=1))


def provenance_fields(run_dir: str | os.PathLike) -> dict:
    """``{"provenance": <this process's>}`` for a run's ``result.json``, with
    ``"provenance_before"``: the earlier parts' provenances (oldest first) where the
    ``result.json`` already in ``run_dir`` (a resumed run's) was written by other code, another
    machine or other threads. A fresh run folder has no earlier part."""
    from ndclf.provenance import provenance

    now = provenance()
    old = read_result(run_dir) or {}
    before = [p for p in (old.get("provenance_before") or []) if isinstance(p, dict)]
    last = old.get("provenance")
    if isinstance(last, dict) and last != now:
        before.append(last)
    elif old.get("evals") and "provenance" not in old:  # resumed from a part written before
        before.append({"code": None, "recorded": False})  # records held provenance
    return {"provenance": now, **({"provenance_before": before} if before else {})}


def read_result(run_dir: str | os.PathLike) -> Optional[dict]:
    """``result.json`` of a run folder, or None if it is missing or unreadable."""
    path = Path(run_dir) / RESULT_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def resume_state(run_dir: str | os.PathLike, frames: int) -> tuple[list[dict], int, float]:
    """``(evals, episodes, wall_time)`` of a run resumed from its checkpoint at ``frames``.

    The evaluations come from ``evals.csv`` (those at or before ``frames``); episodes and wall
    time from ``checkpoint.json`` (0 where the checkpoint predates these records).
    """
    run_dir = Path(run_dir)
    evals: list[dict] = []
    if (run_dir / EVALS_FILE).is_file():
        evals = [e for e in evals_from_csv((run_dir / EVALS_FILE).read_text())
                 if e["frames"] <= frames]
    episodes, wall = 0, 0.0
    try:
        meta = json.loads((run_dir / "checkpoint.json").read_text())
        episodes = int(meta.get("episodes", 0))
        wall = float(meta.get("wall_time", 0.0))
    except (OSError, ValueError):
        pass
    return evals, episodes, wall
