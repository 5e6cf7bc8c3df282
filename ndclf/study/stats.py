"""Statistics of a study, after Agarwal et al. (NeurIPS 2021): rliable's estimators, bootstrapped
in vectorised NumPy.

Score arrays follow rliable's convention: ``(runs,)`` or ``(runs, T)`` here, one task per study
row. Point estimates are rliable's (``aggregate_iqm``, the Mann-Whitney probability of
improvement). Every interval is a stratified bootstrap 95% percentile interval over runs (seeds)
as rliable's ``get_interval_estimates`` makes it (runs resampled with replacement; two samples
resampled independently; ``np.percentile``'s linear interpolation), but all ``reps``
replications are drawn and evaluated at once (rliable evaluates one replication per Python
call), from a ``numpy.random.Generator`` (PCG64) seeded with ``seed`` for the call: the same
scores give the same interval, and no global random state is touched.

Monte Carlo error: an interval end is a percentile of ``reps`` bootstrap replications, itself
random. :func:`interval` also returns its Monte Carlo standard error, from the order statistics
around the end's rank (:func:`_mc_error`); each interval's ``mc_error`` is in ``summary.json``
and the largest is stated below each table. At the study's default :data:`DEFAULT_REPS`
replications it is at most 0.9% of an IQM's interval end and 0.01 of a steps ratio's on the
committed rows; a probability of a few seeds a side is discrete (5 × 5 runs: steps of 0.02), and
where an end sits on a step its error is up to half of one (0.05 on Lunar Lander's 3-seed SAC
pair; at most 0.0025 on the headline pairs). What rliable lacks is written here too:
steps-to-criterion, step-function resampling of curves onto a common axis, and censoring at the
budget.
"""

from __future__ import annotations

import numbers
from typing import Callable, Optional, Sequence, Union

import numpy as np
import scipy.stats

CI_SIZE = 0.95
#: bootstrap replications of the study's intervals by default (``study.bootstrap_reps``)
DEFAULT_REPS = 100_000
#: at most this many replications for the curve bands and profiles of the plots (not printed)
PLOT_REPS = 20_000
#: replications evaluated at once (bounds the memory of a curve's bootstrap)
_CHUNK_CELLS = 4_000_000


def _rly():
    from rliable import library, metrics
    return library, metrics


