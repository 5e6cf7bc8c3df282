"""The result files of a study, and the summary rows computed from them.

Layout of a system's results folder (``results/<system>/`` by default)::

    runs/<variant>/seed<k>.csv    the run's evaluation curve (ndclf.rl.records.EVAL_FIELDS)
    runs/<variant>/seed<k>.json   {"variant", "seed", "system", "config" (resolved), "result"}
    summary.json                  a list of rows, one per variant (schema below)
    table.md                      the README table's columns (ndclf.study.table)
    curves_<axis>.png, comparisons_<axis>.png, profile.png  (ndclf.study.plots)
    study.json                    the study's own resolved settings and command line

and ``<results>/../summary.json``: the rows of every system folder beside it, in one list.

A row (one per variant) has the keys ``system``, ``algo``, ``shaping``, ``combine`` (``"sum"`` |
``"max"`` | …; null for ``none`` and for the full-state ``clvf``), ``gamma``, ``beta`` (null for
``none``), ``seeds`` (count), ``budget_steps``, ``steps_to_criterion`` (one per seed, null where
never met), ``final_success_rate`` and ``final_return`` (one per seed), and beside them:
``variant``, ``seed_ids``, ``criterion``, ``sim_seconds_to_criterion``,
``episodes_to_criterion``, ``never_met``, ``final_metric``, ``wall_time`` (s per seed),
``budget_sim_seconds``, ``overrides``, ``baseline``, ``claim``, ``command`` and ``stats``
(IQM and bootstrap 95% intervals; steps of seeds that never met the criterion counted at the
budget, so an IQM that includes one is a lower bound; probability of improvement over the
baseline and over the variants of the study's ``comparisons``, ratio of steps IQMs). A row is
written only for variants with at least one finished run.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

from ndclf.files import atomic_write_text
from ndclf.rl.records import evals_to_csv
from ndclf.study import stats

ROW_KEYS = ("system", "algo", "shaping", "combine", "gamma", "beta", "seeds", "budget_steps",
            "steps_to_criterion", "final_success_rate", "final_return")
IGNORED_FOR_REUSE = (("rl", "log_dir"), ("rl", "progress"), ("rl", "device"), ("rl", "tb_images"))


def system_label(cfg) -> str:
    """The system's name for result folders and rows: ``cfg.system`` when it is a plain name
    (``dubins`` …), else (a ``file.py:function`` spec) the experiment name."""
    name = str(cfg.system)
    return name if name.replace("_", "").isalnum() else str(cfg.experiment)


def dump_json(obj) -> str:
    """Standard JSON (NaN/inf as null), indented."""
    from ndclf.neural.checkpoint import json_safe

    return json.dumps(json_safe(obj), indent=1)


def run_paths(results_dir: Path, variant: str, seed: int) -> tuple[Path, Path]:
    """``(csv, json)`` paths of one run's result files."""
    base = Path(results_dir) / "runs" / variant
    return base / f"seed{seed}.csv", base / f"seed{seed}.json"


def write_run(results_dir: Path, record: dict) -> None:
    """Write one finished run (``{"variant", "seed", "system", "config", "result"}``): the JSON
    first, then the CSV, each atomically (the JSON is what marks the run finished)."""
    csv_path, json_path = run_paths(results_dir, record["variant"], record["seed"])
    atomic_write_text(csv_path, evals_to_csv(record["result"]["evals"]))
    atomic_write_text(json_path, dump_json(record))


def read_run(results_dir: Path, variant: str, seed: int) -> Optional[dict]:
    """The finished run's record, or None if it is absent, unreadable or not finished."""
    _, json_path = run_paths(results_dir, variant, seed)
    try:
        rec = json.loads(json_path.read_text())
    except (OSError, ValueError):
        return None
    return rec if rec.get("result", {}).get("finished") else None


#: the config sections that define W, per ``rl.shaping`` (the networks of ``dclf`` are files in
#: the checkpoint folder, already fitted: no section of the config changes them)
W_SECTIONS = {"none": (), "dclf": (), "dclf_certified": (), "dclf_grid": ("solver", "subsystems"),
              "clvf": ("solver", "full_grid"), "reach": ("reach", "subsystems"),
              "reach_full": ("reach", "full_grid")}
#: sections that only the grid solve and the fit read
SOLVE_SECTIONS = ("solver", "subsystems", "full_grid", "reach", "fit")


