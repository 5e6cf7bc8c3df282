"""PNG plots of a study (matplotlib, Agg backend): learning curves and performance profiles.

* ``curves_<axis>.png`` for axis ``frames`` (env steps), ``episodes`` (training episodes) and
  ``sim_seconds`` (seconds of simulated data), the paper's three axes: per variant, the IQM over
  seeds of the criterion metric at each evaluation, with its stratified bootstrap 95% band, and
  the criterion threshold as a dashed line. Curves on episodes are step functions of each run
  resampled onto a grid covered by every run (episode counts differ between seeds).
* ``comparisons_<axis>.png``: one panel per comparison of the summary (each shaped variant and
  its same-discount baseline, and the study's declared pairs), the two variants' curves as above.
* ``profile.png``: performance profiles of the final criterion metric (fraction of runs whose
  final score exceeds τ, with bootstrap bands).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from ndclf.files import atomic_write
from ndclf.study import stats

AXES = {"frames": "env steps", "episodes": "training episodes",
        "sim_seconds": "seconds of simulated data"}


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def curve_bands(curves: list[list[dict]], metric: str, axis: str, reps: int = 2000):
    """``(x, iqm, lower, upper)`` of a variant's runs (``curves``: one list of evaluation
    records per run) on ``axis``; runs are resampled as step functions where x differs."""
    xs = [[e[axis] for e in c] for c in curves]
    ys = [[e[metric] for e in c] for c in curves]
    if all(len(x) == len(xs[0]) and np.allclose(x, xs[0]) for x in xs):
        grid, mat = np.asarray(xs[0], dtype=float), np.asarray(ys, dtype=float)
    else:
        grid = stats.common_grid(xs)
        mat = stats.step_resample(xs, ys, grid)
    point, lo, hi = stats.curve_interval(mat, reps)
    return grid, point, lo, hi


def variant_bands(runs_by_variant: dict[str, list[list[dict]]], metric: str, axis: str,
                  reps: int = 2000) -> dict[str, tuple]:
    """:func:`curve_bands` of every variant: ``{name: (x, iqm, lower, upper)}``."""
    return {name: curve_bands(curves, metric, axis, reps)
            for name, curves in runs_by_variant.items()}


def _seeds(n: int) -> str:
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _save(plt, fig, path) -> Path:
    """Lay out, write atomically (a temporary PNG renamed into place) and close a figure."""
    fig.tight_layout()
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    finally:
        plt.close(fig)


def plot_curves(runs_by_variant: dict[str, list[list[dict]]], metric: str, threshold: float,
                axis: str, path: Path, title: str = "", reps: int = 2000,
                bands: Optional[dict] = None) -> Path:
    """Write the learning-curve figure for one axis (see the module docstring); returns path.
    ``bands``: :func:`variant_bands` of these runs when already computed."""
    plt = _pyplot()
    bands = bands or variant_bands(runs_by_variant, metric, axis, reps)
    fig, ax = plt.subplots(figsize=(7.2, 4.8))
    styles = ("-", "--", ":", "-.")  # past the 10 default colours, lines differ in style
    for i, (name, curves) in enumerate(runs_by_variant.items()):
        x, p, lo, hi = bands[name]
        (line,) = ax.plot(x, p, linestyle=styles[(i // 10) % len(styles)],
                          label=f"{name} ({_seeds(len(curves))})")
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.axhline(threshold, color="k", linestyle="--", linewidth=0.8, label="criterion")
    ax.set_xlabel(AXES[axis])
    ax.set_ylabel(f"{metric} (IQM, 95% bootstrap CI)")
    ax.set_title(title)
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    return _save(plt, fig, path)


def plot_comparisons(runs_by_variant: dict[str, list[list[dict]]], pairs: list[dict],
                     metric: str, threshold: float, axis: str, path: Path, title: str = "",
                     reps: int = 2000, bands: Optional[dict] = None) -> Path:
    """Write one panel per comparison (``pairs``: dicts with ``variant``, ``against`` and
    ``label``, as ``ndclf.study.results.add_comparisons`` returns them): the two variants'
    IQM curves with their 95% bands on ``axis`` and the criterion; returns path. ``bands``:
    :func:`variant_bands` of these runs when already computed."""
    if not pairs:
        raise ValueError("plot_comparisons needs at least one comparison")
    plt = _pyplot()
    bands = dict(bands or {})
    ncols = min(3, len(pairs))
    nrows = -(-len(pairs) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols, 3.3 * nrows), squeeze=False,
                             sharey=True)
    for k, c in enumerate(pairs):
        ax = axes[k // ncols][k % ncols]
        for name, colour in ((c["variant"], "C3"), (c["against"], "C0")):
            if name not in bands:
                bands[name] = curve_bands(runs_by_variant[name], metric, axis, reps)
            x, p, lo, hi = bands[name]
            ax.plot(x, p, color=colour, label=f"{name} ({_seeds(len(runs_by_variant[name]))})")
            ax.fill_between(x, lo, hi, color=colour, alpha=0.2, linewidth=0)
        ax.axhline(threshold, color="k", linestyle="--", linewidth=0.8)
        ax.set_title(c.get("label") or "", fontsize="small")
        ax.legend(fontsize="x-small", loc="best")
        ax.grid(alpha=0.3)
        ax.set_xlabel(AXES[axis], fontsize="small")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))  # no 5-digit labels
        if k % ncols == 0:
            ax.set_ylabel(f"{metric} (IQM, 95% CI)", fontsize="small")
    for k in range(len(pairs), nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    fig.suptitle(title)
    return _save(plt, fig, path)


def plot_profile(final_by_variant: dict[str, list[float]], metric: str, path: Path,
                 title: str = "", reps: int = 2000) -> Path:
    """Write the performance-profile figure of the final criterion metric; returns path."""
    plt = _pyplot()
    vals = np.concatenate([np.asarray(v, dtype=float) for v in final_by_variant.values()])
    lo, hi = float(np.min(vals)), float(np.max(vals))
    pad = 0.05 * (hi - lo) if hi > lo else 0.5
    taus = np.linspace(lo - pad, hi + pad, 41)
    profiles, cis = stats.performance_profile(final_by_variant, taus, reps)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name in final_by_variant:
        (line,) = ax.plot(taus, profiles[name], label=name)
        ax.fill_between(taus, cis[name][0], cis[name][1], color=line.get_color(), alpha=0.2,
                        linewidth=0)
    ax.set_xlabel(f"final {metric} τ")
    ax.set_ylabel(f"fraction of runs with final {metric} > τ")
    ax.set_title(title)
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return _save(plt, fig, path)
