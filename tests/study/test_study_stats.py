"""Study statistics against closed forms: IQM, bootstrap intervals, probability of improvement,
performance profiles, steps-to-criterion, step resampling."""

import numpy as np
import pytest

from ndclf.study import stats


def test_iqm_is_the_mean_of_the_middle_half():
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)          # (3+4+5+6)/4
    assert stats.iqm([100, 0, 10, 10, 0, 10, 100, 10]) == pytest.approx(10.0)  # outliers cut
    assert stats.iqm([3.0] * 5) == pytest.approx(3.0)
    with pytest.raises(ValueError):
        stats.iqm([])


def test_iqm_interval_contains_the_true_value_and_collapses_on_a_constant():
    rng = np.random.RandomState(1)
    x = 5.0 + rng.standard_normal(40)  # symmetric: the population IQM is the mean, 5
    p, lo, hi = stats.iqm_interval(x, reps=500)
    assert p == pytest.approx(stats.iqm(x))
    assert lo < 5.0 < hi and lo < p < hi
    assert hi - lo < 1.5  # ~ 4 standard errors of a 40-sample IQM
    assert stats.iqm_interval([2.0] * 6, reps=100) == pytest.approx((2.0, 2.0, 2.0))
    assert stats.iqm_interval(x, reps=500) == stats.iqm_interval(x, reps=500)  # seeded


def test_probability_of_improvement_closed_forms():
    x, y = [5.0, 6.0, 7.0], [1.0, 2.0, 3.0]
    assert stats.probability_of_improvement(x, y, reps=200) == pytest.approx((1.0, 1.0, 1.0))
    assert stats.probability_of_improvement(y, x, reps=200)[0] == pytest.approx(0.0)
    assert stats.probability_of_improvement(x, x, reps=200)[0] == pytest.approx(0.5)
    # lower is better (steps): fewer steps dominate
    assert stats.probability_of_improvement(y, x, reps=200,
                                            higher_is_better=False)[0] == pytest.approx(1.0)
    # one of 4 pairs won, one tied: (1 + 0.5) / 4
    assert stats.probability_of_improvement([1.0, 2.0], [2.0, 3.0],
                                            reps=200)[0] == pytest.approx(0.125)


def test_iqm_ratio_interval_closed_forms():
    # constant samples: every bootstrap replication gives the same ratio
    assert stats.iqm_ratio_interval([6.0] * 4, [3.0] * 5, reps=100) == pytest.approx((2, 2, 2))
    x, y = [1, 2, 3, 4, 5, 6, 7, 8], [10, 10, 20, 20, 30, 30, 40, 40]
    p, lo, hi = stats.iqm_ratio_interval(x, y, reps=300)
    assert p == pytest.approx(4.5 / 25.0)               # IQMs (3+4+5+6)/4 and (20+20+30+30)/4
    assert lo < p < hi
    # a sample scaled by c: the ratio scales by c, the interval too (same seeded draws)
    p2, lo2, hi2 = stats.iqm_ratio_interval([3 * v for v in x], y, reps=300)
    assert (p2, lo2, hi2) == pytest.approx((3 * p, 3 * lo, 3 * hi))
    assert stats.iqm_ratio_interval(x, [0.0] * 3, reps=50) == (None, None, None)
    with pytest.raises(ValueError):
        stats.iqm_ratio_interval([], y)


