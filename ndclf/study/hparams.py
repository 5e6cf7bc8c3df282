"""A study's variants side by side in TensorBoard's HParams view.

:func:`write_study_hparams` turns a study's summary rows (:func:`ndclf.study.results.variant_row`)
into one TensorBoard log folder, by default ``<study log_dir>/hparams/<experiment>/``
(:func:`hparams_dir`; ``runs/study/hparams/<experiment>`` unless the study names a ``log_dir``)::

    <folder>/                     the experiment: every hparam and metric, with their domains
    <folder>/<variant>/seed<k>/   one session per finished run: its hparams, metrics, status

so ``tensorboard --logdir runs/study/hparams/<experiment>`` lists every run with its settings
and results in the HParams tab, where they can be sorted, filtered and compared.

Hparams of a session: ``variant``, ``seed``, ``algo``, ``shaping``, ``combine`` (``"none"`` where
it does not apply), ``gamma``, ``beta`` (0 for an unshaped run: no shaping term), and every other
key the variant overrides (e.g. ``rl.sac.actor_lr``); a key whose values mix numbers and other
kinds is written as text. Metrics (scalars at step 0 in the session's folder):
``study/steps_to_criterion`` (the budget for a run that never met the criterion, as the study's
statistics count it), ``study/met_criterion`` (1 or 0), ``study/final_success_rate``,
``study/final_return``, and ``study/final_<metric>`` when the criterion's metric is another one.

The folder is derived from the results and rewritten whole at every summary (built beside it and
moved into place), so it always matches the recorded runs.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Optional, Sequence

#: the metric tags of every session, besides ``study/final_<criterion metric>``
METRICS = ("study/steps_to_criterion", "study/met_criterion", "study/final_success_rate",
           "study/final_return")
#: hparams every session has (beside the variant's own override keys)
BASE_HPARAMS = ("variant", "seed", "algo", "shaping", "combine", "gamma", "beta")
#: override keys already covered by :data:`BASE_HPARAMS`
_COVERED = {"rl.algo", "rl.shaping", "rl.combine", "rl.gamma", "rl.beta"}


def hparams_dir(plan) -> Path:
    """The HParams folder of a planned study: ``<log_root>/hparams/<experiment>``."""
    return Path(plan.log_root) / "hparams" / str(plan.cfg.experiment)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return "none" if v is None else str(v)


def sessions(rows: Sequence[dict]) -> list[dict]:
    """One ``{"run", "hparams", "metrics"}`` per finished run of the rows (``run``:
    ``<variant>/seed<k>``), hparam values made consistent per key (numbers, or text)."""
    out = []
    for row in rows:
        m = row["criterion"]["metric"]
        extra = None if m in ("success_rate", "mean_return") else f"study/final_{m}"
        for i, seed in enumerate(row["seed_ids"]):
            steps = row["steps_to_criterion"][i]
            hp = {"variant": row["variant"], "seed": int(seed), "algo": row["algo"],
                  "shaping": row["shaping"], "combine": row["combine"], "gamma": row["gamma"],
                  "beta": 0.0 if row["beta"] is None else row["beta"]}
            for k, v in sorted((row.get("overrides") or {}).items()):
                if k not in _COVERED:
                    hp[k] = v
            metrics = {"study/steps_to_criterion": float(row["budget_steps"] if steps is None
                                                         else steps),
                       "study/met_criterion": 0.0 if steps is None else 1.0,
                       "study/final_success_rate": row["final_success_rate"][i],
                       "study/final_return": row["final_return"][i]}
            if extra:
                metrics[extra] = row["final_metric"][i]
            metrics = {k: float("nan") if v is None else float(v) for k, v in metrics.items()}
            out.append({"run": f"{row['variant']}/seed{seed}", "hparams": hp,
                        "metrics": metrics})
    keys = list(dict.fromkeys(k for s in out for k in s["hparams"]))
    for k in keys:
        values = [s["hparams"].get(k) for s in out]
        numeric = all(_number(v) for v in values)
        for s in out:
            v = s["hparams"].get(k)
            s["hparams"][k] = float(v) if numeric and k != "seed" else (
                int(v) if numeric else _text(v))
    return out


def _experiment_summary(all_sessions: list[dict]):
    """The ``Experiment`` summary: every hparam (text ones with their values as the domain)
    and every metric."""
    from torch.utils.tensorboard.summary import hparams

    keys = list(dict.fromkeys(k for s in all_sessions for k in s["hparams"]))
    example = {k: next(s["hparams"][k] for s in all_sessions if k in s["hparams"]) for k in keys}
    domains = {k: sorted({s["hparams"][k] for s in all_sessions if k in s["hparams"]})
               for k, v in example.items() if isinstance(v, str)}
    metrics = {m: 0.0 for m in dict.fromkeys(m for s in all_sessions for m in s["metrics"])}
    exp, _, _ = hparams(example, metrics, domains)
    return exp


def _write(folder: Path, all_sessions: list[dict]) -> None:
    from torch.utils.tensorboard import SummaryWriter
    from torch.utils.tensorboard.summary import hparams

    top = SummaryWriter(str(folder))
    top.file_writer.add_summary(_experiment_summary(all_sessions))
    top.close()
    for s in all_sessions:
        _, start, end = hparams(s["hparams"], s["metrics"])
        w = SummaryWriter(str(folder / s["run"]))
        w.file_writer.add_summary(start)
        for tag, value in s["metrics"].items():
            w.add_scalar(tag, value, 0)
        w.file_writer.add_summary(end)
        w.close()


def write_study_hparams(folder: os.PathLike | str, rows: Sequence[dict]) -> Optional[Path]:
    """Write the HParams folder of a study from its summary rows (module docstring), replacing
    the previous one; returns the folder (None if the rows hold no finished run)."""
    all_sessions = sessions(rows)
    if not all_sessions:
        return None
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    stamp = f"{os.getpid()}-{time.monotonic_ns()}"
    fresh = folder.parent / f".{folder.name}.new-{stamp}"
    old = folder.parent / f".{folder.name}.old-{stamp}"
    try:
        _write(fresh, all_sessions)
        if folder.exists():
            folder.rename(old)
        fresh.rename(folder)
    finally:
        shutil.rmtree(fresh, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return folder


__all__ = ["write_study_hparams", "hparams_dir", "sessions", "METRICS", "BASE_HPARAMS"]
