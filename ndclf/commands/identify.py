"""``ndclf identify lunar_lander``: fit the planar Lunar Lander model to Box2D rollouts.

Collects training and held-out rollouts of ``LunarLanderContinuous-v3`` (deterministic seeds),
fits the effective coefficients by least squares, prints the coefficients and the held-out
one-step RMSE per state component (fitted model, first-principles model, constant-velocity
baseline), and writes the same as JSON (``--out``, written atomically).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

IDENTIFIABLE = ("lunar_lander",)


def add_arguments(parser) -> None:
    """Arguments of ``ndclf identify``."""
    parser.add_argument("system", choices=IDENTIFIABLE, help="system to identify")
    parser.add_argument("--train-episodes", type=int, default=100,
                        help="episodes used for the fit (default 100)")
    parser.add_argument("--test-episodes", type=int, default=50,
                        help="held-out episodes for the error report (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("outputs/identify/lunar_lander.json"),
                        help="JSON report path (default outputs/identify/lunar_lander.json)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def format_report(report: dict) -> str:
    """The coefficient table and the per-component held-out RMSE table, as text."""
    lines = [f"{report['env']}: {report['train_contact_free']} contact-free training transitions "
             f"({report['train_episodes']} episodes), {report['test_contact_free']} held out "
             f"({report['test_episodes']} episodes), dt = {report['dt']} s", "",
             f"{'coefficient':<16}{'fitted':>12}{'std. error':>12}{'physics':>12}"]
    for name, value in report["params"].items():
        lines.append(f"{name:<16}{value:>12.5f}{report['params_stderr'][name]:>12.5f}"
                     f"{report['physics_params'][name]:>12.5f}")
    bands = report["throttle_gains"]
    edges = bands["edges"]
    lines += ["", "gains per throttle band (equal across bands if the action map is right)",
              f"{'gain':<16}" + "".join(f"{f'[{a:.2f}, {b:.2f}]':>15}"
                                         for a, b in zip(edges[:-1], edges[1:]))]
    for name in ("main_accel", "side_accel", "side_ang_accel"):
        lines.append(f"{name:<16}" + "".join(f"{v:>15.4f}" for v in bands[name]))
    errors = report["errors"]
    columns = ("fitted_model", "physics_model", "constant_velocity")
    lines += ["", "held-out one-step RMSE (state units: m, m/s, rad, rad/s)",
              f"{'state':<8}" + "".join(f"{c:>19}" for c in columns)]
    for name in errors["fitted_model"]:
        lines.append(f"{name:<8}" + "".join(f"{errors[c][name]:>19.6f}" for c in columns))
    return "\n".join(lines)


def main(args) -> int:
    """Run the identification, print the tables, write the JSON report; returns 0."""
    import torch

    from ndclf.systems.identification import identify_lunar_lander

    torch.set_num_threads(1)
    for label in ("train_episodes", "test_episodes"):
        if getattr(args, label) < 1:
            raise SystemExit(f"ndclf identify: --{label.replace('_', '-')} must be >= 1, "
                             f"got {getattr(args, label)}")
    report = identify_lunar_lander(args.train_episodes, args.test_episodes, args.seed,
                                   progress=not args.no_progress)
    print(format_report(report))
    write_json_atomic(args.out, report)
    print(f"\nreport written to {args.out}")
    return 0
