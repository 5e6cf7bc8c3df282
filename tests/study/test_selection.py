"""The headline pair's selection rule (``study.selection``, ``ndclf study --select``): lowest mean
steps on the tuning seeds, a never-met seed counted at its own run's budget, ties to the higher
mean final metric, no pick while a record is missing. No training: records are toy dicts, or
built from planned run configs as in test_variant_seeds.

Mutations tried (each fails a test here): dropping never-met seeds from the mean instead of
counting them at the budget; a fixed budget instead of each record's ``rl.frames``; the tie
broken towards the lower final metric; a pick made on an incomplete side.
"""

import json
from pathlib import Path

import pytest
from study_helpers import REPO, fake_record, tiny_config

from ndclf.config import ConfigError, load_config
from ndclf.study import results as res
from ndclf.study.runner import plan_study
from ndclf.study.selection import candidate, markdown, pick, select_pair
from ndclf.study.settings import SelectionSettings


def _rec(reach_at, frames=1000, final=0.5, metric="success_rate"):
    """A toy record whose metric jumps to 1 at ``reach_at`` frames (None: never) and ends at
    ``final`` (when it never met the criterion) on a budget of ``frames``."""
    evals = []
    for f in range(100, frames + 1, 100):
        hit = reach_at is not None and f >= reach_at
        evals.append({"frames": f, metric: 1.0 if hit else 0.1})
    evals[-1][metric] = 1.0 if reach_at is not None else final
    return {"config": {"rl": {"frames": frames}}, "result": {"evals": evals}}


def _loader(table):
    return lambda v, k: table.get((v, k))


def test_a_never_met_seed_counts_at_its_own_runs_budget():
    recs = {("a", 0): _rec(None, frames=600), ("a", 1): _rec(100), ("a", 2): _rec(100),
            ("b", 0): _rec(300), ("b", 1): _rec(300), ("b", 2): _rec(300)}
    a, b = (candidate(v, [0, 1, 2], _loader(recs), "success_rate", 0.9) for v in "ab")
    assert a.steps == [None, 100, 100] and a.budgets == [600, 1000, 1000]
    assert a.mean_steps == pytest.approx((600 + 100 + 100) / 3) and a.censored
    assert b.mean_steps == 300 and not b.censored
    assert pick([a, b]) == "a"  # 267 < 300 with the never-met seed at its 600-frame budget
    # at a larger budget the same never-met seed makes "a" the slower one
    recs[("a", 0)] = _rec(None, frames=1000)
    a = candidate("a", [0, 1, 2], _loader(recs), "success_rate", 0.9)
    assert a.mean_steps == pytest.approx(400) and pick([a, b]) == "b"


def test_ties_go_to_the_higher_final_metric_then_the_first_listed():
    recs = {("lo", 0): _rec(None, final=0.2), ("hi", 0): _rec(None, final=0.7),
            ("hi2", 0): _rec(None, final=0.7)}
    cands = [candidate(v, [0], _loader(recs), "success_rate", 0.9) for v in ("lo", "hi", "hi2")]
    assert [c.mean_steps for c in cands] == [1000, 1000, 1000]
    assert pick(cands) == "hi"


def test_no_pick_while_a_record_is_missing_and_the_table_names_it():
    recs = {("a", 0): _rec(100), ("a", 1): _rec(100), ("b", 0): _rec(900)}
    sel = SelectionSettings(seeds=[0, 1], shaped=["a"], baseline=["b"]).validate()
    out = select_pair(sel, _loader(recs), "success_rate", 0.9)
    assert out.shaped_pick == "a" and out.baseline_pick is None
    text = markdown(out, [0, 1], "success_rate", {"a": "a-fresh"})
    assert "shaped: a (headline rows: a-fresh)" in text
    assert "baseline: no pick yet; missing records: b/seed1" in text
    assert "| baseline | b | 900 | – | – | – |" in text


@pytest.mark.parametrize("kwargs, message", [
    ({"seeds": []}, "seeds"), ({"seeds": [0, 0]}, "seeds"), ({"shaped": []}, "shaped"),
    ({"baseline": ["x", "x"]}, "baseline"), ({"shaped": ["x"], "baseline": ["x"]}, "shaped"),
])
def test_bad_selections_are_refused_naming_the_field(kwargs, message):
    base = {"seeds": [0, 1], "shaped": ["s"], "baseline": ["b"], **kwargs}
    with pytest.raises(ValueError, match=message):
        SelectionSettings(**base).validate()


def _config(root: Path, selection: dict) -> Path:
    return tiny_config(root, {
        "seeds": 2, "criterion": {"metric": "success_rate", "threshold": 0.9},
        "variants": [{"name": "slow", "overrides": {"rl.gamma": 0.99}},
                     {"name": "fast", "overrides": {"rl.gamma": 0.95}},
                     {"name": "shaped", "overrides": {"rl.gamma": 0.9}},
                     {"name": "shaped-fresh", "overrides": {"rl.gamma": 0.9}, "first_seed": 100},
                     {"name": "fast-fresh", "overrides": {"rl.gamma": 0.95}, "first_seed": 100}],
        "selection": selection})


