"""``ndclf control CONFIG``: the DCLF (or a grid value) as a controller, no learning.

For each W variant the command runs the CLF-QP or the greedy controller of :mod:`ndclf.control`
from the task's start distribution on the RL envs (``ndclf.rl.envs.make_env`` with the config's
env settings) and scores it with the RL evaluation (``ndclf.rl.evaluation.evaluate``, same seed as
an RL run's evaluation). A second rollout with the same seed (deterministic controller, same starts)
measures what the evaluation does not: the mean time to goal over the successful episodes and
the fraction of steps with Ẇ = ∇W·(f + Gu) ≤ −γW + tol.

W variants (those whose files are missing are skipped with a note) are the kinds of W of
:mod:`ndclf.potentials` that offer controllers, each as ``<kind>`` (combined by ``rl.combine`` or
the kind's default) or ``<kind>-<combine>``; by default every kind's own list
(:func:`ndclf.potentials.control_variants`): ``dclf-sum``/``dclf-max`` (the fitted networks,
combined), ``dclf_grid-sum``/``dclf_grid-max`` (the solved subsystem grids), ``clvf`` (the
full-dimensional CLVF ``<grid_dir>/full.pt``), ``reach`` (maxᵢ of the subsystems' minimum times
to reach, ``<grid_dir>/reach_<name>.pt``), ``reach_full`` (``<grid_dir>/reach_full.pt``). The
older names ``sum``, ``max``, ``grid_sum``, ``grid_max``, ``full`` are accepted aliases
(:data:`ndclf.potentials.CONTROL_ALIASES`); a row records the name it was run by. Each row of a
kind tied to ``ndclf check`` also gives the certified level c of its combination (from
``<checkpoint_path>/check.json``) and the fraction of start states with W < c.

``--solve-reach`` first solves the reach-time grids (Dubins: the goal ball ‖p‖ ≤ goal_radius;
a subsystem's target is its projection |xᵢ| ≤ goal_radius); ``ndclf solve CONFIG`` writes the
same grids when the config's ``reach:`` section asks for them (``reach: {subsystems: true,
full: true}``).

The lookahead needs a one-step predictor. A system with its own task (Dubins, drone) uses the
env's own step map; a system with an external env (Lunar Lander's Box2D) uses the model's step
map at the env's period (:func:`ndclf.control.lookahead.model_lookahead`: a *model-based*
lookahead, the real env only scores it). The row's ``predictor`` says which (``"env"`` or
``"model"``), and so does the printed line. The model cannot predict the env's success; for a
time-to-reach W (a kind with ``reach_target``) its ``reach:`` targets stand in for it (row field
``predicted_success``: ``"reach targets"``), for any other W none is predicted (``"none"``).
Its control samples go through the system's engine mapping
(:meth:`~ndclf.systems.definition.SystemDefinition.realisable_samples`).

Writes ``results/<system>/control.json`` (a list, one object per variant and controller) and
``results/<system>/control.csv``; ``--json PATH`` writes the list there too. Rows are merged
into what the files hold (:func:`merge_rows`): a row is replaced only by its recomputation (same
experiment, variant, controller, episodes, seed, γ and ``--set`` overrides), every other row is
kept. Arguments, output paths and each W (its system and state dimension) are checked before any
rollout.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

from ndclf.potentials import CONTROL_ALIASES, CONTROLLERS, control_variants

#: the variants run by default (the registry's, at import; :func:`control_variants`: now)
VARIANTS = control_variants()
#: seeds are below 2**62 (the start seed plus the evaluation's offset must stay a valid seed):
#: the one seed bound, rl.seed's too
from ndclf.rl.settings import SEED_LIMIT  # noqa: E402
FIELDS = ("system", "variant", "controller", "predictor", "predicted_success", "episodes",
          "success_rate", "mean_time_to_goal",
          "final_distance", "decrease_fraction", "failure_rate", "timeout_rate", "mean_return",
          "episode_length", "certified_level", "start_certified_fraction", "gamma", "seconds",
          "experiment", "seed")


def add_arguments(parser) -> None:
    """Arguments of ``ndclf control``."""
    parser.add_argument("config", help="experiment YAML file (e.g. configs/dubins.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config value (repeatable)")
    parser.add_argument("--controller", choices=CONTROLLERS, action="append", default=None,
                        help="CLF-QP, greedy bang-bang on ∇W·G, or the one-step lookahead "
                             "argmin_u W(F_Δ(x, u)) over control samples at the env's own period "
                             "(repeatable; default all three; for an external env such as Lunar "
                             "Lander's the lookahead predicts with the model's step map)")
    parser.add_argument("--W", dest="variants", action="append", default=None, metavar="VARIANT",
                        help=f"W variant: a kind of W, or <kind>-<combine> (repeatable; "
                             f"default all available: {', '.join(VARIANTS)}; the old names "
                             f"{', '.join(CONTROL_ALIASES)} are accepted)")
    parser.add_argument("--episodes", type=int, default=200, help="start states (default 200)")
    parser.add_argument("--seed", type=int, default=None, help="start seed (default rl.seed)")
    parser.add_argument("--slack-weight", type=float, default=1e6, help="QP slack weight ρ")
    parser.add_argument("--gamma", type=float, default=None,
                        help="decay rate γ the QP asks for, 1/s (default: the CLVFs' smallest γ)")
    parser.add_argument("--solve-reach", action="store_true",
                        help="solve the reach-time grids first (Dubins)")
    parser.add_argument("--json", default=None, metavar="PATH", help="also write the JSON here")
    parser.add_argument("--out-dir", default="results", help="results root (default results)")


# ---------------------------------------------------------------------------- reach grids
def solve_reach_grids(cfg, system) -> list[Path]:
    """Solve and save every reach-time grid of the config (the subsystems' and, with a
    ``full_grid``, the full one; Dubins only), whatever its ``reach:`` section says: returns the
    paths. ``ndclf solve CONFIG`` writes the same grids when ``reach:`` asks for them."""
    from ndclf.commands.solve import reach_jobs, solve_reach_one

    try:
        jobs = reach_jobs(cfg, system, subsystems=True, full=True)
    except ValueError as exc:
        raise ValueError(f"--solve-reach: {exc}") from None
    cfg.grid_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for name, sys_, spec, target in jobs:
        path = cfg.grid_dir / f"{name}.pt"
        row = solve_reach_one(sys_, spec, cfg.solver_for(spec), target, path, cfg.reach.horizon,
                              stay_in_box=cfg.reach.stay_in_box)
        print(f"{name}: {tuple(row['shape'])} converged={row['converged']} iterations="
              f"{row['iterations']} unreached={row['unreached_fraction']:.4f} "
              f"{row['wall_time']:.1f}s -> {path}")
        out.append(path)
    return out


# ---------------------------------------------------------------------------- W variants
def load_variant(cfg, variant: str):
    """``(W, gamma, combine)`` for a variant (a kind of W, ``<kind>-<combine>`` or an old alias:
    :func:`ndclf.potentials.control_variant`), loaded by its registry entry; raise
    FileNotFoundError naming the missing file, ValueError for an unknown name."""
    from ndclf.potentials import control_variant, kind_of, load_kind

    name, combine = control_variant(variant, getattr(cfg.rl, "combine", None))
    W = load_kind(cfg, name, combine)
    return W, kind_of(name).decay_rate(cfg, W), combine


def certified_of(cfg, variant: str, combine):
    """The certified level of ``variant`` recorded by ``ndclf check`` (None if not recorded, or
    for a kind that ``ndclf check`` does not certify)."""
    from ndclf.potentials import certified_level, control_variant, kind_of

    backend = kind_of(control_variant(variant)[0]).check_backend
    if combine is None or backend is None:
        return None
    return certified_level(cfg, backend, combine)


# ---------------------------------------------------------------------------- rollouts
class StateMap:
    """The model state of an env step (every env writes it under ``"state"``, physical units) and
    the env action of a control (the system definition's
    :meth:`~ndclf.systems.definition.SystemDefinition.action_of_control`: affine onto
    ``[-1, 1]^m``; Lunar Lander: the inverse of Gymnasium's own map)."""

    def __init__(self, definition):
        self.system = definition.system
        self.action = definition.action_of_control()

    @staticmethod
    def state(td):
        """States ``(N, n)`` of a tensordict of env outputs."""
        return td.get("state")


def lookahead_samples(cfg, system, u_ref, definition=None):
    """The lookahead controller's control samples on the full system: ``reach.control_samples``
    values per axis (vertices included) and each axis's equilibrium control ``u_ref``
    (:func:`ndclf.control.lookahead.equilibrium_samples`), mapped through ``definition``'s
    engine mapping where it has one (:meth:`~ndclf.systems.definition.SystemDefinition.
    realisable_samples`; None: as they are). ``(K, m)`` float64."""
    from ndclf.control.lookahead import equilibrium_samples
    samples = equilibrium_samples(system, cfg.reach.control_samples, u_ref)
    return samples if definition is None else definition.realisable_samples(samples)


def predictor_of(definition) -> str:
    """The lookahead's one-step predictor on a system: ``"env"`` (its own task's step map) or
    ``"model"`` (an external env: the model's step map, :func:`~ndclf.control.lookahead.
    model_lookahead`)."""
    return "env" if definition.task is not None else "model"


def reach_success(cfg, system):
    """The full state's reach target as a success test, ``(N, n) -> bool (N,)``: inside every
    subsystem's ``reach:`` target, or the system definition's ``full_reach_target`` where it has
    one (:func:`ndclf.commands.solve.full_reach_target`, the full reach grid's target too). What
    a time-to-reach W is 0 on: the model-based lookahead's predicted success for such a W."""
    from ndclf.commands.solve import full_reach_target

    target = full_reach_target(cfg, system)
    return lambda y: target(y) <= 0


def make_controller(W, system, kind: str, gamma: float, u_ref, slack_weight: float,
                    task=None, samples=None, dt=None, success=None):
    """States ``(N, n)`` → controls ``(N, m)`` (``task`` and ``samples``: the lookahead's step
    map, termination and control samples; without a task, ``dt`` (s): the lookahead is the
    model-based one, :func:`~ndclf.control.lookahead.model_lookahead`, at that period, with
    ``success`` its predicted success or None)."""
    from ndclf.control import clf_qp_control, greedy_control

    if kind == "greedy":
        return lambda x: greedy_control(W, system, x)
    if kind == "lookahead":
        from ndclf.control.lookahead import task_lookahead
        if task is None:
            from ndclf.control.lookahead import model_lookahead
            if dt is None:
                raise ValueError(f"--controller lookahead on {system.name!r} (an external env, "
                                 f"no task): the model-based lookahead needs the env's period dt")
            return model_lookahead(W, system, dt, samples, success=success)
        return task_lookahead(W, task, samples)
    return lambda x: clf_qp_control(W, system, x, gamma=gamma, u_ref=u_ref,
                                    slack_weight=slack_weight)


def extra_metrics(env, smap, controller, W, gamma: float, dt: float, seed: int,
                  max_steps: int = 100_000, decrease_tol: float = 1e-3) -> dict:
    """Time to goal (successful episodes, s) and the decrease fraction, from one rollout that
    ends each episode as :func:`ndclf.rl.evaluation.evaluate` does."""
    import torch

    from ndclf.rl.evaluation import run_episodes

    counts = {"decreasing": 0, "steps": 0}

    def act(td, running):
        x = smap.state(td).to(torch.float64)
        u = controller(x)
        w, g = W.value_and_grad(x)
        rate = (g.to(x) * smap.system.dynamics(x, u)).sum(-1) + gamma * w.to(x)
        counts["decreasing"] += int((running & (rate <= decrease_tol)).sum())
        counts["steps"] += int(running.sum())
        return smap.action(u.float()).clamp(-1, 1)

    success, length = run_episodes(env, act, seed, max_steps)
    dec, steps = counts["decreasing"], counts["steps"]
    t = float(length[success].mean()) * dt if success.any() else math.nan
    return {"mean_time_to_goal": t, "decrease_fraction": dec / max(steps, 1),
            "extra_success_rate": float(success.float().mean())}


def run_variant(cfg, system, variant: str, controller_kind: str, args, loaded=None) -> dict:
    """One row of the results (see :data:`FIELDS`); ``loaded``: the variant's
    ``(W, gamma, combine)`` already loaded and checked (:func:`load_checked`)."""
    import torch

    from ndclf.study.results import system_label
    from tensordict.nn import TensorDictModule

    from ndclf.control import equilibrium_control
    from ndclf.rl.envs import make_env
    from ndclf.rl.evaluation import evaluate
    from ndclf.systems import get_definition
    from ndclf.rl.train import EVAL_SEED_OFFSET

    start = time.perf_counter()
    W, gamma, combine = loaded if loaded is not None else load_variant(cfg, variant)
    if getattr(args, "gamma", None) is not None:
        gamma = float(args.gamma)
    seed = (cfg.rl.seed if args.seed is None else args.seed) + EVAL_SEED_OFFSET
    definition = get_definition(cfg.system)
    settings = cfg.env_settings
    dt = getattr(settings, "dt", None)  # else the definition's (Lunar Lander: 50 steps per s)
    dt = float(dt if dt is not None else definition.env_dt or math.nan)
    smap = StateMap(definition)
    u_ref = equilibrium_control(system)
    task = (definition.make_task(settings)
            if controller_kind == "lookahead" and definition.task is not None else None)
    from ndclf.potentials import control_variant, kind_of
    model_based = controller_kind == "lookahead" and definition.task is None
    predicted = (reach_success(cfg, system) if model_based
                 and kind_of(control_variant(variant)[0]).reach_target else None)
    controller = make_controller(W, system, controller_kind, gamma, u_ref, args.slack_weight,
                                 task=task, dt=dt, success=predicted,
                                 samples=(lookahead_samples(cfg, system, u_ref, definition)
                                          if controller_kind == "lookahead" else None))
    env = make_env(cfg.system, args.episodes, settings, seed=seed)
    act = TensorDictModule(
        lambda x: smap.action(controller(x.to(torch.float64)).float()).clamp(-1, 1),
        in_keys=["state"], out_keys=["action"])
    metrics = evaluate(env, act, seed=seed)
    extra = extra_metrics(env, smap, controller, W, gamma, dt, seed)
    level = certified_of(cfg, variant, combine)
    covered = None
    if level is not None:
        env.set_seed(seed)
        x0 = smap.state(env.reset()).to(torch.float64)
        covered = float((W(x0.float()).double() < level).double().mean())
    env.close()
    return {"system": system_label(cfg), "variant": variant, "controller": controller_kind,
            "predictor": (predictor_of(definition) if controller_kind == "lookahead" else None),
            "predicted_success": ("reach targets" if predicted is not None else
                                  "none" if model_based else None),
            "episodes": args.episodes, **metrics, **extra, "certified_level": level,
            "start_certified_fraction": covered, "gamma": gamma,
            "seconds": time.perf_counter() - start, "experiment": cfg.experiment,
            "seed": cfg.rl.seed if args.seed is None else args.seed,
            "overrides": list(getattr(args, "overrides", []) or [])}


#: lookahead success at the env's own rate from which a W passes the controller gate (issue 37)
GATE = 0.9


def gate_reading(row: dict) -> str:
    """The rule's reading of a lookahead row (docs: "which potential"): a W whose one-step
    lookahead controller solves the task at the env's own period (success >= :data:`GATE`) is a
    candidate for shaping and a guide for ``rl.explore``; below it, shaping by W was never seen
    to save data in this project's measurements, so run no RL shaped by it."""
    rate = float(row["success_rate"])
    if row.get("predictor") == "model":
        return (f"(model-based lookahead: one-step predictor = the identified model's step map, "
                f"success measured on the real env) " + _gate_words(row, rate))
    return _gate_words(row, rate)


def _gate_words(row: dict, rate: float) -> str:
    if rate >= GATE:
        return (f"gate: {row['variant']} passes (lookahead success {rate:.3f} >= {GATE} at the "
                f"env's own rate): a candidate potential for rl.shaping, and a guide for "
                f"rl.explore")
    return (f"gate: {row['variant']} fails (lookahead success {rate:.3f} < {GATE} at the env's "
            f"own rate): its controller does not solve the task the agent faces; shaping by a W "
            f"below the gate saved no data on fresh seeds in any measurement here (one, the "
            f"drone's continuous reach at 0.82, gave SAC 0.74x on 3 tuning seeds, unconfirmed), "
            f"so do not expect a saving")


def row_key(row: dict) -> tuple:
    """What makes two rows the same measurement: experiment, W variant, controller, episodes,
    seed, γ and the ``--set`` overrides. Rows written before these were recorded lack
    ``experiment`` (then the system's name), ``seed`` (then 0, the default ``rl.seed``) and
    ``overrides`` (then none)."""
    from ndclf.potentials import canonical_variant
    variant = row.get("variant")
    return (row.get("experiment") or row.get("system"),
            canonical_variant(variant) if isinstance(variant, str) else variant,
            row.get("controller"), row.get("episodes"),
            row.get("seed") or 0,
            None if row.get("gamma") is None else round(float(row["gamma"]), 12),
            json.dumps(list(row.get("overrides") or [])))


def merge_rows(old: list[dict], new: list[dict]) -> list[dict]:
    """``old`` with each row that ``new`` recomputed (same :func:`row_key`) replaced in place
    and the other new rows appended: a row is never dropped unless it was recomputed."""
    fresh = {row_key(r): r for r in new}
    out = [fresh.pop(row_key(r), r) for r in old]
    return out + [r for r in new if row_key(r) in fresh]


def _read_rows(path: Path) -> list[dict]:
    """The rows of an existing results JSON (a list of objects), [] if there is none.

    Raises:
        ValueError: the file exists but is not such a list (it is then left alone)."""
    if not path.exists():
        return []
    try:
        rows = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} exists but is not readable JSON ({exc}); move it away or "
                         f"pass another --out-dir / --json") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ValueError(f"{path} exists but is not a list of result rows; move it away or "
                         f"pass another --out-dir / --json")
    return rows


