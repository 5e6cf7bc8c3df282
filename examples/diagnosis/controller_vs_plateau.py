"""Each W's own controller beside the RL plateau of the runs shaped by that W (issue 22).

For every system with committed records, this script pairs

* the greedy and CLF-QP controllers of a W on the task's own settings
  (``results/<system>/control.json`` and ``control_reach.json``, written by ``ndclf control``;
  rows run with other env settings, e.g. the drone at 100 Hz, and other files, e.g. the drone's
  30 s horizon ``control_horizon30s.json``, are left out: they are not the task the RL runs
  learned; an ``rl.combine=…`` override names the W's combination), with
* the study variants shaped by the same W (``results/<system>/runs/<variant>/seed<k>.csv``):
  their plateau (mean success rate over the last ``--last`` evaluations, averaged over seeds),
  their final and their best evaluation success rate (means over seeds).

A plateau close to the W-greedy controller's success says that the shaped agent learned little
more than to descend W. The unshaped variants are listed as the reference. Usage::

    python examples/diagnosis/controller_vs_plateau.py --json results/controller_vs_plateau.json

prints one markdown table per system and writes the rows as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ndclf.potentials import control_names, control_variant, default_combine
from ndclf.rl.records import evals_from_csv

#: the ``ndclf control`` files whose rows are on the task's own settings
CONTROL_FILES = ("control.json", "control_reach.json")


def _read_evals(path: Path) -> list[float]:
    return [e["success_rate"] for e in evals_from_csv(path.read_text())]


def _variant_w(record: dict) -> tuple:
    """``(rl.shaping, combination)`` of a summary row (the kind's default combination where the
    row's overrides name none: :attr:`ndclf.potentials.PotentialKind.combine`)."""
    rl = record.get("overrides", {})
    shaping = rl.get("rl.shaping", "none")
    return shaping, rl.get("rl.combine") or default_combine(shaping)


def _control_w(row: dict) -> tuple | None:
    """``(rl.shaping, combination)`` of an ``ndclf control`` row on the task's own settings, None
    for a row run with other settings (any override but ``rl.combine``)."""
    overrides = dict(o.split("=", 1) for o in (row.get("overrides") or []))
    if set(overrides) - {"rl.combine"}:
        return None
    shaping, combine = control_variant(row["variant"])  # old names too (sum, grid_max, full …)
    return shaping, overrides.get("rl.combine", combine)


def plateau_rows(results: Path, system: str, last: int) -> list[dict]:
    """One row per study variant of ``system``: W, discount, β, seeds, plateau/final/best."""
    summary = json.loads((results / system / "summary.json").read_text())
    rows = []
    for rec in summary:
        variant = rec["variant"]
        curves = [_read_evals(results / system / "runs" / variant / f"seed{k}.csv")
                  for k in rec["seed_ids"]
                  if (results / system / "runs" / variant / f"seed{k}.csv").is_file()]
        if not curves:
            continue
        shaping, combine = _variant_w(rec)
        mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
        rows.append({"system": system, "variant": variant, "algo": rec["algo"],
                     "shaping": shaping, "combine": combine, "gamma": rec["gamma"],
                     "beta": rec["beta"], "shaping_mode": rec["overrides"].get(
                         "rl.shaping_mode", "difference"), "seeds": len(curves),
                     "plateau": mean([mean(c[-last:]) for c in curves]),
                     "final": mean([c[-1] for c in curves]),
                     "best": mean([max(c) for c in curves])})
    return rows


def controller_rows(results: Path, system: str) -> list[dict]:
    """The rows of :data:`CONTROL_FILES` of ``system`` on the task's own settings, each with its
    ``"w"`` = ``(rl.shaping, combination)``; ValueError naming a W and controller measured twice
    (two rows would make the table's pick arbitrary)."""
    out = {}
    for name in CONTROL_FILES:
        path = results / system / name
        if not path.is_file():
            continue
        for row in json.loads(path.read_text()):
            w = _control_w(row) if row.get("variant") in control_names() else None
            if w is None:
                continue
            key = (w, row["controller"])
            if key in out:
                raise ValueError(f"{path}: {row['controller']} of {w} is measured twice on the "
                                 f"task's settings")
            out[key] = {**row, "w": w}
    return list(out.values())


def table(results: Path, system: str, last: int) -> tuple[str, list[dict]]:
    """The markdown table of one system and its rows."""
    plateaus = plateau_rows(results, system, last)
    controls = controller_rows(results, system)
    lines = [f"| W | greedy success | QP success | RL variant | discount | β | form | seeds | "
             f"RL plateau (last {last} evals) | RL final | RL best |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for p in plateaus:
        match = [c for c in controls if c["w"] == (p["shaping"], p["combine"])]
        greedy = next((c["success_rate"] for c in match if c["controller"] == "greedy"), None)
        qp = next((c["success_rate"] for c in match if c["controller"] == "qp"), None)
        name = "none (env reward)" if p["shaping"] == "none" else (
            p["shaping"] + (f" ({p['combine']})" if p["combine"] else ""))
        fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
        lines.append(f"| {name} | {fmt(greedy)} | {fmt(qp)} | {p['variant']} | {p['gamma']} | "
                     f"{p['beta'] if p['shaping'] != 'none' else '–'} | {p['shaping_mode']} | "
                     f"{p['seeds']} | {p['plateau']:.2f} | {p['final']:.2f} | {p['best']:.2f} |")
        rows.append({**p, "greedy_success": greedy, "qp_success": qp})
    return "\n".join(lines), rows


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--systems", nargs="+", default=["dubins", "drone", "lunar_lander"])
    parser.add_argument("--last", type=int, default=5, help="evaluations in the plateau")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    results, every = Path(args.results), []
    for system in args.systems:
        if not (results / system / "summary.json").is_file():
            continue
        text, rows = table(results, system, args.last)
        print(f"\n{system}\n\n{text}")
        every += rows
    if args.json:
        Path(args.json).write_text(json.dumps(every, indent=2) + "\n")
    return every


if __name__ == "__main__":
    main()
