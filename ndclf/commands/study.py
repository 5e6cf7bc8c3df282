"""``ndclf study CONFIG``: every (variant × seed) of the config's ``study:`` section, then the
statistics, table and plots.

    ndclf study configs/dubins.yaml [--set rl.frames=30000] [--variants A B] [--seeds K]
        [--workers N] [--backend local|ray] [--address ADDR] [--results DIR] [--no-progress]
        [--report-only] [--readme README.md] [--docs DIR] [--rebuild] [--select]

Every run goes through ``ndclf.rl.train.train`` as ``ndclf train`` does (run folders below
``<rl.log_dir>/study/<variant>/``, TensorBoard, checkpoints, ``config.yaml``). Finished runs
recorded in the results folder (``results/<system>/runs/<variant>/seed<k>.json``) are skipped,
killed runs resume from their checkpoints, so the command can be stopped at any time and run
again (``--report-only`` runs nothing and rewrites the statistics of what is recorded).
Writes ``results/<system>/`` (per-run CSV + JSON, ``summary.json``, ``table.md``, PNG
plots, ``study.json``) and ``results/summary.json`` (all systems); with ``--readme FILE``, also
pastes the table into FILE between the lines ``<!-- study-table: <system> -->`` and
``<!-- /study-table: <system> -->``; with ``--docs DIR``, writes the system's page of a
documentation site, ``DIR/<system>/study.md`` (the table and every plot, each with its command;
the PNGs copied beside it: :mod:`ndclf.study.docs_page`); this project's site is written by
``ndclf study configs/<system>.yaml --report-only --docs docs/results``. Exit code 1 if a run
failed.
``--seeds K`` sets ``study.seeds``: the number of seeds of every variant that does not name
its own ``seeds`` (a variant with ``first_seed: 100, seeds: 10`` runs, and reports, seeds
100 … 109 whatever ``--seeds`` says; one with only ``first_seed`` runs K seeds from there).
Records of a variant at seeds outside its list are left out of the report and named in a
``note:`` line on stderr (``--seeds 3`` over a folder with 5 tuning seeds says which 2).
Stopping it (Ctrl-C, SIGTERM, SIGHUP) terminates the running runs' worker processes with it
(exit code 130 / 143 / 129); a worker whose driver is killed outright ends itself.

Nothing is lost and nothing stale is reused: every record is validated and its fingerprint (W's
files, the system's source, the resolved env settings) compared when the study is planned; a bad
or stale record is refused, named with its reason, and ``--rebuild`` re-runs exactly those. Each
run holds its run folder's lock while it reads, clears and trains in it, so two studies on one
folder wait for each other's runs instead of clearing them (and neither reports the other's runs
as failed). ``--report-only`` and ``--readme`` never replace a table with an empty one ("no
records for …", exit 2); with ``--results DIR`` nothing is written outside DIR (no all-systems
summary). ``--set rl.seed=…`` is refused: seeds come from ``--seeds`` and the config.

``--select`` runs nothing and writes nothing: it applies the config's ``study.selection`` rule
(:mod:`ndclf.study.selection`) to the recorded tuning rows and prints each candidate's per-seed
steps, its mean and each side's pick (exit 0), or the records still missing (exit 3).
"""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    """Arguments of ``ndclf study``."""
    parser.add_argument("config", help="experiment YAML with a `study:` section")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a config value for every run (repeatable); a variant's "
                             "own overrides still win")
    parser.add_argument("--variants", nargs="+", metavar="NAME",
                        help="run, and show in the printed and --readme table, only these "
                             "variants (default: all of study.variants; a name given twice "
                             "counts once); summary.json and table.md keep every variant")
    parser.add_argument("--seeds", type=int, metavar="K",
                        help="seeds per variant (study.seeds); a variant that names its own "
                             "`seeds` keeps them (one with only `first_seed` runs K from there)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="runs at once (default: study.workers, else one per CPU core)")
    parser.add_argument("--backend", choices=("local", "ray"),
                        help="local process pool or one Ray task per run (study.backend)")
    parser.add_argument("--address", help="Ray cluster address (--backend ray; default: start a "
                                          "local cluster)")
    parser.add_argument("--results", metavar="DIR",
                        help="results folder of this system (default: results/<system>)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: write the statistics, table and plots of the runs "
                             "already recorded (e.g. while a study runs elsewhere)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("--readme", metavar="FILE",
                        help="also paste the table into this Markdown file, between the lines "
                             "'<!-- study-table: SYSTEM -->' and '<!-- /study-table: SYSTEM -->'")
    parser.add_argument("--docs", metavar="DIR",
                        help="also write the system's documentation page DIR/<system>/study.md "
                             "(table, comparisons and plots, each with its command; the PNGs "
                             "copied beside it), e.g. --docs docs/results")
    parser.add_argument("--rebuild", action="store_true",
                        help="re-run exactly the runs whose records are bad (unreadable, "
                             "invalid) or stale (other settings, or a fingerprint of W, the "
                             "system or the env settings that differs); without it they are "
                             "refused, each named with its reason")
    parser.add_argument("--lock-timeout", type=float, default=None, metavar="SECONDS",
                        help="how long a run waits for its run folder while another process "
                             "holds it (a study beside this one, ndclf train) before it fails "
                             "naming that process (default 43200, 12 h)")
    parser.add_argument("--select", action="store_true",
                        help="run and write nothing: print the headline pair that the config's "
                             "study.selection rule picks from the recorded tuning rows (exit 3 "
                             "while some are missing)")


def main(args) -> int:
    """Entry point of ``ndclf study``."""
    from ndclf.config import ConfigError
    from ndclf.study.runner import StudyStopped, execute, plan_study, summarize

    overrides = list(args.overrides)
    for flag, key in ((args.seeds, "study.seeds"), (args.workers, "study.workers"),
                      (args.backend, "study.backend")):
        if flag is not None:
            overrides.append(f"{key}={flag}")
    if args.address and (args.backend or "ray") != "ray":
        raise ConfigError("--address is for --backend ray only")
    lock_timeout = getattr(args, "lock_timeout", None)
    if lock_timeout is not None and not (lock_timeout > 0 and lock_timeout < float("inf")):
        raise ConfigError(f"--lock-timeout must be a finite number of seconds > 0, got "
                          f"{lock_timeout!r}")
    if args.rebuild and args.report_only:
        raise ConfigError("--rebuild re-runs bad and stale records; --report-only runs nothing: "
                          "give one of them")
    if args.select:
        if args.rebuild or args.report_only or args.readme or args.variants or getattr(
                args, "docs", None):
            raise ConfigError("--select runs and writes nothing: give it without --rebuild, "
                              "--report-only, --readme, --docs and --variants")
        return _select(args.config, overrides, args.results)
    plan = plan_study(args.config, overrides, args.variants, preflight_runs=not args.report_only,
                      rebuild=args.rebuild, results_dir=args.results)
    if args.report_only and not plan.finished:
        raise ConfigError(_no_records(plan))  # nothing to report: no table is replaced
    if args.readme:
        _readme(args.readme, plan)  # checked now, so that a bad file fails before any run
    docs = getattr(args, "docs", None)
    if docs:
        _docs_dir(docs)  # checked now too
    if args.address and plan.study.backend != "ray":
        raise ConfigError("--address is for --backend ray only")
    print(f"study {plan.cfg.experiment}: {plan.total} runs, {len(plan.finished)} already "
          f"finished (in {plan.results_dir}), {len(plan.pending)} to run"
          + (f" ({len(plan.extended)} recorded at a smaller rl.frames: continued to the new budget)"
             if plan.extended else "")
          + (f" ({len(plan.rebuilt)} replacing bad or stale records)" if plan.rebuilt else ""),
          file=sys.stderr)
    for (name, seed), why in sorted(plan.rebuilt.items()):
        print(f"  rebuild {name}/seed{seed}: {why}", file=sys.stderr)
    from ndclf.study.runner import unplanned_note
    note = unplanned_note(plan)
    if note:
        print(note, file=sys.stderr)
    if plan.legacy:
        print(f"note: {plan.legacy} record(s) have no fingerprint (written before fingerprints "
              f"existed): accepted as legacy, their W files and system source unchecked",
              file=sys.stderr)
    try:
        failures = [] if args.report_only else execute(plan, address=args.address,
                                                       progress=not args.no_progress,
                                                       lock_timeout=lock_timeout)
    except (StudyStopped, KeyboardInterrupt) as exc:
        import signal
        why = str(exc) if isinstance(exc, StudyStopped) else "stopped by SIGINT"
        code = exc.signum if isinstance(exc, StudyStopped) else int(signal.SIGINT)
        print(f"study {plan.cfg.experiment} {why}: {len(plan.finished)} of {plan.total} runs "
              f"recorded in {plan.results_dir}; the running ones resume from their checkpoints "
              f"when the same command runs again", file=sys.stderr)
        return 128 + code
    rows = summarize(plan, plots=not args.no_plots)
    from ndclf.study.results import pick_rows
    from ndclf.study.table import markdown_table, paste_table
    shown = pick_rows(rows, args.variants)
    for label, msg in failures:
        print(f"run {label} failed: {msg}", file=sys.stderr)
    if not shown:  # every run failed, or none is recorded: no table is written or pasted
        print(_no_records(plan), file=sys.stderr)
        return 1
    table = markdown_table(shown)
    print(table, end="")
    print(f"results: {plan.results_dir}")
    if args.readme:
        from ndclf.files import atomic_write_text
        from ndclf.study.results import system_label
        path, text = _readme(args.readme, plan)  # read again: it may have changed meanwhile
        atomic_write_text(path, paste_table(text, system_label(plan.cfg), table))
        print(f"table pasted into {path}")
    if docs:
        from ndclf.study.docs_page import write_docs_page
        from ndclf.study.results import system_label
        crit = plan.study.criterion
        page = write_docs_page(docs, system_label(plan.cfg), markdown_table(rows),
                               plan.results_dir, _docs_command(args),
                               f"{crit.metric} ≥ {crit.threshold:g}")
        print(f"docs page: {page}")
    return 1 if failures else 0


def _docs_command(args) -> str:
    """The command that rewrites a ``--docs`` page without training: this one's config,
    ``--set``, ``--seeds``, ``--variants`` and ``--results``, with ``--report-only --docs``."""
    import shlex

    argv = [args.config, *[a for o in args.overrides for a in ("--set", o)]]
    if args.seeds is not None:
        argv += ["--seeds", str(args.seeds)]
    if args.variants:
        argv += ["--variants", *args.variants]
    if args.results:
        argv += ["--results", args.results]
    argv += ["--report-only", "--docs", args.docs]
    return "ndclf study " + " ".join(shlex.quote(str(a)) for a in argv)


def _docs_dir(path: str) -> None:
    """Refuse a ``--docs`` folder that is a file or cannot be created (ConfigError), before any
    run starts."""
    from pathlib import Path

    from ndclf.config import ConfigError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"--docs {path}: not a folder")
    if not p.exists():
        parent = next((q for q in p.absolute().parents if q.exists()), None)
        if parent is None or not parent.is_dir():
            raise ConfigError(f"--docs {path}: cannot be created (no folder above it)")


