"""The headline pair picked from the tuning rows by the rule a config states (``study.selection``).

The headline numbers come from seeds never used for tuning; which shaped variant and which
baseline run on them is decided on the tuning seeds, by a rule stated before the last tuning row
lands (:class:`~ndclf.study.settings.SelectionSettings`): on each side, the candidate with the
lowest mean steps to the criterion over the selection's seeds, a seed that never met it counted
at its run's budget (``rl.frames`` of its record), ties broken by the higher mean final value
of the criterion's metric. Nothing is picked on a side while any of its candidates lacks a record
on one of the seeds (the missing ones are named), so a pick is never made on part of the rows.

``ndclf study CONFIG --select`` prints :func:`markdown` of :func:`select_pair` and writes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

from ndclf.study.stats import censored, first_reaching


@dataclass
class Candidate:
    """One candidate variant on the selection's seeds.

    Attributes:
        variant: its name.
        steps: per seed, env steps to the criterion (None: never within its budget, or no
            record: see ``missing``).
        budgets: per seed, the run's ``rl.frames`` (None: no record).
        final: per seed, the criterion metric at the last evaluation (None: no record).
        missing: the seeds without a valid record.
    """

    variant: str
    steps: list[Optional[int]] = field(default_factory=list)
    budgets: list[Optional[int]] = field(default_factory=list)
    final: list[Optional[float]] = field(default_factory=list)
    missing: list[int] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Every seed has a record."""
        return not self.missing

    @property
    def mean_steps(self) -> Optional[float]:
        """Mean steps to the criterion, a never-met seed at its budget (None while incomplete)."""
        if not self.complete:
            return None
        counted = censored(self.steps, self.budgets)
        return sum(counted) / len(counted)

    @property
    def censored(self) -> bool:
        """Some seed never met the criterion (the mean is then a lower bound)."""
        return any(s is None for s, f in zip(self.steps, self.final) if f is not None)

    @property
    def mean_final(self) -> Optional[float]:
        """Mean final value of the criterion's metric (None while incomplete)."""
        if not self.complete:
            return None
        return sum(self.final) / len(self.final)


@dataclass
class Selection:
    """The candidates of both sides and each side's pick (None: not every record is in)."""

    shaped: list[Candidate]
    baseline: list[Candidate]
    shaped_pick: Optional[str]
    baseline_pick: Optional[str]


def candidate(variant: str, seeds: list[int], load: Callable, metric: str,
              threshold: float) -> Candidate:
    """The :class:`Candidate` of ``variant``: ``load(variant, seed)`` gives a run record
    (``{"config": {"rl": {"frames"}}, "result": {"evals"}}``, as ``results/…/seed<k>.json``)
    or None where there is none."""
    c = Candidate(variant)
    for seed in seeds:
        rec = load(variant, seed)
        if rec is None:
            c.missing.append(seed)
            c.steps.append(None), c.budgets.append(None), c.final.append(None)
            continue
        evals = rec["result"]["evals"]
        c.steps.append(first_reaching(evals, metric, threshold))
        c.budgets.append(int(rec["config"]["rl"]["frames"]))
        c.final.append(float(evals[-1][metric]))
    return c


def pick(candidates: list[Candidate]) -> Optional[str]:
    """The rule's pick among one side's candidates: lowest mean steps, then the higher mean final
    metric (then the first listed); None unless every candidate is complete."""
    if not candidates or not all(c.complete for c in candidates):
        return None
    best = min(candidates, key=lambda c: (c.mean_steps, -c.mean_final))
    return best.variant


def select_pair(selection, load: Callable, metric: str, threshold: float) -> Selection:
    """Apply ``selection`` (:class:`~ndclf.study.settings.SelectionSettings`) to the records
    ``load(variant, seed)`` gives, with the study's criterion ``metric >= threshold``."""
    sides = [[candidate(v, list(selection.seeds), load, metric, threshold) for v in names]
             for names in (selection.shaped, selection.baseline)]
    return Selection(sides[0], sides[1], pick(sides[0]), pick(sides[1]))


def markdown(result: Selection, seeds: list[int], metric: str,
             headline: Optional[dict] = None) -> str:
    """The candidates as a markdown table (per-seed steps, "never", "–" for no record; the mean,
    "≥" where a seed never met it) and one line per side naming the pick (and its fresh-seed
    variant from ``headline``) or the records still missing."""
    head = " | ".join(f"seed {k}" for k in seeds)
    lines = [f"| side | variant | {head} | mean steps | final {metric} (mean) |",
             "|---|---|" + "---|" * len(seeds) + "---|---|"]
    for side, cands in (("shaped", result.shaped), ("baseline", result.baseline)):
        for c in cands:
            per = " | ".join("–" if k in c.missing else ("never" if s is None else str(s))
                             for k, s in zip(seeds, c.steps))
            mean = "–" if c.mean_steps is None else \
                ("≥ " if c.censored else "") + f"{c.mean_steps:.0f}"
            final = "–" if c.mean_final is None else f"{c.mean_final:.3f}"
            lines.append(f"| {side} | {c.variant} | {per} | {mean} | {final} |")
    lines.append("")
    for side, cands, chosen in (("shaped", result.shaped, result.shaped_pick),
                                ("baseline", result.baseline, result.baseline_pick)):
        if chosen is None:
            missing = [f"{c.variant}/seed{k}" for c in cands for k in c.missing]
            lines.append(f"{side}: no pick yet; missing records: {', '.join(missing)}")
        else:
            fresh = (headline or {}).get(chosen)
            lines.append(f"{side}: {chosen}" + (f" (headline rows: {fresh})" if fresh else ""))
    return "\n".join(lines) + "\n"