def test_first_reaching_censoring_and_step_resampling():
    evals = [{"frames": 100, "episodes": 2, "success_rate": 0.2},
             {"frames": 200, "episodes": 5, "success_rate": 0.9},
             {"frames": 300, "episodes": 9, "success_rate": 1.0}]
    assert stats.first_reaching(evals, "success_rate", 0.9) == 200
    assert stats.first_reaching(evals, "success_rate", 0.9, "episodes") == 5
    assert stats.first_reaching(evals, "success_rate", 0.95) == 300
    assert stats.first_reaching(evals, "success_rate", 1.01) is None
    assert stats.censored([10, None, 30], 99) == [10.0, 99.0, 30.0]
    # one budget per run (runs of different lengths)
    assert stats.censored([None, 5, None], [40, 50, 60]) == [40.0, 5.0, 60.0]
    with pytest.raises(ValueError, match="3 values but 2 bounds"):
        stats.censored([None, 5, None], [40, 50])
    out = stats.step_resample([[1, 3], [2, 4]], [[10, 30], [20, 40]], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(out, [[np.nan, 10, 10, 30, 30], [np.nan, np.nan, 20, 20, 40]])
    np.testing.assert_allclose(stats.common_grid([[1, 5], [2, 4]], points=3), [2, 3, 4])


def test_curve_interval_and_performance_profile():
    c = np.array([[0.0, 1.0, 2.0]] * 4)
    p, lo, hi = stats.curve_interval(c, reps=100)
    np.testing.assert_allclose(p, [0, 1, 2])
    np.testing.assert_allclose(lo, p)
    np.testing.assert_allclose(hi, p)
    c2 = np.array([[0.0, 0.0], [1.0, 4.0], [2.0, 8.0], [3.0, 12.0]])
    p, lo, hi = stats.curve_interval(c2, reps=300)
    np.testing.assert_allclose(p, [1.5, 6.0])  # IQM of 4 = mean of the middle two
    assert np.all(lo <= p) and np.all(p <= hi)
    prof, ci = stats.performance_profile({"a": [0.0, 0.5, 1.0, 1.0]}, [-1.0, 0.25, 0.75, 1.0],
                                         reps=100)
    np.testing.assert_allclose(prof["a"], [1.0, 0.75, 0.5, 0.0])  # fraction with score > τ
    assert ci["a"].shape == (2, 4)


def test_config_differences_flags_changed_values_not_added_settings():
    from ndclf.study.results import config_differences
    recorded = {"rl": {"gamma": 0.9, "sac": {"alpha": None}}, "system": "dubins"}
    assert config_differences(recorded, {"rl": {"gamma": 0.99, "sac": {"alpha": None}},
                                         "system": "dubins"}) == ["rl.gamma"]
    assert config_differences(recorded, {"rl": {"gamma": 0.9, "sac": {"alpha": 0.05}},
                                         "system": "dubins"}) == ["rl.sac.alpha"]
    # a setting added after the run was recorded (default = old behaviour) does not count
    assert config_differences(recorded, {"rl": {"gamma": 0.9, "combine": "sum",
                                                "sac": {"alpha": None}}, "system": "dubins"}) == []


def test_comparable_ignores_solve_sections_a_run_does_not_read():
    from ndclf.study.results import comparable, config_differences
    rec = {"rl": {"shaping": "dclf", "gamma": 0.9}, "full_grid": {"solver": {"target_offset": 1.27}},
           "solver": {"gamma": 0.2}}
    new_offset = {"rl": {"shaping": "dclf", "gamma": 0.9},
                  "full_grid": {"solver": {"target_offset": 1.23}}, "solver": {"gamma": 0.2}}
    # the neural DCLF run does not read the full grid: still reusable
    assert config_differences(comparable(rec), comparable(new_offset)) == []
    # the full-grid CLVF run does
    clvf = {k: (dict(v, shaping="clvf") if k == "rl" else v) for k, v in rec.items()}
    clvf_new = {k: (dict(v, shaping="clvf") if k == "rl" else v) for k, v in new_offset.items()}
    assert config_differences(comparable(clvf), comparable(clvf_new)) == [
        "full_grid.solver.target_offset"]
    # a grid DCLF run reads the solver section
    grid = {"rl": {"shaping": "dclf_grid"}, "solver": {"gamma": 0.2}}
    assert config_differences(comparable(grid), comparable(
        {"rl": {"shaping": "dclf_grid"}, "solver": {"gamma": 0.1}})) == ["solver.gamma"]


def test_first_reaching_counts_a_float32_stored_rate_at_the_threshold():
    import torch
    stored = float(torch.tensor(18 / 20, dtype=torch.float32))  # 0.8999999762 in old records
    evals = [{"frames": 100, "success_rate": 0.85}, {"frames": 200, "success_rate": stored}]
    assert stats.first_reaching(evals, "success_rate", 0.9) == 200
    # a rate one episode short of the criterion still does not meet it
    assert stats.first_reaching([{"frames": 100, "success_rate": 17 / 20 + 0.04}],
                                "success_rate", 0.9) is None
