"""What a training run shows in TensorBoard besides its scalars.

* ``config`` (text): the run's resolved config (its ``config.yaml`` where the command wrote one),
  written when the run starts (:func:`attach`);
* ``eval/trajectories`` (image, :data:`ndclf.figures.IMAGE_SIZE` pixels): at every evaluation, the
  evaluation episodes on the system's natural 2D slice
  (:attr:`ndclf.systems.definition.SystemDefinition.plot_slice`: Dubins x₁–x₂, drone x–z, Lunar
  Lander x–y) over the level sets of W on that slice, each episode coloured by how it ended
  (success, failure, timeout), its start marked by a dot and the goal by a star
  (:func:`log_evaluation`; off with ``rl.tb_images: false``);
* ``hist/env_reward``, ``hist/shaping_term``, ``hist/W`` (histograms): the env's reward, the
  shaping term F and W(x') over the transitions collected since the last histogram, written
  with the scalars at most every :data:`HISTOGRAM_FRAMES` frames (:class:`BatchHistograms`;
  the shaping ones only on shaped runs).

Cost: the images are drawn only at evaluations, from the states the evaluation visited anyway
(:func:`ndclf.rl.evaluation.record_episodes`), with matplotlib's Agg canvas; W's level sets are
computed once per run. A drawing error is reported once as a warning and turns the images off
for the rest of the run; it never stops training.

The level sets: W at the slice's points with every other state at the goal, or minimized over
the slice's ``minimize`` axes (Dubins: min over the heading θ). An unshaped run draws them from
the fitted DCLF in ``<checkpoint_path>`` when there is one (so shaped and unshaped runs can be
compared on the same picture), labelled as not used by the run.
"""

from __future__ import annotations

import warnings
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
import torch

from ndclf.rl.run_config import RunConfig

Tensor = torch.Tensor

#: histograms are written with the scalars, at most once every this many frames
HISTOGRAM_FRAMES = 500
#: points per axis of the W level-set grid of the trajectory picture
LEVEL_RESOLUTION = 81
#: at most this many episodes are drawn per picture (the first ones, in evaluation order)
MAX_EPISODES = 50
#: colour of each way an episode can end
OUTCOME_COLOURS = {"success": "#2ca02c", "failure": "#d62728", "timeout": "#ff7f0e"}
TRAJECTORY_TAG = "eval/trajectories"
CONFIG_TAG = "config"
HISTOGRAM_TAGS = ("hist/env_reward", "hist/shaping_term", "hist/W")


# ---------------------------------------------------------------------------- the slice
@dataclass
class SliceView:
    """Where a picture looks: two state axes, their names, the plotted extent, the goal, and
    how W is reduced over the other states.

    Attributes:
        axes: the state indices drawn as x and y. names: their labels.
        extent: ``(x_lo, x_hi, y_lo, y_hi)`` in state units.
        goal: the goal state ``(n,)``; states off the slice are held there.
        minimize: ``{state index: values}`` W is minimized over (each a 1D array).
        min_names: the names of the minimized states.
    """

    axes: tuple[int, int]
    names: tuple[str, str]
    extent: tuple[float, float, float, float]
    goal: np.ndarray
    minimize: dict = field(default_factory=dict)
    min_names: tuple = ()

    @property
    def w_label(self) -> str:
        """``"W"``, or ``"min over <names> of W"``."""
        return "W" if not self.minimize else f"min over {', '.join(self.min_names)} of W"


def slice_view(system, state_slice=None, extent: Optional[Sequence[float]] = None
               ) -> SliceView:
    """The :class:`SliceView` of ``system`` (a ControlAffineSystem) on ``state_slice`` (a
    :class:`~ndclf.systems.definition.StateSlice`; None: the first two states). ``extent``
    defaults to the system's state box on the two axes (ValueError if it has none)."""
    from ndclf.systems.definition import StateSlice

    state_slice = (state_slice or StateSlice((0, 1))).check(system.state_dim)
    i, j = state_slice.axes
    names = list(getattr(system, "state_names", None) or [f"x{k}" for k in range(system.state_dim)])
    lo = None if system.state_lo is None else system.state_lo.double().numpy()
    hi = None if system.state_hi is None else system.state_hi.double().numpy()
    if extent is None:
        if lo is None or hi is None:
            raise ValueError(f"system {system.name!r} has no state box: pass the extent")
        extent = (lo[i], hi[i], lo[j], hi[j])
    minimize = {}
    periodic = list(getattr(system, "periodic", [False] * system.state_dim))
    for k in state_slice.minimize:
        if lo is None or hi is None:
            raise ValueError(f"system {system.name!r} has no state box to minimize W over "
                             f"state {k}")
        minimize[k] = np.linspace(lo[k], hi[k], state_slice.samples,
                                  endpoint=not periodic[k] or state_slice.samples == 1)
    return SliceView((i, j), (names[i], names[j]), tuple(float(e) for e in extent),
                     system.goal.double().numpy(), minimize,
                     tuple(names[k] for k in state_slice.minimize))