def _trimmed(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """rliable's ``aggregate_iqm`` (scipy's 25% ``trim_mean``) along ``axis``."""
    return scipy.stats.trim_mean(a, proportiontocut=0.25, axis=axis)


def iqm(scores: Sequence[float]) -> float:
    """Interquartile mean (25% trimmed mean, rliable's ``aggregate_iqm``) of a 1D sample."""
    _, metrics = _rly()
    x = np.asarray(scores, dtype=float).reshape(-1, 1)
    if x.size == 0:
        raise ValueError("iqm of an empty sample")
    return float(metrics.aggregate_iqm(x))


def _replicates(samples: Sequence[np.ndarray], statistic: Callable, reps: int,
                seed: int) -> np.ndarray:
    """``statistic(*resampled)`` for ``reps`` bootstrap replications: each sample ``(runs, …)``
    resampled over runs with replacement, independently of the others; ``statistic`` gets
    arrays ``(r, runs, …)`` and returns ``(r, …)``. Drawn in chunks of replications."""
    rng = np.random.Generator(np.random.PCG64(seed))
    cells = max(1, sum(int(np.prod(s.shape)) for s in samples))
    chunk = max(1, min(reps, _CHUNK_CELLS // cells))
    out = []
    done = 0
    while done < reps:
        r = min(chunk, reps - done)
        drawn = [s[rng.integers(0, s.shape[0], size=(r, s.shape[0]))] for s in samples]
        out.append(np.asarray(statistic(*drawn), dtype=float))
        done += r
    return np.concatenate(out, axis=0)


def _ends(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 95% percentile interval's ends of replications ``(reps, …)`` (NaN replications,
    e.g. a ratio over a zero, left out)."""
    q = [100 * (1 - CI_SIZE) / 2, 100 * (1 + CI_SIZE) / 2]
    with np.errstate(all="ignore"):
        lo, hi = np.nanpercentile(values, q, axis=0)
    return lo, hi


def _mc_error(values: np.ndarray) -> tuple[float, float]:
    """Monte Carlo standard error of each end of the interval of replications ``(reps,)``: half the spread of
    the replications between the ranks one binomial standard deviation either side of the
    end's rank, ``(q(p + s) − q(p − s)) / 2`` with ``s = sqrt(p (1 − p) / reps)``. Distribution
    free, and right for the discrete bootstrap distributions of a few seeds: where both ranks
    fall on one value (a probability of 5 × 5 runs takes only 51 values) the end does not move
    from one set of replications to the next, and the error is 0."""
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[~np.isnan(v)]
    if v.size < 2:
        return float("nan"), float("nan")
    out = []
    for p in ((1 - CI_SIZE) / 2, (1 + CI_SIZE) / 2):
        s = np.sqrt(p * (1 - p) / v.size)
        hi, lo = np.quantile(v, [min(p + s, 1.0), max(p - s, 0.0)])
        out.append(abs(float(hi) - float(lo)) / 2)
    return out[0], out[1]


def interval(samples: Sequence[Sequence[float]], statistic: Callable, reps: int = DEFAULT_REPS,
             seed: int = 0) -> dict:
    """A bootstrap 95% percentile interval of ``statistic`` (module docstring).

    Args:
        samples: one or more samples, each ``(runs,)`` (resampled independently).
        statistic: ``(*arrays (r, runs)) -> (r,)``, vectorised over replications.
        reps: bootstrap replications; seed: the generator's seed.
    Returns:
        ``{"point", "ci": [lower, upper], "mc_error": [of lower, of upper], "reps"}``: the
        statistic of the samples themselves, the interval, and each end's Monte Carlo standard
        error (same units as the statistic).
    """
    arrays = [np.asarray(s, dtype=float).reshape(-1) for s in samples]
    if any(a.size == 0 for a in arrays):
        raise ValueError("bootstrap of an empty sample")
    point = float(np.asarray(statistic(*[a[None] for a in arrays])).reshape(-1)[0])
    values = _replicates(arrays, statistic, reps, seed)
    lo, hi = _ends(values)
    elo, ehi = _mc_error(values)
    return {"point": point, "ci": [float(lo), float(hi)], "mc_error": [float(elo), float(ehi)],
            "reps": int(reps)}


def iqm_estimate(scores: Sequence[float], reps: int = DEFAULT_REPS, seed: int = 0) -> dict:
    """:func:`interval` of the IQM of ``scores`` over runs (point: rliable's)."""
    if np.asarray(scores).size == 0:
        raise ValueError("iqm_interval of an empty sample")
    out = interval([scores], lambda a: _trimmed(a, axis=-1), reps, seed)
    out["point"] = iqm(scores)
    return out


def iqm_interval(scores: Sequence[float], reps: int = DEFAULT_REPS, seed: int = 0
                 ) -> tuple[float, float, float]:
    """``(IQM, lower, upper)``: the IQM of ``scores`` over runs and its stratified bootstrap 95%
    confidence interval (``reps`` replications; :func:`iqm_estimate` adds the Monte Carlo
    error)."""
    e = iqm_estimate(scores, reps, seed)
    return e["point"], e["ci"][0], e["ci"][1]


def _prob_improvement(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P(X > Y) (ties one half) of samples ``a (r, n)`` and ``b (r, m)``: ``(r,)``."""
    x, y = a[..., :, None], b[..., None, :]
    return ((x > y).mean(axis=(-2, -1)) + 0.5 * (x == y).mean(axis=(-2, -1)))


def improvement_estimate(x: Sequence[float], y: Sequence[float], reps: int = DEFAULT_REPS,
                         seed: int = 0, higher_is_better: bool = True) -> dict:
    """:func:`interval` of P(X > Y) (:func:`probability_of_improvement`)."""
    sign = 1.0 if higher_is_better else -1.0
    a = sign * np.asarray(x, dtype=float).reshape(-1)
    b = sign * np.asarray(y, dtype=float).reshape(-1)
    if a.size == 0 or b.size == 0:
        raise ValueError("probability_of_improvement needs runs on both sides")
    out = interval([a, b], _prob_improvement, reps, seed)
    _, metrics = _rly()  # the point as rliable computes it (0.285, not 0.28500000000000003)
    out["point"] = float(metrics.probability_of_improvement(a.reshape(-1, 1), b.reshape(-1, 1)))
    return out


def probability_of_improvement(x: Sequence[float], y: Sequence[float], reps: int = DEFAULT_REPS,
                               seed: int = 0, higher_is_better: bool = True
                               ) -> tuple[float, float, float]:
    """``(P, lower, upper)``: P(X > Y) for a run of X and a run of Y drawn at random (ties count
    one half; rliable's Mann-Whitney form), with a 95% bootstrap interval (runs of X and of Y
    resampled independently). ``higher_is_better=False`` compares −x with −y (steps, lower wins).
    """
    e = improvement_estimate(x, y, reps, seed, higher_is_better)
    return e["point"], e["ci"][0], e["ci"][1]


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = _trimmed(b, axis=-1)
    with np.errstate(all="ignore"):
        return np.where(d != 0, _trimmed(a, axis=-1) / np.where(d != 0, d, 1.0), np.nan)


def ratio_estimate(x: Sequence[float], y: Sequence[float], reps: int = DEFAULT_REPS,
                   seed: int = 0) -> Optional[dict]:
    """:func:`interval` of IQM(x) / IQM(y) (:func:`iqm_ratio_interval`); None where IQM(y) is
    0."""
    a = np.asarray(x, dtype=float).reshape(-1)
    b = np.asarray(y, dtype=float).reshape(-1)
    if a.size == 0 or b.size == 0:
        raise ValueError("iqm_ratio_interval needs runs on both sides")
    if iqm(b) == 0.0:
        return None
    out = interval([a, b], _ratio, reps, seed)
    out["point"] = iqm(a) / iqm(b)
    return out


def iqm_ratio_interval(x: Sequence[float], y: Sequence[float], reps: int = DEFAULT_REPS,
                       seed: int = 0
                       ) -> tuple[Optional[float], Optional[float], Optional[float]]:
    """``(IQM(x) / IQM(y), lower, upper)``: the ratio of the two samples' IQMs with a 95% bootstrap
    interval (runs of X and of Y resampled independently); None where IQM(y) is 0."""
    e = ratio_estimate(x, y, reps, seed)
    if e is None:
        return None, None, None
    return e["point"], e["ci"][0], e["ci"][1]


def curve_interval(curves: np.ndarray, reps: int = DEFAULT_REPS, seed: int = 0
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM over runs at every point of ``curves`` ``(runs, T)`` and its 95% bootstrap band:
    ``(point (T,), lower (T,), upper (T,))``."""
    c = np.asarray(curves, dtype=float)
    if c.ndim != 2 or c.shape[0] == 0:
        raise ValueError(f"curves must be (runs, T) with runs >= 1, got shape {c.shape}")
    values = _replicates([c], lambda a: _trimmed(a, axis=-2), reps, seed)  # (reps, T)
    lo, hi = _ends(values)
    return _trimmed(c, axis=0), lo, hi


def performance_profile(scores: dict[str, Sequence[float]], taus: Sequence[float],
                        reps: int = DEFAULT_REPS, seed: int = 0) -> tuple[dict, dict]:
    """Score distributions (fraction of runs with score > τ, for each τ in ``taus``) per key and
    their 95% bootstrap bands: ``({key: (len(taus),)}, {key: (2, len(taus))})`` (rliable's
    ``create_performance_profile``, runs resampled)."""
    t = np.asarray(taus, dtype=float)
    profiles, cis = {}, {}
    for k, v in scores.items():
        x = np.asarray(v, dtype=float).reshape(-1)
        profiles[k] = (x[:, None] > t[None, :]).mean(axis=0)
        values = _replicates([x], lambda a: (a[..., None] > t).mean(axis=-2), reps, seed)
        lo, hi = _ends(values)
        cis[k] = np.stack([lo, hi])
    return profiles, cis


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
