"""TensorBoard logs of a grid solve: its residual per step and the solved value on a slice.

:class:`SolveLog` writes, into one folder per grid (``ndclf solve`` uses
``<output_dir>/solve_logs/<grid name>/``):

* ``solve/residual`` (scalar, x axis: march step): max |ΔV|/dt over the moving nodes at every
  residual check of the march (every ``solver.check_interval`` steps; the solve has converged
  when it falls below ``solver.tol``), through :func:`~ndclf.grid_solver.clvf.solve_clvf`'s
  ``on_residual``;
* ``solve/value_slice`` (image, :data:`ndclf.figures.IMAGE_SIZE` pixels): at the end, V on the
  slice of the grid's first two axes through the goal (the other states at the goal), with
  level lines and the diverged nodes (outside the region stabilizable at rate γ) in grey; a
  one-axis grid is drawn as a curve.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Optional, Union

import numpy as np
import torch

RESIDUAL_TAG = "solve/residual"
VALUE_TAG = "solve/value_slice"
#: at most this many points per axis of the value slice
MAX_RESOLUTION = 201


def value_slice(vg, goal: Optional[torch.Tensor] = None):
    """``(xs, ys, V)`` of ``vg`` (a ValueGrid) on its first two axes through ``goal`` (default
    the origin), V ``(len(ys), len(xs))`` numpy, NaN at diverged points; one axis: ``(xs, V)``."""
    goal = torch.zeros(vg.ndim, dtype=torch.float64) if goal is None else goal.double()
    axes = [torch.linspace(vg.grid.lo[k], vg.grid.hi[k], min(vg.grid.shape[k], MAX_RESOLUTION),
                           dtype=torch.float64) for k in range(min(vg.ndim, 2))]
    if vg.ndim == 1:
        states = axes[0].reshape(-1, 1)
    else:
        gy, gx = torch.meshgrid(axes[1], axes[0], indexing="ij")
        states = goal.reshape(1, -1).repeat(gx.numel(), 1)
        states[:, 0], states[:, 1] = gx.reshape(-1), gy.reshape(-1)
    with torch.no_grad():
        v = vg(states.to(vg.values.dtype)).double()
    if vg.divergence_threshold is not None:
        v = torch.where(v >= vg.divergence_threshold, torch.full_like(v, float("nan")), v)
    if vg.ndim == 1:
        return axes[0].numpy(), v.numpy()
    return axes[0].numpy(), axes[1].numpy(), v.reshape(gx.shape).numpy()


def value_figure(vg, names=None, goal=None, title: str = ""):
    """The Figure of :data:`VALUE_TAG` (module docstring)."""
    from ndclf.figures import IMAGE_SIZE, new_figure

    names = list(names or [f"x{k}" for k in range(vg.ndim)])
    fig = new_figure(IMAGE_SIZE)
    ax = fig.add_subplot(1, 1, 1)
    if vg.ndim == 1:
        xs, v = value_slice(vg, goal)
        ax.plot(xs, v)
        ax.set_xlabel(names[0])
        ax.set_ylabel("V")
    else:
        xs, ys, V = value_slice(vg, goal)
        ax.set_facecolor("#bdbdbd")  # diverged nodes (NaN) show the background
        im = ax.pcolormesh(xs, ys, np.ma.masked_invalid(V), cmap="viridis", shading="auto")
        if np.isfinite(V).sum() > 4 and np.nanmax(V) > np.nanmin(V):
            ax.contour(xs, ys, np.ma.masked_invalid(V), levels=10, colors="white",
                       linewidths=0.5, alpha=0.8)
        fig.colorbar(im, ax=ax, label="V")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


class SolveLog:
    """The TensorBoard log of one grid solve (module docstring); the writer opens on first use.

    Use ``solve_clvf(..., on_residual=log.residual)``, then ``log.finish(result, system)``.
    """

    def __init__(self, log_dir: Union[str, os.PathLike]):
        self.log_dir = Path(log_dir)
        self._writer = None

    @property
    def writer(self):
        """The ``SummaryWriter`` of :attr:`log_dir`."""
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter
            self._writer = SummaryWriter(str(self.log_dir))
        return self._writer

    def residual(self, step: int, residual: float, marched_time: float) -> None:
        """``solve/residual`` at march step ``step`` (the ``on_residual`` of a solve)."""
        self.writer.add_scalar(RESIDUAL_TAG, residual, step)

    def finish(self, vg, system=None) -> None:
        """Write ``solve/value_slice`` of the solved grid ``vg`` and close the log (a drawing
        error is a warning, never a failed solve)."""
        try:
            from ndclf.figures import figure_array

            name = getattr(system, "name", "") or vg.system_name
            status = "converged" if vg.converged else "NOT converged"
            fig = value_figure(vg, getattr(system, "state_names", None),
                               getattr(system, "goal", None),
                               title=f"{name}: {status}, residual {vg.residual:.2e}, "
                                     f"{vg.iterations} steps")
            self.writer.add_image(VALUE_TAG, figure_array(fig), vg.iterations,
                                  dataformats="HWC")
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"TensorBoard value slice not written: {type(exc).__name__}: {exc}",
                          RuntimeWarning)
        finally:
            self.close()

    def close(self) -> None:
        """Flush and close the writer (if it was opened)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
