"""Statistics of a study, after Agarwal et al. (NeurIPS 2021), on the ``rliable`` package.

Score arrays follow rliable's convention: ``(runs,)`` or ``(runs, T)`` here, one task per study
row (rliable's task axis is added internally). Every interval is a stratified bootstrap 95%
percentile interval over runs (seeds), drawn with NumPy's global generator seeded with ``seed``
for the call and restored afterwards (rliable 1.2 draws its indices from ``np.random`` and
ignores its ``random_state``), so the same scores give the same interval. What rliable lacks is
written here: steps-to-criterion, step-function resampling of curves onto a common axis, and
censoring at the budget.
"""

from __future__ import annotations

import numbers
from contextlib import contextmanager
from typing import Optional, Sequence, Union

import numpy as np
import scipy.stats

CI_SIZE = 0.95


def _rly():
    from rliable import library, metrics
    return library, metrics


@contextmanager
def _seeded(seed: int):
    """NumPy's global generator seeded with ``seed`` inside the block, restored after it."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def iqm(scores: Sequence[float]) -> float:
    """Interquartile mean (25% trimmed mean, rliable's ``aggregate_iqm``) of a 1D sample."""
    _, metrics = _rly()
    x = np.asarray(scores, dtype=float).reshape(-1, 1)
    if x.size == 0:
        raise ValueError("iqm of an empty sample")
    return float(metrics.aggregate_iqm(x))


def iqm_interval(scores: Sequence[float], reps: int = 2000, seed: int = 0
                 ) -> tuple[float, float, float]:
    """``(IQM, lower, upper)``: the IQM of ``scores`` over runs and its stratified bootstrap 95%
    confidence interval (``reps`` replications)."""
    library, metrics = _rly()
    x = np.asarray(scores, dtype=float).reshape(-1, 1)
    if x.size == 0:
        raise ValueError("iqm_interval of an empty sample")
    with _seeded(seed):
        point, ci = library.get_interval_estimates(
            {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps,
            confidence_interval_size=CI_SIZE)
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def probability_of_improvement(x: Sequence[float], y: Sequence[float], reps: int = 2000,
                               seed: int = 0, higher_is_better: bool = True
                               ) -> tuple[float, float, float]:
    """``(P, lower, upper)``: P(X > Y) for a run of X and a run of Y drawn at random (ties count
    one half; rliable's Mann-Whitney form), with a 95% bootstrap interval (runs of X and of Y
    resampled independently). ``higher_is_better=False`` compares −x with −y (steps, lower wins).
    """
    library, metrics = _rly()
    sign = 1.0 if higher_is_better else -1.0
    a = sign * np.asarray(x, dtype=float).reshape(-1, 1)
    b = sign * np.asarray(y, dtype=float).reshape(-1, 1)
    if a.size == 0 or b.size == 0:
        raise ValueError("probability_of_improvement needs runs on both sides")
    with _seeded(seed):
        point, ci = library.get_interval_estimates(
            {"p": [a, b]}, lambda s, t: np.array([metrics.probability_of_improvement(s, t)]),
            reps=reps, confidence_interval_size=CI_SIZE)
    return float(point["p"][0]), float(ci["p"][0, 0]), float(ci["p"][1, 0])


def iqm_ratio_interval(x: Sequence[float], y: Sequence[float], reps: int = 2000, seed: int = 0
                       ) -> tuple[Optional[float], Optional[float], Optional[float]]:
    """``(IQM(x) / IQM(y), lower, upper)``: the ratio of the two samples' IQMs with a 95% bootstrap
    interval (runs of X and of Y resampled independently); None where IQM(y) is 0."""
    library, metrics = _rly()
    a = np.asarray(x, dtype=float).reshape(-1, 1)
    b = np.asarray(y, dtype=float).reshape(-1, 1)
    if a.size == 0 or b.size == 0:
        raise ValueError("iqm_ratio_interval needs runs on both sides")
    if float(metrics.aggregate_iqm(b)) == 0.0:
        return None, None, None

    def ratio(s, t):
        d = metrics.aggregate_iqm(t)
        return np.array([metrics.aggregate_iqm(s) / d if d else np.nan])

    with _seeded(seed):
        point, ci = library.get_interval_estimates({"r": [a, b]}, ratio, reps=reps,
                                                   confidence_interval_size=CI_SIZE)
    return float(point["r"][0]), float(ci["r"][0, 0]), float(ci["r"][1, 0])


def curve_interval(curves: np.ndarray, reps: int = 2000, seed: int = 0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM over runs at every point of ``curves`` ``(runs, T)`` and its 95% bootstrap band:
    ``(point (T,), lower (T,), upper (T,))``."""
    library, metrics = _rly()
    c = np.asarray(curves, dtype=float)
    if c.ndim != 2 or c.shape[0] == 0:
        raise ValueError(f"curves must be (runs, T) with runs >= 1, got shape {c.shape}")
    s = c[:, None, :]  # (runs, tasks=1, T)

    def func(a):
        # rliable's aggregate_iqm (a 25% trimmed mean over runs × tasks) at every point at once:
        # one vectorised trim_mean per bootstrap replication instead of one call per point
        return scipy.stats.trim_mean(a.reshape(-1, a.shape[-1]), proportiontocut=0.25, axis=0)

    with _seeded(seed):
        point, ci = library.get_interval_estimates(
            {"c": s}, func, reps=reps, confidence_interval_size=CI_SIZE)
    return point["c"], ci["c"][0], ci["c"][1]


def performance_profile(scores: dict[str, Sequence[float]], taus: Sequence[float],
                        reps: int = 2000, seed: int = 0) -> tuple[dict, dict]:
    """Score distributions (fraction of runs with score > τ, for each τ in ``taus``) per key and
    their 95% bootstrap bands: ``({key: (len(taus),)}, {key: (2, len(taus))})`` (rliable's
    ``create_performance_profile``)."""
    library, _ = _rly()
    d = {k: np.asarray(v, dtype=float).reshape(-1, 1) for k, v in scores.items()}
    with _seeded(seed):
        return library.create_performance_profile(d, np.asarray(taus, dtype=float), reps=reps)


def first_reaching(evals: Sequence[dict], metric: str, threshold: float,
                   axis: str = "frames") -> Optional[float]:
    """The ``axis`` value (frames, sim_seconds or episodes) of the first evaluation whose
    ``metric >= threshold``; None if none does.

    Compared with a relative tolerance of 1e-6: records written before evaluation computed rates
    as exact fractions hold float32 means (18/20 stored as 0.8999999762), which must count as 0.9.
    """
    for e in evals:
        v = e.get(metric)
        if v is not None and v >= threshold - 1e-6 * max(1.0, abs(threshold)):
            return e[axis]
    return None


def censored(values: Sequence[Optional[float]],
             bound: Union[float, Sequence[float]]) -> list[float]:
    """``values`` with None (never met within the budget) replaced by ``bound`` (the budget; or
    one budget per value, for runs of different lengths): the IQM of these is then a lower bound
    wherever a censored value enters the middle half."""
    bounds = [bound] * len(values) if isinstance(bound, numbers.Real) else list(bound)
    if len(bounds) != len(values):
        raise ValueError(f"censored: {len(values)} values but {len(bounds)} bounds")
    return [float(b) if v is None else float(v) for v, b in zip(values, bounds)]


def step_resample(xs: Sequence[Sequence[float]], ys: Sequence[Sequence[float]],
                  grid: Sequence[float]) -> np.ndarray:
    """Each run's curve ``(x, y)`` as a step function (the value of the last evaluation at or
    before g) on the common ``grid``: ``(runs, len(grid))``; NaN before a run's first point."""
    g = np.asarray(grid, dtype=float)
    out = np.full((len(xs), g.size), np.nan)
    for i, (x, y) in enumerate(zip(xs, ys)):
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        idx = np.searchsorted(x, g, side="right") - 1
        ok = idx >= 0
        out[i, ok] = y[idx[ok]]
    return out


def common_grid(xs: Sequence[Sequence[float]], points: int = 50) -> np.ndarray:
    """A grid on which every run has data: from the largest first x to the smallest last x."""
    lo = max(float(x[0]) for x in xs)
    hi = min(float(x[-1]) for x in xs)
    if hi <= lo:
        return np.array([lo])
    return np.linspace(lo, hi, points)
