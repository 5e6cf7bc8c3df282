"""A tiny Dubins study (2 variants × 2 seeds, 160 frames) end to end: files, plots, summary
schema, both backends, skip-finished and kill-and-rerun; summary rows from constructed runs."""

import json
from pathlib import Path

import pytest
import yaml

from ndclf.config import ConfigError, load_config
from ndclf.study import results as res
from ndclf.study.runner import execute, plan_study, summarize
from ndclf.study.settings import CriterionSettings, VariantSettings

REPO = Path(__file__).resolve().parents[2]
ROW_KEYS = {"system", "algo", "shaping", "combine", "gamma", "beta", "seeds", "budget_steps",
            "steps_to_criterion", "final_success_rate", "final_return"}
PNG = b"\x89PNG\r\n\x1a\n"
VARIANTS = ("none-g0.99", "dclf-g0.9")


def _config(root: Path, threshold=0.0) -> Path:
    data = {
        "experiment": "tiny", "system": "dubins",
        "checkpoint_dir": str(REPO / "checkpoints" / "dubins"),
        "output_dir": str(root / "outputs"),
        "rl": {"algo": "sac", "shaping": "dclf", "beta": 5.0, "frames": 160, "num_envs": 4,
               "eval_every": 80, "eval_episodes": 4, "checkpoint_every": 80,
               "log_dir": str(root / "runs"), "env": {"max_steps": 40},
               "sac": {"hidden": [16], "batch_size": 16, "buffer_size": 500,
                       "frames_per_batch": 40, "init_random_frames": 40}},
        "study": {"seeds": 2, "bootstrap_reps": 100, "results_dir": str(root / "res" / "dubins"),
                  "criterion": {"metric": "success_rate", "threshold": threshold},
                  "variants": [
                      {"name": VARIANTS[0], "overrides": {"rl.shaping": "none",
                                                          "rl.gamma": 0.99}},
                      {"name": VARIANTS[1], "overrides": {"rl.shaping": "dclf", "rl.gamma": 0.9},
                       "baseline": VARIANTS[0], "claim": "< 12e3 steps"}]}}
    path = root / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _curves(results_dir: Path) -> dict:
    """(variant, seed) -> evaluation records without wall time."""
    out = {}
    for v in VARIANTS:
        for s in (0, 1):
            rec = res.read_run(results_dir, v, s)
            if rec is not None:
                out[(v, s)] = [{k: x for k, x in e.items() if k != "wall_time"}
                               for e in rec["result"]["evals"]]
    return out


def _check_outputs(results_dir: Path):
    for v in VARIANTS:
        for s in (0, 1):
            csv_path, json_path = res.run_paths(results_dir, v, s)
            header = csv_path.read_text().splitlines()[0].split(",")
            assert header[:4] == ["frames", "sim_seconds", "episodes", "wall_time"]
            assert {"success_rate", "mean_return", "final_distance"} <= set(header)
            rec = json.loads(json_path.read_text())
            assert rec["config"]["rl"]["seed"] == s and rec["result"]["finished"]
            assert [e["frames"] for e in rec["result"]["evals"]] == [80, 160]
            last = rec["result"]["evals"][-1]
            assert last["sim_seconds"] == pytest.approx(160 * 0.01)  # frames × dt
            # 4 envs × 40 steps: every env ends at least one episode (the 40-step time limit)
            assert last["episodes"] >= 4 and rec["result"]["episodes"] == last["episodes"]
            assert 0 < rec["result"]["evals"][0]["wall_time"] < last["wall_time"]
    for name in ("curves_frames.png", "curves_episodes.png", "curves_sim_seconds.png",
                 "comparisons_frames.png", "comparisons_episodes.png",
                 "comparisons_sim_seconds.png", "profile.png"):
        assert (results_dir / name).read_bytes()[:8] == PNG
    rows = json.loads((results_dir / "summary.json").read_text())
    assert [r["variant"] for r in rows] == list(VARIANTS)
    for r in rows:
        assert ROW_KEYS <= set(r)
        assert r["system"] == "dubins" and r["algo"] == "sac" and r["seeds"] == 2
        assert r["budget_steps"] == 160 and len(r["steps_to_criterion"]) == 2
        assert len(r["final_success_rate"]) == 2 and len(r["final_return"]) == 2
    assert rows[0]["shaping"] == "none" and rows[0]["combine"] is None and rows[0]["beta"] is None
    assert rows[1]["shaping"] == "dclf" and rows[1]["combine"] == "sum"
    assert rows[1]["beta"] == 5.0 and rows[1]["gamma"] == 0.9 and rows[0]["gamma"] == 0.99
    # threshold 0: met at the first evaluation by every seed
    assert rows[0]["steps_to_criterion"] == [80, 80] and rows[0]["never_met"] == 0
    assert "vs_baseline" in rows[1]["stats"] and "vs_baseline" not in rows[0]["stats"]
    assert json.loads((results_dir.parent / "summary.json").read_text()) == rows
    table = (results_dir / "table.md").read_text()
    assert table.count("\n| dubins | SAC |") == 2 and "< 12e3 steps" in table
    return rows


