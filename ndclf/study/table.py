"""The Markdown results table of a system (``results/<system>/table.md``), from summary rows.

Columns (the README table's): system, algorithm, variant, discount, β, seeds, budget (env steps
and seconds of data), steps-to-criterion IQM [95% CI], episodes and seconds of data to criterion
(IQM), seeds that never met the criterion, final success / return (IQM over seeds), wall time
(mean per run), the paper's claim, the command that regenerates the row. An IQM marked "≥"
includes seeds that never met the criterion (counted at the budget), so it is a lower bound.
"""

from __future__ import annotations

from typing import Optional

HEADER = ("system", "algorithm", "variant", "discount", "β", "seeds", "budget",
          "steps to criterion, IQM [95% CI]", "episodes / s of data to criterion (IQM)",
          "never met", "final success / return (IQM)", "wall time / run", "paper", "command")


def _num(x: Optional[float], fmt: str = "{:.3g}") -> str:
    return "–" if x is None else fmt.format(x)


def _steps(x: Optional[float]) -> str:
    if x is None:
        return "–"
    return f"{x:.0f}" if abs(x) < 1e4 else f"{x:.2e}".replace("e+0", "e").replace("e+", "e")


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
            _num(row["beta"]), str(row["seeds"]), budget,
            f"{ge}{_steps(s['point'])} [{_steps(s['ci'][0])}, {_steps(s['ci'][1])}]",
            f"{_steps(st['episodes_to_criterion_iqm']['point'])} / {_num(secs, '{:.0f}')}",
            f"{row['never_met']}/{row['seeds']}",
            f"{st['final_success_rate_iqm']['point']:.2f} / "
            f"{st['final_return_iqm']['point']:.1f}",
            f"{wall / 60:.1f} min" if wall >= 60 else f"{wall:.0f} s",
            row.get("claim") or "", f"`{row['command']}`"]


def markdown_table(rows: list[dict]) -> str:
    """A Markdown table of ``rows`` (columns :data:`HEADER`) and a line on the criterion."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row_cells(r)) + " |"
              for r in rows]
    if rows:
        c = rows[0]["criterion"]
        lines += ["", f"Criterion: {c['metric']} ≥ {c['threshold']} on the deterministic "
                      f"evaluation (env reward). \"≥\": seeds that never met it counted at the "
                      f"budget, so the IQM is a lower bound."]
    return "\n".join(lines) + "\n"