@torch.no_grad()
def slice_values(W: Callable[[Tensor], Tensor], view: SliceView,
                 resolution: int = LEVEL_RESOLUTION, chunk: int = 65_536):
    """W on a ``resolution × resolution`` grid of the slice: ``(xs, ys, Z)`` numpy arrays, ``Z``
    of shape ``(len(ys), len(xs))``, minimized over ``view.minimize``; states float32."""
    x0, x1, y0, y1 = view.extent
    xs, ys = np.linspace(x0, x1, resolution), np.linspace(y0, y1, resolution)
    gx, gy = np.meshgrid(xs, ys)
    base = np.repeat(view.goal[None, :], gx.size, axis=0)
    base[:, view.axes[0]], base[:, view.axes[1]] = gx.ravel(), gy.ravel()
    if view.minimize:
        keys = list(view.minimize)
        combos = np.stack(np.meshgrid(*[view.minimize[k] for k in keys], indexing="ij"),
                          -1).reshape(-1, len(keys))
        states = np.repeat(base[:, None, :], len(combos), axis=1)
        states[:, :, keys] = combos[None, :, :]
        states = states.reshape(-1, base.shape[1])
    else:
        combos, states = np.zeros((1, 0)), base
    x = torch.from_numpy(states).float()
    values = torch.cat([W(part).reshape(-1).double().cpu() for part in x.split(chunk)]).numpy()
    Z = values.reshape(gx.size, len(combos)).min(axis=1).reshape(gx.shape)
    return xs, ys, Z


# ---------------------------------------------------------------------------- the picture
def _outcomes(batch) -> list[str]:
    return ["success" if s else "failure" if f else "timeout"
            for s, f in zip(batch.success.tolist(), batch.failure.tolist())]


def trajectory_figure(batches: list, view: SliceView, levels=None, title: str = "",
                      w_label: Optional[str] = None, size=None):
    """The picture of :data:`TRAJECTORY_TAG`: the episodes of ``batches`` (a list of
    :class:`~ndclf.rl.evaluation.EpisodeBatch`) on ``view``, over ``levels = (xs, ys, Z)`` from
    :func:`slice_values` when given; the axes span ``view.extent`` and every drawn episode. Returns
    a matplotlib Figure of ``size`` pixels (default :data:`ndclf.figures.IMAGE_SIZE`)."""
    from matplotlib.lines import Line2D

    from ndclf.figures import IMAGE_SIZE, new_figure

    fig = new_figure(size or IMAGE_SIZE)
    ax = fig.add_subplot(1, 1, 1)
    i, j = view.axes
    if levels is not None:
        xs, ys, Z = levels
        finite = np.isfinite(Z)
        if finite.any():
            from matplotlib.ticker import MaxNLocator

            lo, hi = float(Z[finite].min()), float(Z[finite].max())
            steps = MaxNLocator(12).tick_values(lo, hi if hi > lo else lo + 1.0)
            Zf = np.where(finite, Z, steps[-1])
            filled = ax.contourf(xs, ys, Zf, levels=steps, cmap="Blues_r", alpha=0.9)
            ax.contour(xs, ys, Zf, levels=steps, colors="white", linewidths=0.4, alpha=0.7)
            fig.colorbar(filled, ax=ax, shrink=0.85, label=w_label or view.w_label)
    counts = {k: 0 for k in OUTCOME_COLOURS}
    drawn = 0
    x0, x1, y0, y1 = view.extent
    for batch in batches:
        for states, outcome in zip(batch.episodes(), _outcomes(batch)):
            counts[outcome] += 1
            if drawn >= MAX_EPISODES:
                continue
            drawn += 1
            s = states.numpy()
            x0, x1 = min(x0, float(s[:, i].min())), max(x1, float(s[:, i].max()))
            y0, y1 = min(y0, float(s[:, j].min())), max(y1, float(s[:, j].max()))
            colour = OUTCOME_COLOURS[outcome]
            ax.plot(s[:, i], s[:, j], color=colour, linewidth=1.3, alpha=0.9)
            ax.plot(s[0, i], s[0, j], "o", color=colour, markeredgecolor="black",
                    markersize=5, markeredgewidth=0.6)
            ax.plot(s[-1, i], s[-1, j], "x", color=colour, markersize=5)
    ax.plot(view.goal[i], view.goal[j], "*", color="gold", markeredgecolor="black",
            markersize=15, zorder=5)
    if (x0, x1, y0, y1) != view.extent:  # an episode left the view: show it, and a margin
        dx, dy = 0.02 * (x1 - x0), 0.02 * (y1 - y0)
        x0, x1, y0, y1 = x0 - dx, x1 + dx, y0 - dy, y1 + dy
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ratio = (x1 - x0) / max(y1 - y0, 1e-12)
    if 1 / 3 <= ratio <= 3:
        ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(view.names[0])
    ax.set_ylabel(view.names[1])
    handles = [Line2D([], [], color=c, label=f"{k} ({counts[k]})")
               for k, c in OUTCOME_COLOURS.items()]
    handles += [Line2D([], [], marker="o", linestyle="", color="grey", markeredgecolor="black",
                       label="start"),
                Line2D([], [], marker="x", linestyle="", color="grey", label="end"),
                Line2D([], [], marker="*", linestyle="", color="gold", markeredgecolor="black",
                       markersize=12, label="goal")]
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.8)
    if title:
        ax.set_title(title, fontsize=10)
    # a fixed layout: tight_layout would draw the figure once more (~2x the cost of a picture)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.09, top=0.9)
    return fig