@pytest.fixture(scope="module")
def local_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("local")
    cfg = _config(root)
    plan = plan_study(str(cfg))
    assert len(plan.pending) == 4 and not plan.finished
    assert execute(plan, workers=2, progress=False) == []
    rows = summarize(plan)
    return root, cfg, rows


def test_local_study_writes_every_file_and_the_summary_schema(local_study):
    root, cfg, rows = local_study
    assert _check_outputs(root / "res" / "dubins") == rows
    # run folders: the layout of `ndclf train`, one level down per variant
    assert (root / "runs" / "study" / VARIANTS[1] / "tiny" / "sac-dclf-seed1" /
            "checkpoint.pt").is_file()
    # a second invocation finds everything finished and rewrites the same rows
    again = plan_study(str(cfg))
    assert not again.pending and len(again.finished) == 4
    assert execute(again, progress=False) == []
    assert summarize(again, plots=False) == rows


def test_killed_study_resumes_and_ends_with_the_same_rows(local_study, tmp_path):
    from ndclf.neural import load_dclf
    from ndclf.rl.run import prepare, run_dir_for
    from ndclf.rl.train import train

    ref_root, _, ref_rows = local_study
    cfg_path = _config(tmp_path)
    # a study stopped part-way: one run finished and recorded (as a fresh clone has it: the
    # record in the results folder, no run folder) ...
    for src in res.run_paths(ref_root / "res" / "dubins", VARIANTS[0], 0):
        dst = tmp_path / "res" / "dubins" / src.relative_to(ref_root / "res" / "dubins")
        dst.parent.mkdir(parents=True, exist_ok=True)
        text = src.read_text().replace(str(ref_root), str(tmp_path))
        dst.write_text(text)
    # ... and one run killed mid-way, after its checkpoint at 80 frames
    spec = next(s for s in plan_study(str(cfg_path)).pending
                if s.variant == VARIANTS[1] and s.seed == 0)
    run_cfg = load_config(spec.config_path, list(spec.overrides))
    prepare(run_cfg).record()
    W = load_dclf(run_cfg.checkpoint_path)
    ckpt = run_dir_for(run_cfg) / "checkpoint.pt"

    def killed(x):
        if ckpt.is_file():  # killed in the batch after the 80-frame checkpoint
            raise KeyboardInterrupt("killed")
        return W(x)

    with pytest.raises(KeyboardInterrupt):
        train(prepare(run_cfg, potential=killed, check_folder=False))
    rerun = plan_study(str(cfg_path))
    assert len(rerun.finished) == 1 and len(rerun.pending) == 3
    assert execute(rerun, workers=2, progress=False) == []
    rows = summarize(rerun, plots=False)
    rec = res.read_run(tmp_path / "res" / "dubins", VARIANTS[1], 0)
    assert rec["resumed"] is True
    ident = lambda r: {k: r[k] for k in ROW_KEYS | {"variant", "seed_ids"}  # noqa: E731
                       if k not in ("steps_to_criterion", "final_success_rate", "final_return")}
    assert [ident(r) for r in rows] == [ident(r) for r in ref_rows]
    # runs that were not interrupted are bit-identical to the uninterrupted study's (same seed,
    # same result); the resumed one keeps its evaluation from before the kill
    new, ref = _curves(tmp_path / "res" / "dubins"), _curves(ref_root / "res" / "dubins")
    for key in ref:
        if key == (VARIANTS[1], 0):
            assert new[key][0] == ref[key][0] and new[key][-1]["frames"] == 160
        else:
            assert new[key] == ref[key], key


def test_ray_backend_runs_the_same_study(local_study, tmp_path):
    pytest.importorskip("ray")
    ref_root, _, ref_rows = local_study
    plan = plan_study(str(_config(tmp_path)), ["study.backend=ray"])
    assert execute(plan, workers=2, progress=False) == []
    rows = _check_outputs_after(plan)
    assert _curves(tmp_path / "res" / "dubins") == _curves(ref_root / "res" / "dubins")
    assert len(rows) == len(ref_rows)


