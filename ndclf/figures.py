"""Matplotlib figures as images, off-screen (the Agg canvas; pyplot is never imported).

Every picture ndclf writes to TensorBoard (evaluation trajectories over W, fits against their
grids, solved value slices) is a :class:`matplotlib.figure.Figure` built by :func:`new_figure`
and turned into an ``(H, W, 3)`` uint8 array by :func:`figure_array`, so its size in pixels is
exactly the one asked for, whatever the machine's display or matplotlib backend. matplotlib is
imported on first use only (it comes with the ``dev`` extra).
"""

from __future__ import annotations

import os
from typing import Union

#: dots per inch of every figure (sizes are given in pixels)
DPI = 80
#: (width, height) in pixels of a single-panel picture (the evaluation trajectories)
IMAGE_SIZE = (640, 480)
#: (width, height) in pixels of a four-panel picture (a fit against its grid)
PANELS_SIZE = (960, 720)


def new_figure(size: tuple[int, int] = IMAGE_SIZE):
    """An empty Figure of ``size = (width, height)`` pixels at :data:`DPI`, with an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, height = size
    fig = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def figure_array(fig):
    """The figure drawn on its Agg canvas: a numpy ``(height, width, 3)`` uint8 array (RGB)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def save_png(fig, path: Union[str, os.PathLike]) -> None:
    """Write the figure as a PNG at its own size (the same pixels as :func:`figure_array`)."""
    fig.savefig(os.fspath(path), dpi=DPI, format="png")