def _csv_text(rows: list[dict]) -> str:
    import io
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=FIELDS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row.get(k) for k in FIELDS})
    return buf.getvalue()


def write_results(rows: list[dict], folder: Path, extra_json: str | None) -> None:
    """Merge ``rows`` into ``folder/control.json`` and ``control.csv`` (and into ``extra_json``
    when given) by :func:`merge_rows`, each written atomically; rows not recomputed are kept.
    Each row of ``rows`` gets this process's ``provenance`` (:func:`ndclf.provenance.provenance`:
    code commit, library versions, CPU, threads) in the JSON.

    Raises:
        ValueError: an existing file is not a list of rows (checked before anything is written).
    """
    from ndclf.files import atomic_write_text
    from ndclf.files import json_safe

    from ndclf.provenance import provenance
    prov = provenance()  # the rows computed now (rows merged from the file keep their own)
    rows = [{**r, "provenance": prov} for r in rows]
    targets = [folder / "control.json"] + ([Path(extra_json)] if extra_json else [])
    merged = {p: merge_rows(_read_rows(p), rows) for p in targets}  # all read before any write
    folder.mkdir(parents=True, exist_ok=True)
    for p, out in merged.items():
        atomic_write_text(p, json.dumps(json_safe(out), indent=1))
    atomic_write_text(folder / "control.csv", _csv_text(merged[folder / "control.json"]))