def _check_outputs_after(plan):
    summarize(plan)
    return _check_outputs(plan.results_dir)


def test_bad_study_input_fails_before_any_file_is_written(tmp_path):
    cfg = _config(tmp_path)
    with pytest.raises(ConfigError, match="no variant 'nope'"):
        plan_study(str(cfg), variant_names=["nope"])
    with pytest.raises(ConfigError, match="study.seeds"):
        plan_study(str(cfg), ["study.seeds=0"])
    with pytest.raises(ConfigError, match="dclf-g0.9.*rl.gamma"):
        plan_study(str(_bad_variant(tmp_path)))
    assert not (tmp_path / "res").exists() and not (tmp_path / "runs").exists()


def _bad_variant(root: Path) -> Path:
    path = _config(root)
    data = yaml.safe_load(path.read_text())
    data["study"]["variants"][1]["overrides"]["rl.gamma"] = 7.0
    path.write_text(yaml.safe_dump(data))
    return path


def test_recorded_run_with_other_settings_is_refused(local_study, tmp_path):
    root, cfg, _ = local_study
    with pytest.raises(ConfigError, match="rl.sac.batch_size"):
        plan_study(str(cfg), ["rl.sac.batch_size=8"])
    # a smaller budget would truncate the recorded runs: refused too
    with pytest.raises(ConfigError, match="rl.frames"):
        plan_study(str(cfg), ["rl.frames=120"])


def test_raised_budget_continues_recorded_runs_from_their_checkpoints(local_study, tmp_path):
    ref_root, _, _ = local_study
    cfg_path = _config(tmp_path)
    # one run as this machine has it (record + run folder with its last checkpoint), one as a
    # fresh clone has it (the record only)
    for part in (Path("res") / "dubins" / "runs", Path("runs") / "study" / VARIANTS[1]):
        for src in (ref_root / part).rglob("*"):
            if src.is_file():
                dst = tmp_path / part / src.relative_to(ref_root / part)
                dst.parent.mkdir(parents=True, exist_ok=True)
                if src.suffix in (".json", ".yaml", ".csv"):
                    dst.write_text(src.read_text().replace(str(ref_root), str(tmp_path)))
                else:
                    dst.write_bytes(src.read_bytes())
    assert plan_study(str(cfg_path)).pending == []  # same budget: all four finished
    # the budget raised where a study's config raises it: in its `study.overrides`
    data = yaml.safe_load(cfg_path.read_text())
    data["study"]["overrides"] = ["rl.frames=240"]
    cfg_path.write_text(yaml.safe_dump(data))
    plan = plan_study(str(cfg_path))
    assert len(plan.pending) == 4 and not plan.finished and len(plan.extended) == 4
    plan.pending = [s for s in plan.pending if s.seed == 0]
    assert execute(plan, workers=2, progress=False) == []
    ref = _curves(ref_root / "res" / "dubins")
    new = _curves(tmp_path / "res" / "dubins")
    shaped = res.read_run(tmp_path / "res" / "dubins", VARIANTS[1], 0)
    plain = res.read_run(tmp_path / "res" / "dubins", VARIANTS[0], 0)
    # the run with a checkpoint goes on from 160 frames and keeps its first two evaluations;
    # the one without starts afresh at the new budget (same seed: the same first evaluations)
    assert shaped["resumed"] is True and plain["resumed"] is False
    for key in ((VARIANTS[1], 0), (VARIANTS[0], 0)):
        assert [e["frames"] for e in new[key]] == [80, 160, 240]
        assert new[key][:2] == ref[key], key
    assert shaped["result"]["total_frames"] == 240 and shaped["config"]["rl"]["frames"] == 240
    # the runs not yet continued stay pending; the continued ones are finished at 240
    again = plan_study(str(cfg_path))
    assert {(s.variant, s.seed) for s in again.pending} == {(v, 1) for v in VARIANTS}


def _record(seed, success, frames=(100, 200, 300), shaping="dclf"):
    evals = [{"frames": f, "sim_seconds": f * 0.01, "episodes": f // 50, "wall_time": 1.0,
              "success_rate": s, "mean_return": -10 + 10 * s} for f, s in zip(frames, success)]
    return {"variant": "v", "seed": seed, "system": "dubins",
            "config": {"rl": {"algo": "sac", "shaping": shaping, "gamma": 0.9, "beta": 50.0}},
            "result": {"finished": True, "total_frames": 300, "dt": 0.01, "wall_time": 12.0,
                       "evals": evals}}