def _no_records(plan) -> str:
    """The refusal when there is nothing to report (names the system, folder and variants)."""
    from ndclf.study.results import system_label
    names = ", ".join(v.name for v in plan.variants)
    return (f"no records for {system_label(plan.cfg)} in {plan.results_dir} (variants {names}); "
            f"nothing was written (run the study first, or check --results)")


def _readme(path: str, plan):
    """``(path, text)`` of the --readme file, checked before any run starts: it must exist and
    hold the system's markers (ConfigError naming them otherwise)."""
    from pathlib import Path

    from ndclf.config import ConfigError
    from ndclf.study.results import system_label
    from ndclf.study.table import paste_table

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"--readme: cannot read {path}: {exc.strerror or exc}") from None
    try:
        paste_table(text, system_label(plan.cfg), "")
    except ValueError as exc:
        raise ConfigError(f"--readme {path}: {exc}") from None
    return p, text


def _select(config: str, overrides: list, results: str | None) -> int:
    """``--select``: print the selection table and picks (exit 0), or what is missing (exit 3)."""
    from ndclf.config import ConfigError, load_config
    from ndclf.study.results import load_run
    from ndclf.study.runner import plan_study
    from ndclf.study.selection import markdown, select_pair

    sel = load_config(config, overrides).study
    sel = None if sel is None else sel.selection
    if sel is None:
        raise ConfigError(f"{config}: --select needs a study.selection section (the rule that "
                          f"picks the headline pair: seeds, shaped, baseline)")
    # the candidates' records, validated and checked against the config as a report would be
    plan = plan_study(config, overrides, sel.shaped + sel.baseline, preflight_runs=False,
                      results_dir=results)

    def load(variant, seed):
        rec = plan.finished.get((variant, seed))
        return rec if rec is not None else load_run(plan.results_dir, variant, seed)[0]

    crit = plan.study.criterion
    result = select_pair(sel, load, crit.metric, crit.threshold)
    print(f"study {plan.cfg.experiment}: headline selection on seeds "
          f"{', '.join(map(str, sel.seeds))}, steps to {crit.metric} >= {crit.threshold:g} "
          f"(never: counted at the run's rl.frames; ties: higher mean final {crit.metric})")
    print(markdown(result, list(sel.seeds), crit.metric, sel.headline), end="")
    fresh = [sel.headline.get(p) for p in (result.shaped_pick, result.baseline_pick) if p]
    if len(fresh) == 2 and all(fresh):
        print(f"run the headline pair: ndclf study {config} --variants {' '.join(fresh)}")
    return 0 if result.shaped_pick and result.baseline_pick else 3
