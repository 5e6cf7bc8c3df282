"""The Markdown results table of a system (``results/<system>/table.md``), from summary rows.

Columns (the README table's): system, algorithm, variant, discount, β, seeds (with their ids
when they are not 0 … n − 1), budget (env steps and seconds of data), steps-to-criterion IQM
[95% CI], episodes and seconds of data to criterion (IQM), seeds that never met the criterion,
final success / return (IQM over seeds), wall time (mean per run, under the load it ran with), the
paper's claim, the command that regenerates the row. An IQM marked "≥" includes seeds that never
met the criterion (counted at the budget), so it is a lower bound.

Below it, the comparisons (``row["stats"]["comparisons"]``: each shaped variant against its
same-discount baseline, and the study's declared pairs), columns :data:`COMPARISON_HEADER`.
"""

from __future__ import annotations

import re
from typing import Optional

HEADER = ("system", "algorithm", "variant", "discount", "β", "seeds", "budget",
          "steps to criterion, IQM [95% CI]", "episodes / s of data to criterion (IQM)",
          "never met", "final success / return (IQM)", "wall time / run", "paper", "command",
          "code commit (seeds)")


COMPARISON_HEADER = ("variant", "against", "comparison", "steps-to-criterion IQM ratio [95% CI]",
                     "P(fewer steps) [95% CI]", "P(higher final metric) [95% CI]", "commits")


def _num(x: Optional[float], fmt: str = "{:.3g}") -> str:
    return "–" if x is None else fmt.format(x)


def _steps(x: Optional[float]) -> str:
    if x is None:
        return "–"
    return f"{x:.0f}" if abs(x) < 1e4 else f"{x:.2e}".replace("e+0", "e").replace("e+", "e")


def _seeds(row: dict) -> str:
    """The seeds cell: the count, and the seed ids when they are not ``0 … n − 1`` (a variant
    on its own seeds, e.g. ``10 (100–109)``)."""
    ids, n = row.get("seed_ids"), row["seeds"]
    if not ids or list(ids) == list(range(n)):
        return str(n)
    if list(ids) == list(range(ids[0], ids[0] + n)):
        return f"{n} ({ids[0]}–{ids[-1]})"
    return f"{n} ({', '.join(map(str, ids))})"


def row_cells(row: dict) -> list[str]:
    """The table cells of one summary row."""
    st = row["stats"]
    s = st["steps_to_criterion_iqm"]
    ge = "≥ " if s.get("censored_at_budget") else ""
    secs = st.get("sim_seconds_to_criterion_iqm", {}).get("point")
    budget = _steps(row["budget_steps"])
    if row.get("budget_sim_seconds") is not None:
        budget += f" ({row['budget_sim_seconds']:.0f} s)"
    wall = sum(row["wall_time"]) / len(row["wall_time"])
    return [row["system"], row["algo"].upper(), row["variant"], _num(row["gamma"]),
            _num(row["beta"]), _seeds(row), budget,
            f"{ge}{_steps(s['point'])} [{_steps(s['ci'][0])}, {_steps(s['ci'][1])}]",
            f"{_steps(st['episodes_to_criterion_iqm']['point'])} / {_num(secs, '{:.0f}')}",
            f"{row['never_met']}/{row['seeds']}",
            f"{st['final_success_rate_iqm']['point']:.2f} / "
            f"{st['final_return_iqm']['point']:.1f}",
            f"{wall / 60:.1f} min" if wall >= 60 else f"{wall:.0f} s",
            row.get("claim") or "", f"`{row['command']}`", commits_cell(row)]


def commits_cell(row: dict) -> str:
    """The commits its seeds ran on (``row["commits"]``: one list per seed), each with its seed
    count: ``e59c414 (3), unrecorded (2)``; ``unrecorded`` for records without provenance."""
    counts: dict = {}
    for labels in row.get("commits") or [["unrecorded"]] * row["seeds"]:
        key = "+".join(labels or ["unrecorded"])
        counts[key] = counts.get(key, 0) + 1
    return ", ".join(f"{k} ({n})" for k, n in counts.items())


def commit_status(c: dict) -> str:
    """The commits cell of a comparison: ``same (abc1234)``; ``different: A vs B`` or
    ``unrecorded: A vs B``, followed by ``equivalent: <record>`` where an equivalence record
    vouches for the pair or ``NO equivalence record``; plain ``unrecorded`` (and the record
    that vouches for it, if any) when no seed of either side recorded its commit."""
    cm = c.get("commits")
    if not cm:
        return ""
    if c.get("same_commit") is True:
        return f"same ({cm['variant'][0]})"
    eq = c.get("equivalence")
    if c.get("same_commit") is None and set(cm["variant"] + cm["against"]) == {"unrecorded"}:
        return "unrecorded" + (f"; equivalent: {eq}" if eq else "")  # records before provenance
    what = "different" if c.get("same_commit") is False else "unrecorded"
    sides = f"{what}: {', '.join(cm['variant'])} vs {', '.join(cm['against'])}"
    return f"{sides}; " + (f"equivalent: {eq}" if eq else "NO equivalence record")