def _record(spec, reach_at) -> dict:
    """A record of ``spec`` whose success jumps to 1 at ``reach_at`` frames (None: never)."""
    return fake_record(spec, lambda f: reach_at is not None and f >= reach_at)


def test_select_command_prints_the_pick_and_writes_nothing(tmp_path, capsys):
    from ndclf.cli import main
    cfg = _config(tmp_path, {"seeds": [0, 1], "shaped": ["shaped"], "baseline": ["slow", "fast"],
                             "headline": {"shaped": "shaped-fresh"}})
    results_dir = tmp_path / "res" / "dubins"
    plan = plan_study(str(cfg), preflight_runs=False)
    reach = {"slow": None, "fast": 100, "shaped": 50}
    for spec in plan.pending:
        if spec.variant in reach and not (spec.variant == "fast" and spec.seed == 1):
            res.write_run(results_dir, _record(spec, reach[spec.variant]))
    before = sorted(p.name for p in results_dir.rglob("*"))
    assert main(["study", str(cfg), "--select"]) == 3  # fast/seed1 missing: no baseline pick
    out = capsys.readouterr().out
    assert "baseline: no pick yet; missing records: fast/seed1" in out
    assert "shaped: shaped (headline rows: shaped-fresh)" in out
    spec = next(s for s in plan.pending if s.variant == "fast" and s.seed == 1)
    res.write_run(results_dir, _record(spec, 100))
    assert main(["study", str(cfg), "--select"]) == 0
    out = capsys.readouterr().out
    assert "baseline: fast" in out and "| baseline | slow | never | never | ≥ 100 |" in out
    assert "run the headline pair" not in out  # the baseline's fresh rows are not declared
    after = sorted(p.name for p in results_dir.rglob("*"))
    assert after == sorted(before + ["seed1.csv", "seed1.json"])  # only the record added here


def test_selection_names_must_be_variants(tmp_path):
    cfg = _config(tmp_path, {"seeds": [0], "shaped": ["shaped"], "baseline": ["nope"]})
    with pytest.raises(ConfigError, match=r"selection\.baseline: 'nope' is not a variant"):
        load_config(cfg)
    cfg = _config(tmp_path, {"seeds": [0], "shaped": ["shaped"], "baseline": ["slow"],
                             "headline": {"fast": "shaped-fresh"}})
    with pytest.raises(ConfigError, match=r"selection\.headline: 'fast' is not a candidate"):
        load_config(cfg)
    cfg = _config(tmp_path, {"seeds": [0], "shaped": [], "baseline": ["slow"]})
    with pytest.raises(ConfigError, match=r"study\.selection.*shaped"):
        load_config(cfg)


def test_lunar_lander_selection_on_the_committed_records():
    """The committed PPO tuning rows at 0.98 (README: β 1 411648, 520192, 430080; the unshaped
    run 751616, 591872, 761856) through the command's own loader."""
    sel = SelectionSettings(seeds=[0, 1, 2], shaped=["ppo-dclf-g0.98", "ppo-dclf-g0.98-b100"],
                            baseline=["ppo-none-g0.98", "ppo-none-g0.85"]).validate()
    root = REPO / "results" / "lunar_lander"
    out = select_pair(sel, lambda v, k: res.load_run(root, v, k)[0], "mean_return", 200.0)
    shaped = {c.variant: c for c in out.shaped}
    assert shaped["ppo-dclf-g0.98"].steps == [411648, 520192, 430080]
    assert out.shaped_pick == "ppo-dclf-g0.98"
    base = {c.variant: c for c in out.baseline}
    assert base["ppo-none-g0.98"].steps == [751616, 591872, 761856]
    assert base["ppo-none-g0.85"].steps == [None] * 3
    assert base["ppo-none-g0.85"].mean_steps == 1_000_000  # counted at the 1e6 PPO budget
    assert out.baseline_pick == "ppo-none-g0.98"
    rec = json.loads((root / "runs" / "ppo-none-g0.85" / "seed0.json").read_text())
    assert rec["config"]["rl"]["frames"] == 1_000_000


def test_select_without_a_selection_section_is_refused(tmp_path, capsys):
    from ndclf.cli import main
    cfg = tiny_config(tmp_path, {"variants": [{"name": "a"}]})
    assert main(["study", str(cfg), "--select"]) == 2
    assert "--select needs a study.selection section" in capsys.readouterr().err
    assert main(["study", str(cfg), "--select", "--report-only"]) == 2
    assert "--select runs and writes nothing" in capsys.readouterr().err


def test_select_prints_the_fresh_pairs_command_once_both_sides_are_picked(tmp_path, capsys):
    from ndclf.cli import main
    cfg = _config(tmp_path, {"seeds": [0], "shaped": ["shaped"], "baseline": ["fast"],
                             "headline": {"shaped": "shaped-fresh", "fast": "fast-fresh"}})
    for spec in plan_study(str(cfg), preflight_runs=False).pending:
        if spec.variant in ("shaped", "fast") and spec.seed == 0:
            res.write_run(tmp_path / "res" / "dubins", _record(spec, 100))
    assert main(["study", str(cfg), "--select"]) == 0
    assert (f"run the headline pair: ndclf study {cfg} --variants shaped-fresh fast-fresh"
            in capsys.readouterr().out)