# ---------------------------------------------------------------------------- histograms
class BatchHistograms:
    """The collected transitions' env reward, shaping term and W(x') since the last write
    (tags :data:`HISTOGRAM_TAGS`), written with the scalars at most every ``every`` frames.

    :meth:`add` keeps a copy of the three per-step tensors of each batch (a few floats per
    frame); :meth:`write` concatenates them into one histogram per tag and forgets them.
    """

    def __init__(self, every: int = HISTOGRAM_FRAMES):
        self.every = int(every)
        self.parts: dict[str, list[Tensor]] = {}
        self.last_frames: Optional[int] = None

    def add(self, batch) -> None:
        """Keep the per-step values of a collector batch."""
        nxt = batch.get("next")
        keys = nxt.keys()
        sources = {"hist/env_reward": "env_reward" if "env_reward" in keys else "reward",
                   "hist/shaping_term": "shaping", "hist/W": "W"}
        for tag, key in sources.items():
            if key in keys:
                self.parts.setdefault(tag, []).append(nxt.get(key).detach().reshape(-1).cpu()
                                                      .clone())

    def write(self, writer, frames: int) -> bool:
        """Write the histograms at step ``frames`` if ``every`` frames passed since the last
        write (the first write comes at the first call); True if written."""
        if not self.parts:
            return False
        if self.last_frames is not None and frames - self.last_frames < self.every:
            return False
        for tag, parts in self.parts.items():
            values = torch.cat(parts).double()
            values = values[torch.isfinite(values)]
            if values.numel():
                writer.add_histogram(tag, values.numpy(), frames)
        self.parts, self.last_frames = {}, frames
        return True