def _markdown_rows(header, cells: list[list[str]]) -> list[str]:
    """The lines of a Markdown table: header, rule, one line per row of cells ('|' escaped)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(x.replace("|", "\\|") for x in row) + " |"
                    for row in cells]


def _p(d: dict) -> str:
    return f"{d['point']:.2f} [{d['ci'][0]:.2f}, {d['ci'][1]:.2f}]"


def comparison_cells(c: dict) -> list[str]:
    """The cells of one comparison (``ndclf.study.results.compare``, with its ``label``)."""
    r, (lo, hi) = c["steps_ratio_iqm"], c["steps_ratio_iqm_ci"]
    ratio = "–" if r is None else f"{'≈ ' if c['censored'] else ''}{r:.2f}×"
    if r is not None and lo is not None:
        ratio += f" [{lo:.2f}, {hi:.2f}]"
    return [c["variant"], c["against"], c.get("label") or "", ratio,
            _p(c["prob_fewer_steps_to_criterion"]), _p(c["prob_improvement_final_metric"]),
            commit_status(c)]


def comparison_table(rows: list[dict]) -> str:
    """The Markdown table of every comparison held by ``rows`` (empty string if none)."""
    comps = [c for r in rows for c in r.get("stats", {}).get("comparisons", [])]
    if not comps:
        return ""
    lines = _markdown_rows(COMPARISON_HEADER, [comparison_cells(c) for c in comps])
    lines += ["", "Ratio below 1: the variant met the criterion in fewer env steps (IQM over "
                  "seeds); \"≈\": seeds that never met it counted at the budget. P: probability "
                  "that a run of the variant beats a run of the other (0.5: no difference). "
                  "Commits: the code each side's seeds ran on (\"unrecorded\": records written "
                  "before provenance); a pair on different or unrecorded commits holds only with "
                  "the equivalence record named (short reruns at both commits on one machine, "
                  "bit-identical)."]
    return "\n".join(lines) + "\n"


def _intervals(rows: list[dict]):
    """Every bootstrap interval in the rows' stats: ``(kind, estimate)`` with kind ``"iqm"``
    (a row's IQM), ``"p"`` (a probability) or ``"ratio"`` (a comparison's steps ratio)."""
    for r in rows:
        st = r.get("stats", {})
        for k, e in st.items():
            if k.endswith("_iqm") and isinstance(e, dict):
                yield "iqm", e
        for c in st.get("comparisons", []):
            for k in ("prob_fewer_steps_to_criterion", "prob_improvement_final_metric"):
                yield "p", c.get(k) or {}
            yield "ratio", {"ci": c.get("steps_ratio_iqm_ci"),
                            "mc_error": c.get("steps_ratio_iqm_mc_error"),
                            "reps": (c.get("prob_fewer_steps_to_criterion") or {}).get("reps")}


def bootstrap_note(rows: list[dict]) -> str:
    """The line on the bootstrap: its replications and the largest Monte Carlo standard error
    of an interval end (order statistics, :mod:`ndclf.study.stats`): relative to the end for the
    IQMs, absolute for the probabilities and the ratios. Empty when no interval holds one (rows
    written before Monte Carlo errors were)."""
    worst = {"iqm": 0.0, "p": 0.0, "ratio": 0.0}
    reps, seen = set(), False
    for kind, e in _intervals(rows):
        errs, ends = e.get("mc_error") or [], e.get("ci") or []
        for err, end in zip(errs, ends):
            if err is None or end is None or err != err:
                continue
            seen = True
            worst[kind] = max(worst[kind], err / abs(end) if kind == "iqm" and end else err)
        if e.get("reps"):
            reps.add(int(e["reps"]))
    if not seen:
        return ""
    n = "/".join(f"{r:,}" for r in sorted(reps)) or "?"
    return (f"95% intervals: stratified bootstrap over seeds, {n} resamples; Monte Carlo "
            f"standard error of an interval end at most {100 * worst['iqm']:.2g}% of it (IQMs), "
            f"{worst['p']:.1g} (probabilities), {worst['ratio']:.1g} (steps ratios).")


def markdown_table(rows: list[dict]) -> str:
    """A Markdown table of ``rows`` (columns :data:`HEADER`), a line on the criterion and the
    comparison table (:func:`comparison_table`)."""
    lines = _markdown_rows(HEADER, [row_cells(r) for r in rows])
    if rows:
        c = rows[0]["criterion"]
        lines += ["", f"Criterion: {c['metric']} ≥ {c['threshold']} on the deterministic "
                      f"evaluation (env reward). \"≥\": seeds that never met it counted at the "
                      f"budget, so the IQM is a lower bound. Wall time: the mean per run "
                      f"under whatever load its machine had (runs sharing cores are slower), "
                      f"so compare data, not wall time, across rows."]
        note = bootstrap_note(rows)
        if note:
            lines += ["", note]
    comps = comparison_table(rows)
    return "\n".join(lines) + "\n" + ("\n" + comps if comps else "")


def markers(system: str) -> tuple[str, str]:
    """The comment lines that hold a system's table in a Markdown file (:func:`paste_table`)."""
    return f"<!-- study-table: {system} -->", f"<!-- /study-table: {system} -->"


def paste_table(text: str, system: str, table: str) -> str:
    """``text`` (a Markdown document) with what lies between the system's :func:`markers`
    replaced by ``table``; ValueError naming the markers if the document lacks them (or has
    either of them more than once)."""
    begin, end = markers(system)
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
    if text.count(begin) != 1 or text.count(end) != 1 or not pattern.search(text):
        raise ValueError(f"the document needs one {begin!r} line and, below it, one {end!r} "
                         f"line around the {system} table")
    return pattern.sub(lambda _: f"{begin}\n{table.rstrip()}\n{end}", text)
