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
import math
from pathlib import Path
from typing import Optional

from ndclf import potentials
from ndclf.files import atomic_write_text
from ndclf.potentials import default_combine
from ndclf.provenance import UNRECORDED, commits_of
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
    from ndclf.files import json_safe

    return json.dumps(json_safe(obj), indent=1)


def run_paths(results_dir: Path, variant: str, seed: int) -> tuple[Path, Path]:
    """``(csv, json)`` paths of one run's result files."""
    base = Path(results_dir) / "runs" / variant
    return base / f"seed{seed}.csv", base / f"seed{seed}.json"


def recorded_seeds(results_dir: Path, variant: str) -> list[int]:
    """The seeds of ``variant`` with a JSON record in ``results_dir`` (the files
    :func:`run_paths` names), sorted; [] when it has none."""
    folder = run_paths(results_dir, variant, 0)[1].parent
    stems = (f.stem[len("seed"):] for f in folder.glob("seed*.json"))
    return sorted(int(k) for k in stems if k.isdigit())


def write_run(results_dir: Path, record: dict) -> None:
    """Write one finished run (``{"variant", "seed", "system", "config", "result"}``): the JSON
    first, then the CSV, each atomically (the JSON is what marks the run finished)."""
    csv_path, json_path = run_paths(results_dir, record["variant"], record["seed"])
    atomic_write_text(csv_path, evals_to_csv(record["result"]["evals"]))
    atomic_write_text(json_path, dump_json(record))


def read_run(results_dir: Path, variant: str, seed: int) -> Optional[dict]:
    """The run's record if it is there and valid (:func:`load_run`), else None (absent or bad:
    :func:`load_run` says which, and why)."""
    return load_run(results_dir, variant, seed)[0]


def load_run(results_dir: Path, variant: str, seed: int) -> tuple[Optional[dict], Optional[str]]:
    """``(record, None)`` for a valid record, ``(None, None)`` where there is none, and
    ``(None, reason)`` for a bad one: unreadable, not JSON, or failing :func:`record_problem`
    (the JSON against the schema, the CSV against the JSON)."""
    csv_path, json_path = run_paths(results_dir, variant, seed)
    if not json_path.exists():
        return None, None
    try:
        rec = json.loads(json_path.read_text())
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    except ValueError as exc:
        return None, f"not valid JSON ({exc})"
    try:
        csv_text = csv_path.read_text()
    except OSError:
        csv_text = None
    problem = record_problem(rec, variant, seed, csv_text)
    return (None, problem) if problem else (rec, None)


def _number(x, *, finite=True) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and (
        not finite or math.isfinite(x))