def test_variant_row_steps_to_criterion_with_seeds_that_never_meet_it():
    crit = CriterionSettings(metric="success_rate", threshold=0.9)
    recs = [_record(2, [0.1, 0.9, 1.0]), _record(0, [0.95, 1.0, 1.0]),
            _record(1, [0.0, 0.5, 0.8])]
    row = res.variant_row("dubins", VariantSettings(name="v"), recs, crit, reps=100)
    assert row["seed_ids"] == [0, 1, 2]
    assert row["steps_to_criterion"] == [100, None, 200]
    assert row["sim_seconds_to_criterion"] == pytest.approx([1.0, None, 2.0])
    assert row["episodes_to_criterion"] == [2, None, 4]
    assert row["never_met"] == 1 and row["final_success_rate"] == [1.0, 0.8, 1.0]
    st = row["stats"]["steps_to_criterion_iqm"]
    # censored at the 300-step budget: IQM of (100, 300, 200) with 3 runs = scipy trim_mean
    # at 25% of 3 = 0 cut each side: the mean, 200
    assert st["point"] == pytest.approx(200.0) and st["censored_at_budget"] is True
    base = res.variant_row("dubins", VariantSettings(name="b"),
                           [_record(s, [0.0, 0.0, 0.1], shaping="none") for s in range(3)],
                           crit, reps=100)
    assert base["never_met"] == 3 and base["beta"] is None and base["combine"] is None
    row["baseline"] = "b"
    rows = [base, row]
    res.add_comparisons(rows, reps=100)
    vs = row["stats"]["vs_baseline"]
    assert vs["prob_improvement_final_metric"]["point"] == pytest.approx(1.0)
    # steps: 100 and 200 beat the baseline's 300 (censored); 300 ties: (1 + 1 + 0.5) / 3
    assert vs["prob_fewer_steps_to_criterion"]["point"] == pytest.approx(2.5 / 3)
    assert "vs_baseline" not in base["stats"]
    # steps censored at 300: IQMs (with 3 runs, the means) 200 and 300
    assert vs["steps_ratio_iqm"] == pytest.approx(200 / 300) and vs["censored"] is True
    assert [c["label"] for c in row["stats"]["comparisons"]] == ["same discount"]


def test_declared_comparisons_are_computed_and_tabled():
    from ndclf.study.settings import ComparisonSettings
    from ndclf.study.table import markdown_table
    crit = CriterionSettings(metric="success_rate", threshold=0.9)
    fast = res.variant_row("dubins", VariantSettings(name="fast", baseline="slow"),
                           [_record(s, [1.0, 1.0, 1.0]) for s in range(2)], crit, reps=100)
    slow = res.variant_row("dubins", VariantSettings(name="slow"),
                           [_record(s, [0.0, 0.0, 1.0], shaping="none") for s in range(2)],
                           crit, reps=100)
    other = res.variant_row("dubins", VariantSettings(name="other"),
                            [_record(s, [0.0, 1.0, 1.0], shaping="none") for s in range(3)],
                            crit, reps=100)
    rows = [slow, fast, other]
    pairs = [ComparisonSettings("fast", "other", "paper pair"),
             ComparisonSettings("other", "slow"), ComparisonSettings("fast", "missing")]
    comps = res.add_comparisons(rows, reps=100, pairs=pairs)
    assert [(c["variant"], c["against"], c["label"]) for c in comps] == [
        ("fast", "slow", "same discount"), ("fast", "other", "paper pair"),
        ("other", "slow", None)]
    by = {(c["variant"], c["against"]): c for c in comps}
    # every seed met it: fast at 100 steps, other at 200, slow at 300
    assert by["fast", "other"]["steps_ratio_iqm"] == pytest.approx(0.5)
    assert by["fast", "other"]["steps_ratio_iqm_ci"] == pytest.approx([0.5, 0.5])
    assert by["fast", "slow"]["steps_ratio_iqm"] == pytest.approx(1 / 3)
    assert by["other", "slow"]["prob_fewer_steps_to_criterion"]["point"] == pytest.approx(1.0)
    assert by["fast", "other"]["censored"] is False
    assert fast["stats"]["vs_baseline"]["baseline"] == "slow"
    assert "vs_baseline" not in other["stats"] and len(other["stats"]["comparisons"]) == 1
    table = markdown_table(rows)
    assert "| fast | other | paper pair | 0.50× [0.50, 0.50] | 1.00 [1.00, 1.00] |" in table
    assert "| other | slow |  | 0.67× [0.67, 0.67] |" in table