def comparable(config: dict) -> dict:
    """A resolved config without what does not change a run's numbers — the study section, log
    folder, progress bar, device, TensorBoard images, and the solve/fit sections its W does not
    come from (a run with ``rl.shaping: none`` does not depend on the solver; one with ``dclf``
    reads fitted networks) — for deciding whether a recorded run can be reused."""
    c = json.loads(json.dumps(config))
    c.pop("study", None)
    for section, key in IGNORED_FOR_REUSE:
        c.get(section, {}).pop(key, None)
    shaping = (c.get("rl") or {}).get("shaping")
    keep = W_SECTIONS.get(shaping, SOLVE_SECTIONS)  # unknown kinds: compare everything
    for section in SOLVE_SECTIONS:
        if section not in keep:
            c.pop(section, None)
    return c


def config_differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys where two nested dicts differ.

    A key present on one side only does not count: it is a setting added (or dropped) after the
    run was recorded, and a new setting's default keeps the behaviour it had before (the
    project's rule for extending configs), so records stay reusable across such additions.
    """
    out = []
    for k in sorted(set(a) & set(b), key=str):
        va, vb = a[k], b[k]
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}")
    return out


def budget_raised(recorded: dict, current: dict) -> bool:
    """Whether a recorded run's settings differ from the current ones only by a larger
    ``rl.frames``: the run can go on to the new budget (from its checkpoint where the run folder
    still holds one, else afresh) instead of being refused. Nothing in training depends on the
    total budget (no schedule reads it), so the continued run is the longer run.

    Args: recorded, current: resolved configs as plain data (a record's ``config``, ``to_dict``).
    """
    old = (recorded.get("rl") or {}).get("frames")
    new = (current.get("rl") or {}).get("frames")
    return (isinstance(old, int) and isinstance(new, int) and new > old
            and config_differences(comparable(recorded), comparable(current)) == ["rl.frames"])


def _combine(rl: dict) -> Optional[str]:
    if rl["shaping"] in ("none", "clvf"):
        return None
    return rl.get("combine") or "sum"


def variant_row(system: str, variant, records: list[dict], criterion, *, reps: int = 2000,
                config_path: str = "CONFIG") -> dict:
    """The summary row of one variant from its finished run records (see the module docstring).

    Args:
        system: the system name; variant: its :class:`~ndclf.study.settings.VariantSettings`.
        records: finished run records (``read_run``), any seed order (sorted by seed here).
        criterion: :class:`~ndclf.study.settings.CriterionSettings`.
        reps: bootstrap replications; config_path: shown in the row's ``command``.
    """
    if not records:
        raise ValueError(f"variant {variant.name!r}: no finished runs")
    records = sorted(records, key=lambda r: r["seed"])
    rl = records[0]["config"]["rl"]
    budget = int(records[0]["result"]["total_frames"])
    dt = records[0]["result"].get("dt")
    m, thr = criterion.metric, criterion.threshold
    curves = [r["result"]["evals"] for r in records]
    steps = [stats.first_reaching(c, m, thr, "frames") for c in curves]
    secs = [stats.first_reaching(c, m, thr, "sim_seconds") for c in curves]
    eps = [stats.first_reaching(c, m, thr, "episodes") for c in curves]
    final = [c[-1] for c in curves]
    row = {
        "system": system, "algo": rl["algo"], "shaping": rl["shaping"], "combine": _combine(rl),
        "gamma": rl["gamma"], "beta": None if rl["shaping"] == "none" else rl["beta"],
        "seeds": len(records), "budget_steps": budget,
        "steps_to_criterion": [None if s is None else int(s) for s in steps],
        "final_success_rate": [f["success_rate"] for f in final],
        "final_return": [f["mean_return"] for f in final],
        "variant": variant.name, "seed_ids": [r["seed"] for r in records],
        "criterion": {"metric": m, "threshold": thr, "report": list(criterion.report)},
        "sim_seconds_to_criterion": secs,
        "episodes_to_criterion": [None if e is None else int(e) for e in eps],
        "never_met": sum(s is None for s in steps),
        "final_metric": [f[m] for f in final],
        "final_reported": {k: [f.get(k) for f in final] for k in criterion.report},
        "wall_time": [r["result"]["wall_time"] for r in records],
        "budget_sim_seconds": None if dt is None else budget * dt,
        "overrides": dict(variant.overrides), "baseline": variant.baseline,
        "claim": variant.claim,
        "command": f"ndclf study {config_path} --variants {variant.name}",
    }
    st = {}
    p, lo, hi = stats.iqm_interval(stats.censored(steps, budget), reps)
    st["steps_to_criterion_iqm"] = {"point": p, "ci": [lo, hi], "censored_at_budget":
                                    row["never_met"] > 0}
    if row["budget_sim_seconds"] is not None:
        p, lo, hi = stats.iqm_interval(stats.censored(secs, row["budget_sim_seconds"]), reps)
        st["sim_seconds_to_criterion_iqm"] = {"point": p, "ci": [lo, hi]}
    last_eps = [c[-1]["episodes"] for c in curves]
    p, lo, hi = stats.iqm_interval([e if e is not None else n for e, n in zip(eps, last_eps)],
                                   reps)
    st["episodes_to_criterion_iqm"] = {"point": p, "ci": [lo, hi],
                                       "censored_at": "episodes at the end of the run"}
    p, lo, hi = stats.iqm_interval(row["final_metric"], reps)
    st["final_metric_iqm"] = {"point": p, "ci": [lo, hi]}
    for k in ("final_success_rate", "final_return"):
        p, lo, hi = stats.iqm_interval(row[k], reps)
        st[f"{k}_iqm"] = {"point": p, "ci": [lo, hi]}
    row["stats"] = st
    return row


def compare(r: dict, b: dict, reps: int = 2000) -> dict:
    """Row ``r`` against row ``b``: the probability of improvement (95% interval) of the final
    criterion metric (higher wins) and of steps-to-criterion censored at each row's budget
    (lower wins), and the ratio of their steps-to-criterion IQMs with its 95% interval (below 1:
    ``r`` met the criterion sooner; ``censored`` when either side has seeds that never met it,
    so the ratio leans towards 1)."""
    sr = stats.censored(r["steps_to_criterion"], r["budget_steps"])
    sb = stats.censored(b["steps_to_criterion"], b["budget_steps"])
    p_final = stats.probability_of_improvement(r["final_metric"], b["final_metric"], reps)
    p_steps = stats.probability_of_improvement(sr, sb, reps, higher_is_better=False)
    ratio = stats.iqm_ratio_interval(sr, sb, reps)
    return {
        "variant": r["variant"], "against": b["variant"],
        "prob_improvement_final_metric": {"point": p_final[0], "ci": list(p_final[1:])},
        "prob_fewer_steps_to_criterion": {"point": p_steps[0], "ci": list(p_steps[1:])},
        "steps_ratio_iqm": ratio[0],
        "steps_ratio_iqm_ci": list(ratio[1:]),
        "censored": bool(r["never_met"] or b["never_met"]),
    }


def add_comparisons(rows: list[dict], reps: int = 2000, pairs=()) -> list[dict]:
    """Compare rows (:func:`compare`), in place, and return every comparison made.

    Each row with its ``baseline`` row present gets ``row["stats"]["vs_baseline"]`` (with a
    ``baseline`` key naming it); each pair of ``pairs`` (:class:`~ndclf.study.settings.
    ComparisonSettings`) with both rows present is compared too. Every comparison of a row, with
    its ``label`` (``"same discount"`` for the baseline's), is listed in
    ``row["stats"]["comparisons"]``."""
    by_name = {r["variant"]: r for r in rows}
    todo = [(r["variant"], r.get("baseline"), "same discount", True) for r in rows]
    todo += [(p.variant, p.against, p.label, False) for p in pairs]
    out = []
    for name, against, label, is_baseline in todo:
        r, b = by_name.get(name), by_name.get(against)
        if r is None or b is None:
            continue
        c = compare(r, b, reps)
        if is_baseline:
            r["stats"]["vs_baseline"] = {"baseline": against,
                                         **{k: v for k, v in c.items()
                                            if k not in ("variant", "against")}}
        c["label"] = label
        r["stats"].setdefault("comparisons", []).append(c)
        out.append(c)
    return out


def aggregate(root: Path) -> list[dict]:
    """Every row of ``<root>/*/summary.json`` in one list (system folders sorted by name)."""
    rows = []
    for path in sorted(Path(root).glob("*/summary.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(data, list):
            rows += data
    return rows