# ---------------------------------------------------------------------------- a run's board
def _config_text(cfg: RunConfig, run_dir: Path) -> str:
    """The resolved config as YAML: the run folder's ``config.yaml`` if the command wrote one,
    else the config's fields."""
    path = run_dir / "config.yaml"
    if path.is_file():
        return path.read_text()
    import dataclasses

    import yaml

    def plain(obj):
        if dataclasses.is_dataclass(obj):
            return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        if isinstance(obj, dict):
            return {str(k): plain(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [plain(v) for v in obj]
        if obj is None or isinstance(obj, (bool, int, float, str)):
            return obj
        return str(obj)

    data = plain(cfg) if dataclasses.is_dataclass(cfg) else plain(dict(vars(cfg)))
    return yaml.safe_dump(data, sort_keys=False)


def _fitted_dclf(cfg: RunConfig, state_dim: int):
    """The fitted DCLF of ``<checkpoint_path>`` (for an unshaped run's picture), or None."""
    path = getattr(cfg, "checkpoint_path", None)
    if path is None or not (Path(path) / "dclf.json").is_file():
        return None
    try:
        from ndclf.neural import load_dclf
        W = load_dclf(path)
        W(torch.zeros(1, state_dim))
        return W
    except Exception:  # noqa: BLE001 - a picture's background is optional
        return None


class RunBoard:
    """A run's TensorBoard extras (module docstring): the config text at the start and the
    trajectory picture at each evaluation.

    Args:
        writer: the run's ``SummaryWriter``. cfg: its config (``system``, ``rl`` …).
        potential: the W the run shapes with (None: unshaped; the fitted DCLF is drawn if any).
        images: draw ``eval/trajectories`` (``rl.tb_images``).
    """

    def __init__(self, writer, cfg: RunConfig, potential=None, images: bool = True):
        self.writer, self.cfg, self.potential = writer, cfg, potential
        self.images = bool(images)
        self._view: Optional[SliceView] = None
        self._levels = None
        self._w_label: Optional[str] = None
        self._prepared = False

    def write_config(self, step: int = 0) -> None:
        """Write the ``config`` text (as a preformatted block) at ``step``."""
        text = _config_text(self.cfg, Path(self.writer.get_logdir()))
        self.writer.add_text(CONFIG_TAG, "\n".join("    " + line for line in text.splitlines()),
                             step)

    def _prepare(self, state_dim: int) -> None:
        """The slice and W's level sets, once per run (from the config's system)."""
        self._prepared = True
        try:
            from ndclf.systems import get_definition
            definition = get_definition(str(self.cfg.system))
        except Exception:  # noqa: BLE001 - a test env or a system without a definition
            definition = None
        if definition is not None and definition.system.state_dim == state_dim \
                and state_dim >= 2:
            self._view = slice_view(definition.system, definition.plot_slice)
        if self._view is None:
            return
        W = self.potential
        if W is None:
            W = _fitted_dclf(self.cfg, state_dim)
            if W is not None:
                self._w_label = f"{self._view.w_label} (fitted DCLF; not used by this run)"
        if W is not None:
            self._levels = slice_values(W, self._view)

    def _fallback_view(self, batches) -> SliceView:
        """A view of the first two states (or the first state against the step) spanning the
        episodes, for envs without a system definition."""
        states = torch.cat([b.states.reshape(-1, b.states.shape[-1]) for b in batches]).numpy()
        if states.shape[1] < 2:
            raise ValueError("one-dimensional states: no 2D picture")
        lo, hi = states[:, :2].min(0), states[:, :2].max(0)
        pad = np.maximum((hi - lo) * 0.05, 1e-3)
        return SliceView((0, 1), ("state 0", "state 1"),
                         (lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1]),
                         np.zeros(states.shape[1]))

    def log_evaluation(self, frames: int, batches: list, metrics: Optional[dict] = None) -> None:
        """Draw and write :data:`TRAJECTORY_TAG` at step ``frames`` from the recorded
        evaluation episodes ``batches`` (nothing if images are off or nothing was recorded)."""
        if not self.images or not batches:
            return
        try:
            state_dim = batches[0].states.shape[-1]
            if not self._prepared:
                self._prepare(state_dim)
            view = self._view or self._fallback_view(batches)
            title = f"{self.cfg.rl.run_name}: evaluation at {frames} frames" \
                if hasattr(getattr(self.cfg, "rl", None), "run_name") \
                else f"evaluation at {frames} frames"
            if metrics:
                title += (f"\nsuccess {metrics.get('success_rate', float('nan')):.2f}, "
                          f"mean return {metrics.get('mean_return', float('nan')):.1f}")
            from ndclf.figures import figure_array
            fig = trajectory_figure(batches, view, self._levels if self._view else None, title,
                                    self._w_label)
            self.writer.add_image(TRAJECTORY_TAG, figure_array(fig), frames, dataformats="HWC")
        except Exception as exc:  # noqa: BLE001 - pictures must never stop a run
            self.images = False
            warnings.warn(f"TensorBoard trajectory image off for this run: "
                          f"{type(exc).__name__}: {exc}", RuntimeWarning)


_BOARDS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def attach(writer, cfg: RunConfig, potential=None, step: int = 0) -> RunBoard:
    """Start a run's :class:`RunBoard` on ``writer`` (images per ``cfg.rl.tb_images``) and write
    its config text at ``step``; :func:`log_evaluation` finds it by the writer."""
    board = RunBoard(writer, cfg, potential, images=getattr(cfg.rl, "tb_images", True))
    _BOARDS[writer] = board
    try:
        board.write_config(step)
    except Exception as exc:  # noqa: BLE001 - the text is a convenience
        warnings.warn(f"TensorBoard config text not written: {type(exc).__name__}: {exc}",
                      RuntimeWarning)
    return board


def log_evaluation(writer, frames: int, batches: list, metrics: Optional[dict] = None) -> None:
    """Draw the evaluation picture of the run attached to ``writer`` (no-op if none is)."""
    board = _BOARDS.get(writer)
    if board is not None:
        board.log_evaluation(frames, batches, metrics)


__all__ = ["attach", "log_evaluation", "RunBoard", "BatchHistograms", "SliceView", "slice_view",
           "slice_values", "trajectory_figure", "HISTOGRAM_FRAMES", "HISTOGRAM_TAGS",
           "TRAJECTORY_TAG", "CONFIG_TAG"]