def _integer(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


#: evaluation metrics a record must hold, finite, and the range of each
REQUIRED_METRICS = {"success_rate": (0.0, 1.0), "mean_return": (-math.inf, math.inf)}


def record_problem(rec, variant: str, seed: int, csv_text: Optional[str]) -> Optional[str]:
    """What is wrong with a run record (None: nothing), checked against one schema.

    The JSON: a mapping with ``variant`` (= the folder's name), ``seed`` (an integer, = the
    file's), ``system`` (text), ``config`` (with ``rl``: ``algo``, ``shaping``, finite
    ``gamma``, ``beta``, and ``seed`` = the file's where present) and ``result``: ``finished``
    true, ``total_frames`` > 0, finite ``wall_time``, ``dt`` null or finite > 0, and ``evals``:
    a non-empty list, frames strictly increasing up to the run's frames, episodes integers,
    ``success_rate`` in [0, 1] and ``mean_return`` finite, every other value a finite number
    or null; ``fingerprint`` absent (legacy) or a mapping. The CSV (``seed<k>.csv``): present,
    with the JSON's evaluations, value for value (:data:`~ndclf.rl.records.EVAL_FIELDS`).
    """
    from ndclf.rl.records import EVAL_FIELDS, evals_from_csv

    if not isinstance(rec, dict):
        return f"not a JSON object (got {type(rec).__name__})"
    missing = [k for k in ("variant", "seed", "system", "config", "result") if k not in rec]
    if missing:
        return f"missing key(s) {', '.join(missing)}"
    if rec["variant"] != variant:
        return f"variant is {rec['variant']!r}, but the record is in the folder of {variant!r}"
    if not _integer(rec["seed"]) or rec["seed"] != seed:
        return f"seed is {rec['seed']!r}, but the file is seed{seed}.json"
    if not isinstance(rec["system"], str):
        return f"system must be text, got {rec['system']!r}"
    rl = rec["config"].get("rl") if isinstance(rec["config"], dict) else None
    if not isinstance(rl, dict):
        return "config.rl is missing or not a mapping"
    for key in ("algo", "shaping"):
        if not isinstance(rl.get(key), str):
            return f"config.rl.{key} must be text, got {rl.get(key)!r}"
    for key in ("gamma", "beta"):
        if not _number(rl.get(key)):
            return f"config.rl.{key} must be a finite number, got {rl.get(key)!r}"
    if "seed" in rl and rl["seed"] != seed:
        return f"config.rl.seed is {rl['seed']!r}, but the file is seed{seed}.json"
    for key in ("fingerprint", "provenance"):
        if rec.get(key) is not None and not isinstance(rec[key], dict):
            return f"{key} must be a mapping, got {type(rec[key]).__name__}"
    r = rec["result"]
    if not isinstance(r, dict):
        return "result is not a mapping"
    if r.get("finished") is not True:
        return "result.finished is not true (the run did not finish)"
    if not _integer(r.get("total_frames")) or r["total_frames"] < 1:
        return f"result.total_frames must be an integer >= 1, got {r.get('total_frames')!r}"
    if not _number(r.get("wall_time")) or r["wall_time"] < 0:
        return f"result.wall_time must be a finite number >= 0, got {r.get('wall_time')!r}"
    if r.get("dt") is not None and not (_number(r["dt"]) and r["dt"] > 0):
        return f"result.dt must be null or a finite number > 0, got {r.get('dt')!r}"
    evals = r.get("evals")
    if not isinstance(evals, list) or not evals:
        return "result.evals is missing or empty (no evaluation recorded)"
    last = -1
    for i, e in enumerate(evals):
        where = f"result.evals[{i}]"
        if not isinstance(e, dict):
            return f"{where} is not a mapping"
        if not _integer(e.get("frames")) or e["frames"] <= last:
            return f"{where}.frames must be an integer above the previous one, got " \
                   f"{e.get('frames')!r}"
        last = e["frames"]
        if not _integer(e.get("episodes")) or e["episodes"] < 0:
            return f"{where}.episodes must be an integer >= 0, got {e.get('episodes')!r}"
        for key, (lo, hi) in REQUIRED_METRICS.items():
            v = e.get(key)
            if not _number(v) or not lo <= v <= hi:
                return f"{where}.{key} must be a finite number in [{lo}, {hi}], got {v!r}"
        for key, v in e.items():
            if v is not None and not _number(v):
                return f"{where}.{key} must be a finite number or null, got {v!r}"
    frames = r.get("frames", last)
    if frames != last or last < r["total_frames"]:
        return f"the last evaluation is at {last} frames, the run ended at {frames} of " \
               f"{r['total_frames']}"
    if csv_text is None:
        return "the CSV beside it is missing"
    try:
        rows = evals_from_csv(csv_text)
    except (ValueError, TypeError) as exc:
        return f"the CSV is not readable ({exc})"
    if len(rows) != len(evals):
        return f"the CSV has {len(rows)} evaluations, the JSON {len(evals)}"
    for i, (a, b) in enumerate(zip(rows, evals)):
        for key in EVAL_FIELDS:
            x, y = a.get(key), b.get(key)
            if (x is None) != (y is None) or (x is not None and not math.isclose(
                    x, y, rel_tol=1e-9, abs_tol=1e-12)):
                return f"the CSV's {key} at evaluation {i} is {x!r}, the JSON's {y!r}"
    return None


#: the config sections that define W, per ``rl.shaping``: each kind's registry entry
#: (:attr:`ndclf.potentials.PotentialKind.sections`; the networks of ``dclf`` are files in the
#: checkpoint folder, already fitted: no section of the config changes them)
W_SECTIONS = potentials.W_SECTIONS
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
    """The combination a row's W uses: ``rl.combine``, else the kind's default
    (:attr:`ndclf.potentials.PotentialKind.combine`); None without shaping or for a single full-state
    grid (whatever ``rl.combine`` says, nothing is combined)."""
    if default_combine(rl["shaping"]) is None:
        return None
    return rl.get("combine") or default_combine(rl["shaping"])


def mechanism_keys(rl: dict) -> dict:
    """The row keys that say how a run used W besides ``shaping``/``combine``/``beta``, each only
    when not the default: ``shaping_mode`` (``"potential"``), ``beta_schedule`` (``{kind,
    until}``), ``explore`` (the guide's settings), ``combine_temperature`` (smooth max)."""
    out = {}
    if rl.get("shaping_mode", "difference") != "difference":
        out["shaping_mode"] = rl["shaping_mode"]
    sched = rl.get("beta_schedule") or {}
    if sched.get("kind", "constant") != "constant":
        out["beta_schedule"] = {"kind": sched["kind"], "until": sched.get("until")}
    explore = rl.get("explore") or {}
    if explore.get("guide", "none") != "none":
        out["explore"] = dict(explore)
    if rl.get("combine") == "smoothmax":
        out["combine_temperature"] = rl.get("combine_temperature")
    return out


def variant_row(system: str, variant, records: list[dict], criterion, *,
                reps: int = stats.DEFAULT_REPS,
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
    row.update(mechanism_keys(rl))
    row["commits"] = [commits_of(r) for r in records]
    st = {}
    e = stats.iqm_estimate(stats.censored(steps, budget), reps)
    st["steps_to_criterion_iqm"] = {**e, "censored_at_budget": row["never_met"] > 0}
    if row["budget_sim_seconds"] is not None:
        st["sim_seconds_to_criterion_iqm"] = stats.iqm_estimate(
            stats.censored(secs, row["budget_sim_seconds"]), reps)
    last_eps = [c[-1]["episodes"] for c in curves]
    e = stats.iqm_estimate([e if e is not None else n for e, n in zip(eps, last_eps)], reps)
    st["episodes_to_criterion_iqm"] = {**e, "censored_at": "episodes at the end of the run"}
    st["final_metric_iqm"] = stats.iqm_estimate(row["final_metric"], reps)
    for k in ("final_success_rate", "final_return"):
        st[f"{k}_iqm"] = stats.iqm_estimate(row[k], reps)
    row["stats"] = st
    return row


def compare(r: dict, b: dict, reps: int = stats.DEFAULT_REPS,
            equivalences: Optional[list] = None) -> dict:
    """Row ``r`` against row ``b``: the probability of improvement (95% interval) of the final
    criterion metric (higher wins) and of steps-to-criterion censored at each row's budget
    (lower wins), and the ratio of their steps-to-criterion IQMs with its 95% interval (below 1:
    ``r`` met the criterion sooner; ``censored`` when either side has seeds that never met it,
    so the ratio leans towards 1), each interval with the Monte Carlo error of its ends
    (``mc_error``), and the code commits of both sides (:func:`commit_check`)."""
    sr = stats.censored(r["steps_to_criterion"], r["budget_steps"])
    sb = stats.censored(b["steps_to_criterion"], b["budget_steps"])
    p_final = stats.improvement_estimate(r["final_metric"], b["final_metric"], reps)
    p_steps = stats.improvement_estimate(sr, sb, reps, higher_is_better=False)
    ratio = stats.ratio_estimate(sr, sb, reps)
    out = {
        "variant": r["variant"], "against": b["variant"],
        "prob_improvement_final_metric": p_final,
        "prob_fewer_steps_to_criterion": p_steps,
        "steps_ratio_iqm": None if ratio is None else ratio["point"],
        "steps_ratio_iqm_ci": [None, None] if ratio is None else ratio["ci"],
        "steps_ratio_iqm_mc_error": [None, None] if ratio is None else ratio["mc_error"],
        "censored": bool(r["never_met"] or b["never_met"]),
    }
    out.update(commit_check(r, b, equivalences or []))
    return out


def add_comparisons(rows: list[dict], reps: int = stats.DEFAULT_REPS, pairs=(),
                    equivalences: Optional[list] = None) -> list[dict]:
    """Compare rows (:func:`compare`), in place, and return every comparison made.

    Each row with its ``baseline`` row present gets ``row["stats"]["vs_baseline"]`` (with a
    ``baseline`` key naming it); each pair of ``pairs`` (:class:`~ndclf.study.settings.
    ComparisonSettings`) with both rows present is compared too. Every comparison of a row, with
    its ``label`` (``"same discount"`` for the baseline's), is listed in
    ``row["stats"]["comparisons"]``. ``equivalences``: the equivalence records
    (:func:`load_equivalences`) that may vouch for a pair whose sides ran on different commits
    (:func:`commit_check`)."""
    by_name = {r["variant"]: r for r in rows}
    todo = [(r["variant"], r.get("baseline"), "same discount", True) for r in rows]
    todo += [(p.variant, p.against, p.label, False) for p in pairs]
    out = []
    for name, against, label, is_baseline in todo:
        r, b = by_name.get(name), by_name.get(against)
        if r is None or b is None:
            continue
        c = compare(r, b, reps, equivalences)
        if is_baseline:
            r["stats"]["vs_baseline"] = {"baseline": against,
                                         **{k: v for k, v in c.items()
                                            if k not in ("variant", "against")}}
        c["label"] = label
        r["stats"].setdefault("comparisons", []).append(c)
        out.append(c)
    return out


#: the folder of a system's results holding its equivalence records
EQUIVALENCE_DIR = "equivalence"


def load_equivalences(results_dir: Path) -> list[dict]:
    """The equivalence records of ``<results_dir>/equivalence/*.json`` (written by
    ``examples/diagnosis/rerun_row.py --at A --at B --json``), each with its ``path`` (relative
    to ``results_dir``); unreadable ones are skipped. A record: ``{"kind": "equivalence",
    "commits": [full shas], "identical": bool, "covers": [{"variant", "against",
    "variant_commits", "against_commits", …}], …}``."""
    out = []
    for path in sorted((Path(results_dir) / EQUIVALENCE_DIR).glob("*.json")):
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict) and rec.get("kind") == "equivalence":
            out.append({**rec, "path": f"{EQUIVALENCE_DIR}/{path.name}"})
    return out


def _distinct(per_seed: list) -> list[str]:
    out: list[str] = []
    for labels in per_seed or []:
        for c in labels or [UNRECORDED]:
            if c not in out:
                out.append(c)
    return out or [UNRECORDED]


def _same_code(a: str, b: str) -> bool:
    """Two commit labels (short or full shas, ``+dirty:…`` marks) name the same code."""
    if UNRECORDED in (a, b):
        return False
    (sa, _, da), (sb, _, db) = a.partition("+"), b.partition("+")
    n = min(len(sa), len(sb))
    return n >= 7 and sa[:n] == sb[:n] and da == db


def commit_check(r: dict, b: dict, equivalences: list) -> dict:
    """The code commits of a comparison's two rows and whether it is on one commit.

    Returns ``{"commits": {"variant": [...], "against": [...]}, "same_commit": True | False |
    None, "equivalence": path | None}``: the distinct commits each side's seeds ran on
    (``row["commits"]``; ``"unrecorded"`` for records without provenance), whether both sides
    ran on one and the same commit (None where a side is unrecorded), and the equivalence record
    that vouches for a pair on different (or unrecorded) commits: one that ``covers`` this pair,
    found its short reruns ``identical`` at every commit it ran, and whose commits include every
    commit of both sides, a side's commits being its recorded ones or, where unrecorded, the
    ones the record states for it (``variant_commits`` / ``against_commits``, from the commit
    history, with its ``source``)."""
    cv, ca = _distinct(r.get("commits")), _distinct(b.get("commits"))
    known = UNRECORDED not in cv + ca
    same = (len(set(cv)) == 1 and len(set(ca)) == 1 and _same_code(cv[0], ca[0])) if known \
        else None
    out = {"commits": {"variant": cv, "against": ca}, "same_commit": same, "equivalence": None}
    if same:
        return out
    for eq in equivalences:
        if eq.get("identical") is not True:
            continue
        ran = [str(c) for c in eq.get("commits") or []]
        for cover in eq.get("covers") or []:
            if (cover.get("variant"), cover.get("against")) != (r["variant"], b["variant"]):
                continue
            sides = []
            for mine, stated in ((cv, cover.get("variant_commits")),
                                 (ca, cover.get("against_commits"))):
                recorded = [c for c in mine if c != UNRECORDED]
                sides += recorded + ([str(c) for c in stated or []] if UNRECORDED in mine
                                     or not recorded else [])
                if UNRECORDED in mine and not stated:
                    sides.append(UNRECORDED)
            if sides and all(any(_same_code(c, x) for x in ran) for c in sides):
                out["equivalence"] = eq["path"]
                return out
    return out


def pick_rows(rows: list[dict], names: Optional[list[str]]) -> list[dict]:
    """The rows of the variants ``names`` (all rows if None), in the rows' order, as copies whose
    comparisons are only those between picked variants (the report of ``--variants``)."""
    if not names:
        return rows
    keep = set(names)
    out = []
    for r in rows:
        if r["variant"] not in keep:
            continue
        r = json.loads(json.dumps(r))
        st = r.get("stats", {})
        if "comparisons" in st:
            st["comparisons"] = [c for c in st["comparisons"] if c["against"] in keep]
        if st.get("vs_baseline", {}).get("baseline") not in keep:
            st.pop("vs_baseline", None)
        out.append(r)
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