def _writable(path: Path, what: str) -> None:
    """Refuse a results path that cannot be written (before any work): a folder in its place,
    a parent that is a file, or a folder (its nearest existing one) where no file can be
    created (ValueError naming ``what``)."""
    import os
    import tempfile
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder; give a file path")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{what} {path}: {parent} is not a folder")
    try:  # the one sure test, also for root and read-only file systems: write a file there
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot write in {parent} "
                         f"({exc.strerror or exc})") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{what} {path} is not writable")


def check_arguments(args) -> None:
    """The command line checked before any work (ValueError naming the flag and the allowed
    values)."""
    if isinstance(args.episodes, bool) or args.episodes < 1:
        raise ValueError(f"--episodes must be an integer >= 1, got {args.episodes}")
    if not (args.slack_weight > 0 and math.isfinite(args.slack_weight)):
        raise ValueError(f"--slack-weight must be a finite number > 0, got {args.slack_weight}")
    if args.gamma is not None and not (math.isfinite(args.gamma) and args.gamma >= 0):
        raise ValueError(f"--gamma must be a finite decay rate >= 0 (1/s), got {args.gamma}")
    if args.seed is not None and not 0 <= args.seed < SEED_LIMIT:
        raise ValueError(f"--seed must be an integer in [0, 2**62), got {args.seed}")
    from ndclf.potentials import control_names
    unknown = [v for v in (args.variants or []) if v not in control_names()]
    if unknown:
        raise ValueError(f"--W: unknown variant(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(control_names())}")
    if args.json:
        _writable(Path(args.json), "--json")