def test_comparisons_must_name_variants(tmp_path):
    path = _config(tmp_path)
    data = yaml.safe_load(path.read_text())
    data["study"]["comparisons"] = [{"variant": VARIANTS[1], "against": "nope"}]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"comparisons\[0\]\.against: 'nope' is not a variant; "
                                          r"allowed: none-g0.99, dclf-g0.9"):
        plan_study(str(path))
    data["study"]["comparisons"] = [{"variant": VARIANTS[1], "against": VARIANTS[1]}]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="variant and against are both"):
        plan_study(str(path))


def test_report_only_runs_nothing_and_rewrites_the_summary(local_study, capsys):
    from ndclf.cli import main
    root, cfg, rows = local_study
    results_dir = root / "res" / "dubins"
    (results_dir / "summary.json").unlink()
    # one more seed per variant is pending, but --report-only must not run it
    assert main(["study", str(cfg), "--seeds", "3", "--report-only", "--no-plots",
                 "--no-progress"]) == 0
    assert json.loads((results_dir / "summary.json").read_text()) == rows
    assert not list((root / "runs").rglob("*seed2*"))
    assert not (results_dir / "runs" / VARIANTS[0] / "seed2.json").exists()
    assert "| dubins | SAC |" in capsys.readouterr().out


def test_readme_gets_the_table_between_its_markers(local_study, tmp_path, capsys):
    from ndclf.cli import main
    root, cfg, _ = local_study
    readme = tmp_path / "README.md"
    before, after = "# Results\n\nintro\n", "\nconclusion\n"
    readme.write_text(before + "<!-- study-table: dubins -->\nold table\n"
                      "<!-- /study-table: dubins -->" + after)
    assert main(["study", str(cfg), "--report-only", "--no-plots", "--no-progress",
                 "--readme", str(readme)]) == 0
    table = (root / "res" / "dubins" / "table.md").read_text()
    assert readme.read_text() == (before + "<!-- study-table: dubins -->\n" + table.rstrip()
                                  + "\n<!-- /study-table: dubins -->" + after)
    assert "| dclf-g0.9 | none-g0.99 | same discount |" in table
    # a file without the markers fails before anything runs or is written, naming them
    readme.write_text("no markers\n")
    capsys.readouterr()
    assert main(["study", str(cfg), "--seeds", "3", "--no-plots", "--no-progress",
                 "--readme", str(readme)]) == 2
    assert "<!-- study-table: dubins -->" in capsys.readouterr().err
    assert readme.read_text() == "no markers\n" and not list((root / "runs").rglob("*seed2*"))


def test_docs_page_holds_the_table_and_the_plots(local_study, tmp_path, capsys):
    from ndclf.cli import main
    root, cfg, _ = local_study
    results = root / "res" / "dubins"
    (results / "curves_frames.png").write_bytes(b"\x89PNG fake")
    (results / "extra.png").write_bytes(b"\x89PNG other")
    docs = tmp_path / "site"
    assert main(["study", str(cfg), "--report-only", "--no-plots", "--no-progress",
                 "--docs", str(docs)]) == 0
    page = (docs / "dubins" / "study.md").read_text()
    table = (results / "table.md").read_text()
    assert table.rstrip() in page
    assert f"ndclf study {cfg} --report-only --docs {docs}" in page  # the command, as run
    assert "![dubins: evaluation curves" in page and "(curves_frames.png)" in page
    assert "(extra.png)" in page  # other figures too, under their own heading
    assert (docs / "dubins" / "curves_frames.png").read_bytes() == b"\x89PNG fake"
    from ndclf.study.docs_page import docs_page
    crit = load_config(str(cfg)).study.criterion
    assert page == docs_page("dubins", table, results, f"ndclf study {cfg} --report-only --docs "
                             f"{docs}", f"{crit.metric} ≥ {crit.threshold:g}")  # one function writes it
    # a file where the folder should be: refused before any run, nothing written
    bad = tmp_path / "file"
    bad.write_text("x")
    capsys.readouterr()
    assert main(["study", str(cfg), "--report-only", "--no-plots", "--docs", str(bad)]) == 2
    assert "--docs" in capsys.readouterr().err and bad.read_text() == "x"


