"""The picture of a fitted subsystem network against its grid, for TensorBoard.

:func:`log_fit_image` writes ``fit/slice`` (an image of :data:`ndclf.figures.PANELS_SIZE`
pixels) into the fit's TensorBoard log once the best network is loaded: on the slice of the
subsystem's first two states through its goal (the other states at the goal), four panels:

1. the grid CLVF V_grid (clipped at the fit's cap, the largest target value);
2. the network V on the same colour scale;
3. the difference V − V_grid (a diverging scale symmetric about 0);
4. the decrease condition min_u ∇V·f + γV <= tol: where both the grid and the network meet it,
   where the network fails although the grid meets it (what the fit should have learned), and
   where the grid itself fails or is not fitted (diverged or above the cap), with the fraction
   of the slice's fitted points where the network meets it in the title.

A one-state subsystem gets the same three comparisons as curves over its axis. Drawn with
matplotlib's Agg canvas (:mod:`ndclf.figures`); a drawing error is a warning, never a failed fit.
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np
import torch

from ndclf.neural.residual import decrease_residual, value_and_input_grad

FIT_TAG = "fit/slice"
#: points per axis of the slice
RESOLUTION = 101
#: colours of the decrease map: both meet it, the network fails where the grid meets it, the
#: grid fails (or the point is not fitted)
DECREASE_COLOURS = ("#2ca02c", "#d62728", "#c7c7c7")


def slice_states(vg, goal: torch.Tensor, axes=(0, 1), resolution: int = RESOLUTION):
    """``(xs, ys, states)``: a ``resolution``² grid over the two ``axes`` of the grid box, the
    other states at ``goal``; ``states`` ``(len(ys) * len(xs), k)`` float32, row-major in y."""
    i, j = axes
    xs = torch.linspace(vg.grid.lo[i], vg.grid.hi[i], resolution, dtype=torch.float64)
    ys = torch.linspace(vg.grid.lo[j], vg.grid.hi[j], resolution, dtype=torch.float64)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    states = goal.double().reshape(1, -1).repeat(gx.numel(), 1)
    states[:, i], states[:, j] = gx.reshape(-1), gy.reshape(-1)
    return xs.numpy(), ys.numpy(), states.float()


def compare_on(net, vg, system, states: torch.Tensor, cap: float, tol_abs: float) -> dict:
    """Grid and network at ``states``: ``grid`` (clipped at ``cap``), ``net``, ``diff``, and the
    decrease map ``decrease`` (0 both meet it, 1 the network fails where the grid meets it, 2 the
    grid fails or the point is not fitted), all numpy ``(N,)``."""
    z = states.to(vg.values.dtype)
    with torch.no_grad():
        v_grid, g_grid = vg.value_and_grad(z)
    valid = torch.isfinite(v_grid) & (v_grid < cap)
    if vg.divergence_threshold is not None:
        valid &= v_grid < vg.divergence_threshold
    grid_ok = valid & (system.hamiltonian(z, g_grid) + vg.gamma * v_grid <= tol_abs)
    was_training = net.training
    net.eval()
    with torch.enable_grad():
        v_net, g_net = value_and_input_grad(net, states.float(), create_graph=False)
    net.train(was_training)
    v_net, g_net = v_net.detach(), g_net.detach()
    net_ok = decrease_residual(system, states.float(), v_net, g_net, vg.gamma) <= tol_abs
    clipped = v_grid.clamp(max=cap).float()
    decrease = torch.full_like(v_net, 2.0)
    decrease[grid_ok & net_ok] = 0.0
    decrease[grid_ok & ~net_ok] = 1.0
    return {"grid": clipped.numpy(), "net": v_net.numpy(), "diff": (v_net - clipped).numpy(),
            "decrease": decrease.numpy(), "valid": valid.numpy()}


def fit_figure(net, vg, system, cap: float, tol_abs: float, title: str = "",
               resolution: int = RESOLUTION):
    """The Figure of :data:`FIT_TAG` (module docstring), :data:`ndclf.figures.PANELS_SIZE`."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from ndclf.figures import PANELS_SIZE, new_figure

    names = list(getattr(system, "state_names", None) or
                 [f"x{k}" for k in range(vg.ndim)])
    goal = getattr(system, "goal", None)
    goal = torch.zeros(vg.ndim) if goal is None else goal
    fig = new_figure(PANELS_SIZE)
    if vg.ndim == 1:
        xs = torch.linspace(vg.grid.lo[0], vg.grid.hi[0], resolution * 4).reshape(-1, 1)
        c = compare_on(net, vg, system, xs.float(), cap, tol_abs)
        x = xs[:, 0].numpy()
        ax1, ax2, ax3 = (fig.add_subplot(3, 1, k) for k in (1, 2, 3))
        ax1.plot(x, c["grid"], label="grid (clipped at the cap)")
        ax1.plot(x, c["net"], "--", label="network")
        ax1.set_ylabel("V")
        ax1.legend(fontsize=8)
        ax2.plot(x, c["diff"])
        ax2.axhline(0.0, color="black", linewidth=0.5)
        ax2.set_ylabel("network − grid")
        ax3.scatter(x, c["decrease"], c=[DECREASE_COLOURS[int(k)] for k in c["decrease"]], s=4)
        ax3.set_yticks([0, 1, 2], ["both decrease", "network fails", "grid fails"])
        ax3.set_xlabel(names[0])
        share = _share(c)
    else:
        xs, ys, states = slice_states(vg, goal, resolution=resolution)
        c = compare_on(net, vg, system, states, cap, tol_abs)
        shape = (len(ys), len(xs))
        lo = float(min(c["grid"].min(), c["net"].min()))
        hi = float(max(c["grid"].max(), c["net"].max()))
        extent = (xs[0], xs[-1], ys[0], ys[-1])
        axes = [fig.add_subplot(2, 2, k) for k in (1, 2, 3, 4)]
        for ax, key, label in ((axes[0], "grid", "grid V (clipped at the cap)"),
                               (axes[1], "net", "network V")):
            im = ax.imshow(c[key].reshape(shape), origin="lower", extent=extent, aspect="auto",
                           cmap="viridis", vmin=lo, vmax=hi)
            fig.colorbar(im, ax=ax, shrink=0.85)
            ax.set_title(label, fontsize=10)
        span = float(np.abs(c["diff"]).max()) or 1.0
        im = axes[2].imshow(c["diff"].reshape(shape), origin="lower", extent=extent,
                            aspect="auto", cmap="RdBu_r", vmin=-span, vmax=span)
        fig.colorbar(im, ax=axes[2], shrink=0.85)
        axes[2].set_title("network − grid", fontsize=10)
        axes[3].imshow(c["decrease"].reshape(shape), origin="lower", extent=extent,
                       aspect="auto", cmap=ListedColormap(DECREASE_COLOURS), vmin=-0.5,
                       vmax=2.5, interpolation="nearest")
        share = _share(c)
        axes[3].set_title(f"decrease condition (network holds on {share:.1%} of the "
                          f"fitted points)", fontsize=10)
        axes[3].legend(handles=[Patch(color=col, label=lab) for col, lab in zip(
            DECREASE_COLOURS, ("both decrease", "network fails, grid holds",
                               "grid fails / not fitted"))], fontsize=7, loc="upper right")
        for ax in axes:
            ax.set_xlabel(names[0])
            ax.set_ylabel(names[1])
    if title:
        fig.suptitle(f"{title} (network holds on {share:.1%})" if vg.ndim == 1 else title,
                     fontsize=11)
    fig.tight_layout()
    return fig


def _share(c: dict) -> float:
    """Fraction of the fitted points where the network meets the decrease condition."""
    valid = c["valid"]
    return float((c["decrease"][valid] == 0).mean()) if valid.any() else float("nan")


def log_fit_image(writer, net, vg, system, cap: float, tol_abs: float, step: int = 0,
                  title: Optional[str] = None) -> bool:
    """Write :data:`FIT_TAG` at ``step`` to ``writer`` (a SummaryWriter); True if written."""
    try:
        from ndclf.figures import figure_array

        name = title or getattr(system, "name", "") or "subsystem"
        sliced = "" if vg.ndim <= 2 else " on the slice through the goal"
        fig = fit_figure(net, vg, system, cap, tol_abs, title=f"{name}{sliced}")
        writer.add_image(FIT_TAG, figure_array(fig), step, dataformats="HWC")
        writer.flush()
        return True
    except Exception as exc:  # noqa: BLE001 - a picture must never fail a fit
        warnings.warn(f"TensorBoard fit image not written: {type(exc).__name__}: {exc}",
                      RuntimeWarning)
        return False
