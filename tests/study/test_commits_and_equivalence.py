"""Issue 38: a study's rows say which commits their seeds ran on, a comparison whose two sides
ran on different commits is marked (table.md and summary.json) unless an equivalence record
vouches for it, a resumed run says why, and the bootstrap is stable to the printed digits."""

import json

import numpy as np
import pytest

from ndclf.study import results as res
from ndclf.study import stats
from ndclf.study.runner import resume_reason
from ndclf.study.settings import CriterionSettings, VariantSettings
from ndclf.study.table import commit_status, commits_cell, markdown_table

A, B = "a" * 40, "b" * 40


def _record(seed, steps, commit):
    evals = [{"frames": 1000 * (i + 1), "episodes": i + 1, "sim_seconds": 10.0 * (i + 1),
              "wall_time": 1.0, "success_rate": 1.0 if 1000 * (i + 1) >= steps else 0.0,
              "mean_return": -1.0} for i in range(10)]
    rec = {"variant": "v", "seed": seed, "system": "toy",
           "config": {"rl": {"algo": "sac", "shaping": "none", "gamma": 0.9, "beta": 1.0}},
           "result": {"total_frames": 10000, "dt": 0.01, "wall_time": 1.0, "evals": evals}}
    if commit:
        rec["provenance"] = {"code": {"commit": commit, "dirty": False, "diff_sha256": None}}
    return rec


def _rows(shaped_commit, base_commit):
    crit = CriterionSettings()
    shaped = res.variant_row("toy", VariantSettings("shaped", baseline="base"),
                             [_record(s, 3000 + 1000 * s, shaped_commit) for s in range(3)],
                             crit, reps=500)
    base = res.variant_row("toy", VariantSettings("base"),
                           [_record(s, 6000 + 1000 * s, base_commit) for s in range(3)],
                           crit, reps=500)
    return [shaped, base]


def _eq(tmp_path, commits, identical=True, **cover):
    folder = tmp_path / res.EQUIVALENCE_DIR
    folder.mkdir(exist_ok=True)
    rec = {"kind": "equivalence", "commits": commits, "identical": identical,
           "covers": [{"variant": "shaped", "against": "base", **cover}]}
    (folder / "pair.json").write_text(json.dumps(rec))
    return res.load_equivalences(tmp_path)


def test_rows_list_the_commits_of_their_seeds_and_unrecorded_ones():
    rows = _rows(A, None)
    assert rows[0]["commits"] == [["aaaaaaa"]] * 3 and commits_cell(rows[0]) == "aaaaaaa (3)"
    assert commits_cell(rows[1]) == "unrecorded (3)"


def test_one_commit_is_fine_and_different_commits_are_marked(tmp_path):
    rows = _rows(A, A)
    (c,) = res.add_comparisons(rows, reps=500)
    assert c["same_commit"] is True and commit_status(c) == "same (aaaaaaa)"
    rows = _rows(A, B)
    (c,) = res.add_comparisons(rows, reps=500)
    assert c["same_commit"] is False and c["equivalence"] is None
    assert c["commits"] == {"variant": ["aaaaaaa"], "against": ["bbbbbbb"]}
    assert "different: aaaaaaa vs bbbbbbb; NO equivalence record" in markdown_table(rows)
    assert rows[0]["stats"]["vs_baseline"]["commits"] == c["commits"]  # summary.json too


def test_an_equivalence_record_of_both_commits_vouches_for_the_pair(tmp_path):
    rows = _rows(A, B)
    (c,) = res.add_comparisons(rows, reps=500, equivalences=_eq(tmp_path, [A, B]))
    assert c["equivalence"] == "equivalence/pair.json"
    assert "equivalent: equivalence/pair.json" in markdown_table(rows)
    # not identical, or missing a commit: no
    for eqs in (_eq(tmp_path, [A, B], identical=False), _eq(tmp_path, [A])):
        rows = _rows(A, B)
        (c,) = res.add_comparisons(rows, reps=500, equivalences=eqs)
        assert c["equivalence"] is None


def test_unrecorded_sides_need_the_commits_the_record_states(tmp_path):
    rows = _rows(None, None)
    (c,) = res.add_comparisons(rows, reps=500, equivalences=_eq(tmp_path, [A, B]))
    assert c["same_commit"] is None and c["equivalence"] is None
    assert commit_status(c) == "unrecorded"
    rows = _rows(A, None)
    (c,) = res.add_comparisons(rows, reps=500)
    assert commit_status(c) == "unrecorded: aaaaaaa vs unrecorded; NO equivalence record"
    eqs = _eq(tmp_path, [A, B], variant_commits=["aaaaaaa"], against_commits=["bbbbbbb"])
    rows = _rows(None, None)
    (c,) = res.add_comparisons(rows, reps=500, equivalences=eqs)
    assert c["equivalence"] == "equivalence/pair.json"


def test_resume_reason_names_budget_stop_and_other_process(tmp_path):
    import yaml
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"rl": {"frames": 1000}}))
    (tmp_path / "checkpoint.json").write_text(json.dumps({"frames": 800}))
    assert resume_reason(tmp_path, 5000, False).startswith("budget raised: rl.frames 1000 -> "
                                                           "5000")
    assert resume_reason(tmp_path, 1000, False).startswith("stopped before it finished")
    assert "at 800 frames" in resume_reason(tmp_path, 1000, False)
    assert resume_reason(tmp_path, 1000, True).startswith("finished by another process")


def test_bootstrap_matches_rliable_and_is_stable_to_the_printed_digits():
    """The vectorised bootstrap estimates the same interval as rliable's, and at the default
    replications the ends move by less than half the printed digit between generator seeds."""
    from rliable import library, metrics
    x = np.array([5000, 15000, 19000, 4000, 3000, 8000, 9000, 12000, 6000, 7000], float)
    y = np.array([16000, 17000, 18000, 14000, 14000, 15000, 16000, 20000, 13000, 30000], float)
    ours = stats.iqm_estimate(x, 20000)
    np.random.seed(0)
    _, ci = library.get_interval_estimates({"x": x.reshape(-1, 1)},
                                           lambda s: np.array([metrics.aggregate_iqm(s)]),
                                           reps=20000)
    assert ours["ci"] == pytest.approx(ci["x"][:, 0], rel=0.02)
    assert ours["point"] == pytest.approx(stats.iqm(x))
    ends = [stats.ratio_estimate(x, y, seed=s)["ci"] for s in range(4)]
    assert {f"{lo:.2f} {hi:.2f}" for lo, hi in ends} == {f"{ends[0][0]:.2f} {ends[0][1]:.2f}"}
    e = stats.improvement_estimate(x, y, higher_is_better=False)
    assert e["reps"] == stats.DEFAULT_REPS >= 20000 and max(e["mc_error"]) < 0.005
    assert "stratified bootstrap over seeds, 500 resamples" in markdown_table(_rows(A, A))