def test_paste_table_replaces_only_the_marked_block():
    from ndclf.study.table import paste_table
    doc = "a\n<!-- study-table: x -->\nold\n<!-- /study-table: x -->\nb\n<!-- study-table: y -->\n" \
          "keep\n<!-- /study-table: y -->\n"
    out = paste_table(doc, "x", "| new |\n")
    assert out == doc.replace("old", "| new |")
    assert paste_table(out, "x", "| new |\n") == out  # idempotent
    for bad in ("a\n", doc + "<!-- study-table: x -->\n",
                "<!-- /study-table: x -->\n<!-- study-table: x -->\n"):
        with pytest.raises(ValueError, match="study-table: x"):
            paste_table(bad, "x", "t")


def test_report_only_needs_no_W_files(local_study, monkeypatch):
    # as on a fresh clone holding the recorded results but not the files W is read from
    import ndclf.rl.run as run_module
    from ndclf.cli import main

    def missing(cfg):
        if cfg.rl.shaping != "none":
            raise run_module.ShapingSourceError("W files missing (simulated)")

    monkeypatch.setattr(run_module, "check_shaping_source", missing)
    root, cfg, rows = local_study
    with pytest.raises(ConfigError, match="simulated"):
        plan_study(str(cfg))  # running would need W
    assert main(["study", str(cfg), "--report-only", "--no-plots", "--no-progress"]) == 0
    summary = json.loads((root / "res" / "dubins" / "summary.json").read_text())
    assert [r["variant"] for r in summary] == [r["variant"] for r in rows]


def test_plan_total_counts_a_run_that_finished_mid_study_once():
    from ndclf.study.runner import RunSpec, StudyPlan
    specs = [RunSpec("c.yaml", (), "a", seed, "/") for seed in (0, 1)]
    plan = StudyPlan("c.yaml", None, [], Path("r"), Path("l"), pending=specs)
    assert plan.total == 2
    plan.finished[("a", 0)] = {}  # what on_done does while execute still runs
    assert plan.total == 2
    plan.finished[("b", 0)] = {}
    assert plan.total == 3


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_run_held_by_another_process_goes_to_the_end_of_the_queue(tmp_path, capsys, backend):
    """Two studies on one variant: a run whose folder another live process holds is not waited
    for while other runs are free. Here the lock of seed 0 names this (live) test process, and
    is released only once seed 1 is recorded (or after 4 minutes, so that a wrong order fails
    rather than hangs; a minute was too short for Ray's start and one run on a loaded machine):
    with one worker, seed 1 must be recorded first, then seed 0 waited for and run."""
    import os
    import threading
    import time

    from ndclf.rl.run import run_dir_for
    from ndclf.rl.run_folder import lock_path

    if backend == "ray":
        pytest.importorskip("ray")

    cfg = _config(tmp_path)
    plan = plan_study(str(cfg), variant_names=[VARIANTS[0]])
    first = plan.pending[0]
    assert (first.variant, first.seed) == (VARIANTS[0], 0)
    lock = lock_path(run_dir_for(load_config(first.config_path, list(first.overrides))))
    lock.parent.mkdir(parents=True, exist_ok=True)
    lock.write_text(f"{os.getpid()} elsewhere\n")  # held by a live process that is not a worker
    results = tmp_path / "res" / "dubins"
    second_json = res.run_paths(results, VARIANTS[0], 1)[1]
    released_after_second = []

    def release():
        deadline = time.monotonic() + 240
        while not second_json.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        released_after_second.append(second_json.is_file())
        lock.unlink()

    thread = threading.Thread(target=release, daemon=True)
    thread.start()
    assert execute(plan, backend=backend, workers=1, progress=False) == []
    thread.join(timeout=250)
    assert released_after_second == [True], "seed 1 waited behind the busy seed 0"
    first_json = res.run_paths(results, VARIANTS[0], 0)[1]
    assert first_json.stat().st_mtime_ns > second_json.stat().st_mtime_ns
    rec = res.read_run(results, VARIANTS[0], 0)
    assert rec["result"]["finished"] and rec["result"]["total_frames"] >= 160
    err = capsys.readouterr()
    busy = [line for line in (err.out + err.err).splitlines()
            if line.startswith(f"[{VARIANTS[0]}/seed0] busy, run after the others: run folder")]
    assert len(busy) == 1 and busy[0].endswith("if no such process runs")  # no Ray traceback
