"""A variant's own ``seeds`` / ``first_seed`` (headline rows on fresh seeds beside tuning rows):
planned runs, ``--seeds``, summary rows, table, comparisons and study.json use each variant's own
seed list. No training: records are built from the planned run configs."""

import json
from pathlib import Path

import pytest
from study_helpers import fake_record, tiny_config

from ndclf.config import ConfigError, load_config
from ndclf.study import results as res
from ndclf.study.runner import plan_study, summarize
from ndclf.study.settings import StudySettings, VariantSettings


def _config(root: Path, fresh: dict) -> Path:
    return tiny_config(root, {
        "seeds": 2, "bootstrap_reps": 50,
        "criterion": {"metric": "success_rate", "threshold": 0.9},
        "variants": [
            {"name": "tune", "overrides": {"rl.gamma": 0.99}},
            {"name": "fresh", "overrides": {"rl.gamma": 0.99}, **fresh},
            {"name": "shaped", "overrides": {"rl.gamma": 0.9}, "baseline": "tune"}],
        "comparisons": [{"variant": "shaped", "against": "fresh", "label": "headline"}]})


def _planned(plan) -> dict:
    out = {}
    for s in plan.pending:
        out.setdefault(s.variant, []).append(s.seed)
    return {k: sorted(v) for k, v in out.items()}


@pytest.mark.parametrize("fresh, seeds_flag, expected", [
    ({"first_seed": 100, "seeds": 3}, None, [100, 101, 102]),
    ({"first_seed": 100, "seeds": 3}, 5, [100, 101, 102]),  # --seeds leaves its own seeds alone
    ({"first_seed": 100}, None, [100, 101]),                 # count from study.seeds ...
    ({"first_seed": 100}, 4, [100, 101, 102, 103]),          # ... which --seeds sets
    ({"seeds": 1}, 4, [0]),
])
def test_a_variant_runs_its_own_seeds(tmp_path, fresh, seeds_flag, expected):
    cfg = _config(tmp_path, fresh)
    ov = [] if seeds_flag is None else [f"study.seeds={seeds_flag}"]
    plan = plan_study(str(cfg), ov, preflight_runs=False)
    n = seeds_flag or 2
    assert _planned(plan) == {"tune": list(range(n)), "fresh": expected,
                              "shaped": list(range(n))}
    spec = next(s for s in plan.pending if s.variant == "fresh" and s.seed == expected[-1])
    assert load_config(spec.config_path, list(spec.overrides)).rl.seed == expected[-1]


@pytest.mark.parametrize("bad, message", [
    ({"seeds": 0}, r"variants\[1\]\.seeds: seeds must be an integer >= 1, got 0"),
    ({"first_seed": -1}, r"variants\[1\]\.first_seed: first_seed must be an integer >= 0"),
    ({"seeds": 2.5}, r"variants\[1\]\.seeds: expected int"),
    ({"first_seed": "100"}, r"variants\[1\]\.first_seed"),
])
def test_bad_variant_seeds_are_refused_naming_the_field(tmp_path, bad, message):
    with pytest.raises(ConfigError, match=message):
        plan_study(str(_config(tmp_path, bad)), preflight_runs=False)


def test_seeds_of_falls_back_to_the_study_field_by_field():
    study = StudySettings(variants=[VariantSettings("a")], seeds=3, first_seed=5)
    assert study.seeds_of(VariantSettings("a")) == [5, 6, 7]
    assert study.seeds_of(VariantSettings("b", seeds=2)) == [5, 6]
    assert study.seeds_of(VariantSettings("c", first_seed=100)) == [100, 101, 102]
    assert study.seeds_of(VariantSettings("d", first_seed=100, seeds=1)) == [100]


def test_report_table_summary_and_comparisons_use_each_variants_seeds(tmp_path, capsys):
    from ndclf.cli import main
    cfg = _config(tmp_path, {"first_seed": 100, "seeds": 3})
    plan = plan_study(str(cfg), preflight_runs=False)
    results_dir = tmp_path / "res" / "dubins"
    for spec in plan.pending:
        res.write_run(results_dir, fake_record(spec, 1.0 if spec.variant == "shaped" else 0.0))
    # a record of the fresh variant on a seed outside its list is not part of its row
    stray = fake_record(next(s for s in plan.pending if s.variant == "tune"), 0.0)
    res.write_run(results_dir, {**stray, "variant": "fresh"})
    # --seeds 1 limits the study's own seeds, not the fresh variant's
    assert main(["study", str(cfg), "--report-only", "--seeds", "1", "--no-plots",
                 "--no-progress"]) == 0
    # ... and the records the report leaves out are named, not silently dropped
    err = capsys.readouterr().err
    assert ("note: 3 record(s) in " in err and "are not in its table: fresh seed 0; shaped seed 1;"
            " tune seed 1 (" in err), err
    rows = {r["variant"]: r for r in json.loads((results_dir / "summary.json").read_text())}
    assert rows["fresh"]["seed_ids"] == [100, 101, 102] and rows["fresh"]["seeds"] == 3
    assert rows["tune"]["seed_ids"] == [0] and rows["shaped"]["seed_ids"] == [0]
    assert len(rows["fresh"]["final_metric"]) == 3
    (c,) = [c for c in rows["shaped"]["stats"]["comparisons"] if c["label"] == "headline"]
    assert c["against"] == "fresh" and c["prob_improvement_final_metric"]["point"] == 1.0
    table = (results_dir / "table.md").read_text()
    assert "| fresh | 0.99 | – | 3 (100–102) |" in table
    assert "| tune | 0.99 | – | 1 |" in table
    study = json.loads((results_dir / "study.json").read_text())
    entries = {v["name"]: v for v in study["variants"]}
    assert entries["fresh"]["seeds"] == [100, 101, 102] and "seeds" not in entries["tune"]
    assert study["seeds"] == [0]
    # and the plan: the fresh variant's records are finished, the rest of the study too
    again = plan_study(str(cfg), preflight_runs=False)
    assert not again.pending and len(again.finished) == 3 + 2 + 2
    assert again.unplanned == {"fresh": [0]}  # at the study's own 2 seeds only the stray
    assert [r["seed_ids"] for r in summarize(again, plots=False)] == [[0, 1], [100, 101, 102],
                                                                       [0, 1]]