def load_checked(cfg, system, variant: str):
    """``(W, gamma, combine)`` of ``variant``, checked against the config's system: W made for
    the same system and state dimension (ValueError naming the file otherwise);
    FileNotFoundError where its files are missing."""
    from ndclf.rl.potentials import potential_mismatch

    W, gamma, combine = load_variant(cfg, variant)
    problem = potential_mismatch(W, system)
    if problem:
        raise ValueError(f"--W {variant} ({cfg.checkpoint_path}): {problem}")
    if not (math.isfinite(gamma) and gamma >= 0):
        raise ValueError(f"--W {variant}: the decay rate γ read with W is {gamma!r}; pass --gamma")
    return W, gamma, combine


def main(args) -> int:
    """Entry point of ``ndclf control``: arguments, W files and output paths are checked before
    any rollout; results are merged into the existing ones (:func:`write_results`)."""
    import torch

    from ndclf.config import load_config
    from ndclf.study.results import system_label
    from ndclf.systems import get_system

    try:
        check_arguments(args)
    except ValueError as exc:
        print(f"ndclf control: {exc}", file=sys.stderr)
        return 2
    variants = args.variants or list(control_variants())
    torch.set_num_threads(1)
    cfg = load_config(args.config, args.overrides)
    system = get_system(cfg.system)
    folder = Path(args.out_dir) / system_label(cfg)
    try:
        for p in [folder / "control.json", folder / "control.csv"]:
            _writable(p, "--out-dir")
        for p in [folder / "control.json"] + ([Path(args.json)] if args.json else []):
            _read_rows(p)  # an existing file that is not a list of rows: refused now
    except ValueError as exc:
        print(f"ndclf control: {exc}", file=sys.stderr)
        return 2
    if args.solve_reach:
        solve_reach_grids(cfg, system)
    loaded = {}
    for variant in variants:  # every W loaded and checked before any rollout
        try:
            loaded[variant] = load_checked(cfg, system, variant)
        except FileNotFoundError as exc:
            print(f"{variant}: skipped ({exc})")
        except ValueError as exc:
            print(f"ndclf control: {exc}", file=sys.stderr)
            return 2
    rows = []
    from ndclf.systems import get_definition
    if get_definition(cfg.system).task is None and "lookahead" in (args.controller or CONTROLLERS):
        print(f"lookahead: model-based ({cfg.system} has an external env: the one-step predictor "
              f"is the model's step map, success is the real env's)")
    kinds = list(args.controller or CONTROLLERS)
    for variant, kind in [(v, c) for v in loaded for c in kinds]:
        row = run_variant(cfg, system, variant, kind, args, loaded=loaded[variant])
        rows.append(row)
        label = f"{kind}({row['predictor']})" if row.get("predictor") == "model" else kind
        print(f"{system_label(cfg)} {variant:<10} {label:<16} success {row['success_rate']:.3f}  "
              f"time to goal {row['mean_time_to_goal']:.3g} s  final distance "
              f"{row['final_distance']:.3g}  decrease {row['decrease_fraction']:.3f}  "
              f"start certified {row['start_certified_fraction']}")
    for row in rows:
        if row["controller"] == "lookahead":
            print(gate_reading(row))
    if not rows:
        print("ndclf control: no W variant available (run ndclf solve/fit first)", file=sys.stderr)
        return 1
    write_results(rows, folder, args.json)
    return 0
