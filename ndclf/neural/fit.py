"""Fit one subsystem network to its grid CLVF with Lightning.

Loss, with every term normalized by the output scale S (the grid's value range) so that the
weights λ are unit-free:

    value     mean ((V − V_grid) / S)²                            (targets clipped at the cap)
    gradient  λ_g · mean_j w_j · Huber(e_j),  e_j = (∂_j V − ∂_j V_grid) · r_j / S
              (r_j the half-range of axis j; w_j ∈ [0, 1] down-weights kinks, see kink_weights)
    decrease  λ_d · mean relu((min_u ∇V·f + γV) / S)               (continuous form)
    discrete  λ_disc · mean relu((V(z + dt f(z, u*)) − e^{−γ dt} V(z)) / (S dt))

(u* the bang-bang minimizer for ∇V; the checks allow a tolerance ``decrease_tol`` that the hinges
do not, which leaves a margin.)

The decrease terms act only at states where the grid itself satisfies the condition and is not
diverged: elsewhere (outside the stabilizable region) no function with these values could.
States are drawn uniformly in the grid box (not only at nodes).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Optional

import torch
from torch import nn

from ndclf.grid_solver.value_grid import ValueGrid, interpolate
from ndclf.neural.model import SubsystemCLVF
from ndclf.neural.residual import decrease_residual, value_and_input_grad
from ndclf.neural.settings import FitSettings

Tensor = torch.Tensor
MONITOR = "val/rel_l2"


# ---------------------------------------------------------------------------- targets
def sample_box(lo, hi, count: int, generator: torch.Generator, dtype=torch.float32) -> Tensor:
    """``count`` states uniform in the box [lo, hi] (lists of length k), ``(count, k)``."""
    lo = torch.tensor(list(lo), dtype=torch.float64)
    hi = torch.tensor(list(hi), dtype=torch.float64)
    r = torch.rand(count, lo.numel(), generator=generator, dtype=torch.float64)
    return (lo + r * (hi - lo)).to(dtype)


def half_ranges(grid) -> Tensor:
    """r_j = (hi_j − lo_j)/2 per axis, ``(k,)`` float32: the unit of normalized states."""
    return torch.tensor([(h - l) / 2 for l, h in zip(grid.lo, grid.hi)], dtype=torch.float32)


def kink_weights(values: Tensor, grid) -> Tensor:
    """Per node and axis, ``(k, *grid.shape)`` in [0, 1]: 1 − |D⁺ − D⁻| / (|D⁺| + |D⁻|).

    D⁺, D⁻ are the one-sided differences along the axis. Where they agree the central gradient is
    trustworthy (weight 1); at a V-shaped kink they have opposite signs (weight near 0). At
    non-periodic ends (one difference only) the weight is 1.
    """
    out = []
    for i, per in enumerate(grid.periodic):
        if per:
            dp = torch.roll(values, -1, dims=i) - values
            dm = values - torch.roll(values, 1, dims=i)
        else:
            diff = torch.diff(values, dim=i)
            # at an end the one available difference stands for both sides (weight 1)
            dp = torch.cat([diff, diff.narrow(i, diff.shape[i] - 1, 1)], dim=i)
            dm = torch.cat([diff.narrow(i, 0, 1), diff], dim=i)
        denom = dp.abs() + dm.abs()
        w = 1 - (dp - dm).abs() / denom.clamp_min(1e-12)
        out.append(torch.where(denom > 0, w, torch.ones_like(w)).clamp(0, 1))
    return torch.stack(out)


def value_cap(vg: ValueGrid, quantile: float) -> float:
    """Largest target value: the ``quantile`` of the finite node values, below the divergence
    threshold when the grid has one."""
    v = vg.values[torch.isfinite(vg.values)].double()
    if v.numel() == 0:
        raise ValueError(f"grid {vg.system_name!r} has no finite values")
    cap = float(torch.quantile(v[:: max(1, v.numel() // 2_000_000)], quantile)) if quantile < 1 \
        else float(v.max())
    if vg.divergence_threshold is not None:
        below = v[v < vg.divergence_threshold]
        if below.numel():
            cap = min(cap, float(below.max()))
    return cap


def choose_anchor(vg: ValueGrid, goal: Tensor, cap: float, rel_tol: float = 1e-3) -> list[float]:
    """The goal if the grid value there is ≤ rel_tol·cap, else the node of smallest value."""
    if float(vg(goal.reshape(1, -1).to(vg.values.dtype))[0]) <= rel_tol * cap:
        return goal.tolist()
    flat = int(torch.argmin(torch.nan_to_num(vg.values, nan=math.inf)))
    idx = torch.unravel_index(torch.tensor(flat), vg.grid.shape)
    return [float(vg.grid.axis(i)[int(j)]) for i, j in enumerate(idx)]


def max_floor_weight(vg: ValueGrid, anchor: list[float], scale: float, cap: float,
                     delta: float) -> float:
    """The largest ε with scale·(√(ε‖ẑ − ẑ*‖²_non-angle + δ²) − δ) <= V_grid at every node, so
    the floor never forces the network above the grid."""
    states = vg.grid.states(dtype=torch.float64).reshape(-1, vg.ndim)
    r = half_ranges(vg.grid).double()
    mask = torch.tensor([not p for p in vg.grid.periodic])
    if not mask.any():
        return 0.0
    dz = ((states - torch.tensor(anchor, dtype=torch.float64)) / r)[:, mask]
    q = (dz * dz).sum(-1)
    v = vg.values.reshape(-1).double().clamp_max(cap)
    ok = q > 1e-12
    if not ok.any():
        return 0.0
    u = v[ok] / scale + delta
    return float(((u * u - delta * delta) / q[ok]).min().clamp_min(0.0))


@dataclass
class FitTargets:
    """Grid targets at a batch of subsystem states (all float32).

    Attributes:
        states: ``(N, k)``. value: V_grid clipped at the cap ``(N,)``. grad: ∇V_grid ``(N, k)``.
        grad_weight: kink weights ``(N, k)``. valid: not diverged and below the cap ``(N,)`` bool.
        grid_decreases: the grid satisfies min_u ∇V·f + γV <= tol there (and is valid) ``(N,)``.
    """

    states: Tensor
    value: Tensor
    grad: Tensor
    grad_weight: Tensor
    valid: Tensor
    grid_decreases: Tensor

    def tensors(self) -> tuple[Tensor, ...]:
        """The fields in order, for a TensorDataset."""
        return (self.states, self.value, self.grad, self.grad_weight, self.valid,
                self.grid_decreases)


def make_targets(vg: ValueGrid, system, states: Tensor, cap: float, tol_abs: float,
                 kinks: Optional[Tensor] = None, chunk: int = 65_536) -> FitTargets:
    """Interpolate the grid at ``states`` ``(N, k)`` and test its decrease condition there.

    Args:
        vg: the grid CLVF. system: the subsystem it was solved for (``hamiltonian(z, p)``).
        cap: largest target value. tol_abs: decrease tolerance in units of V per second.
        kinks: node kink weights from :func:`kink_weights` (None: all ones).
    """
    parts = []
    for z in states.split(chunk):
        zd = z.to(vg.values.dtype)
        v, g = vg.value_and_grad(zd)
        valid = torch.isfinite(v) & (v < cap)
        if vg.divergence_threshold is not None:
            valid &= v < vg.divergence_threshold
        h = system.hamiltonian(zd, g) + vg.gamma * v
        dec = valid & (h <= tol_abs)
        w = torch.ones_like(g) if kinks is None else interpolate(kinks.to(zd.dtype), vg.grid, zd).T
        parts.append((v.clamp(max=cap), g, w, valid, dec))
    cat = [torch.cat(p) for p in zip(*parts)]
    return FitTargets(states.float(), cat[0].float(), torch.nan_to_num(cat[1].float()),
                      cat[2].float(), cat[3], cat[4])


# ---------------------------------------------------------------------------- losses and metrics
def fit_losses(net: SubsystemCLVF, system, batch: tuple[Tensor, ...], gamma: float,
               settings: FitSettings, radius: Tensor) -> dict[str, Tensor]:
    """Every loss term of the module docstring for one batch, plus their weighted ``total``."""
    z, vt, gt, gw, valid, gdec = batch
    scale = net.scale
    v, g = value_and_input_grad(net, z, create_graph=True)
    value = ((v - vt) / scale).pow(2).mean()
    e = (g - gt) * radius / scale
    huber = nn.functional.huber_loss(e, torch.zeros_like(e), reduction="none",
                                     delta=settings.huber_delta)
    w = gw if settings.kink_weighting else torch.ones_like(gw)
    vmask = valid.unsqueeze(-1).float()
    grad = (w * huber * vmask).sum() / (vmask.sum() * z.shape[1]).clamp_min(1.0)
    mask = gdec.float()
    count = mask.sum().clamp_min(1.0)
    # hinge at 0 while the check allows decrease_tol: the difference is the training margin
    cont = decrease_residual(system, z, v, g, gamma) / scale
    decrease = (torch.relu(cont) * mask).sum() / count
    dt = settings.decrease_dt
    with torch.no_grad():
        u = system.optimal_control(z, g.detach())
        z_next = system.wrap(z + dt * system.dynamics(z, u))
    v_next = net(z_next)
    disc = (v_next - math.exp(-gamma * dt) * v) / (scale * dt)
    discrete = (torch.relu(disc) * mask).sum() / count
    total = (value + settings.grad_weight * grad + settings.decrease_weight * decrease
             + settings.discrete_weight * discrete)
    return {"total": total, "value": value, "grad": grad, "decrease": decrease,
            "discrete": discrete}


def fit_metrics(net: SubsystemCLVF, system, targets: FitTargets, gamma: float, tol_abs: float,
                radius: Tensor) -> dict[str, float]:
    """Validation figures of ``net`` against the grid on held-out ``targets``.

    Over the valid states (not diverged, below the cap): ``value_rmse`` and ``value_max_error``
    (units of V), ``rel_l2`` = ‖V − V_grid‖₂ / ‖V_grid‖₂, ``grad_cosine`` (mean cosine between
    the gradients in normalized coordinates, over states where both are nonzero),
    ``decrease_net`` and ``decrease_grid`` (fractions where min_u ∇V·f + γV <= tol_abs for the
    network and the grid), ``decrease_net_where_grid`` (the network's fraction among the states
    where the grid holds). Also ``valid_fraction``.
    """
    net_was_training = net.training
    net.eval()
    with torch.enable_grad():
        v, g = value_and_input_grad(net, targets.states, create_graph=False)
    v, g = v.detach(), g.detach()
    net.train(net_was_training)
    m = targets.valid
    vt, gt = targets.value[m], targets.grad[m]
    err = v[m] - vt
    gn, gtn = g[m] * radius, gt * radius
    norms = gn.norm(dim=-1) * gtn.norm(dim=-1)
    nz = norms > 1e-12
    cos = ((gn * gtn).sum(-1)[nz] / norms[nz]).mean() if nz.any() else torch.tensor(float("nan"))
    res = decrease_residual(system, targets.states, v, g, gamma)
    net_ok = res <= tol_abs
    gdec = targets.grid_decreases

    def frac(a: Tensor, where: Tensor) -> float:
        return float(a[where].float().mean()) if where.any() else float("nan")

    return {
        "value_rmse": float(err.pow(2).mean().sqrt()) if m.any() else float("nan"),
        "value_max_error": float(err.abs().max()) if m.any() else float("nan"),
        "rel_l2": float(err.norm() / vt.norm().clamp_min(1e-12)) if m.any() else float("nan"),
        "grad_cosine": float(cos),
        "decrease_net": frac(net_ok, m),
        "decrease_grid": frac(gdec, m),
        "decrease_net_where_grid": frac(net_ok, gdec),
        "valid_fraction": float(m.float().mean()),
    }


# ---------------------------------------------------------------------------- Lightning
def _plain_epochs(pl, epochs: int, desc: str):
    """A Lightning callback printing :class:`ndclf.progress.PlainProgress` lines (epochs done,
    rate, eta, the validation loss) instead of Lightning's bar, for output that is not a
    terminal."""
    from ndclf.progress import PlainProgress

    class PlainEpochs(pl.Callback):
        def on_train_start(self, trainer, module):
            self.bar = PlainProgress(total=epochs, desc=desc, unit="epoch")

        def on_train_epoch_end(self, trainer, module):
            loss = trainer.callback_metrics.get(MONITOR)
            if loss is not None:
                self.bar.set_postfix(**{MONITOR: f"{float(loss):.3e}"})
            self.bar.update(1)

        def on_train_end(self, trainer, module):
            self.bar.close()
    return PlainEpochs()


def _lightning():
    import lightning.pytorch as pl  # heavy import, kept out of `import ndclf.neural`
    return pl


def make_module(net: SubsystemCLVF, system, gamma: float, settings: FitSettings,
                val_targets: FitTargets, tol_abs: float):
    """The LightningModule training ``net`` (built lazily so Lightning loads only when fitting)."""
    pl = _lightning()
    radius = torch.tensor([(h - l) / 2 for l, h in zip(net.lo, net.hi)], dtype=torch.float32)

    class CLVFFitModule(pl.LightningModule):
        """Trains one SubsystemCLVF; logs every loss term and the validation figures."""

        def __init__(self):
            super().__init__()
            self.net = net
            self.register_buffer("radius", radius)

        def training_step(self, batch, batch_idx):
            losses = fit_losses(self.net, system, batch, gamma, settings, self.radius)
            for key, val in losses.items():
                self.log(f"train/{key}", val, on_step=False, on_epoch=True,
                         batch_size=len(batch[0]))
            return losses["total"]

        def validation_step(self, batch, batch_idx):
            metrics = fit_metrics(self.net, system, val_targets, gamma, tol_abs, self.radius)
            for key, val in metrics.items():
                self.log(f"val/{key}", val, batch_size=len(val_targets.states))

        def configure_optimizers(self):
            opt = torch.optim.Adam(self.net.parameters(), lr=settings.learning_rate,
                                   weight_decay=settings.weight_decay)
            sched = torch.optim.lr_scheduler.CosineAnnealingLR(
                opt, T_max=settings.max_epochs, eta_min=settings.learning_rate * 0.03)
            return {"optimizer": opt, "lr_scheduler": sched}

    return CLVFFitModule()


@dataclass
class FitResult:
    """What :func:`fit_subsystem` returns.

    Attributes:
        network: the best network (by ``val/rel_l2``), in eval mode.
        metrics: :func:`fit_metrics` of the best network on the held-out states, plus
            ``fit_seconds``, ``epochs`` and the scale/cap/tolerance used.
        val_targets: the held-out targets (to re-evaluate).
    """

    network: SubsystemCLVF
    metrics: dict
    val_targets: FitTargets


def build_network(vg: ValueGrid, system, settings: FitSettings) -> tuple[SubsystemCLVF, float]:
    """An untrained network for the grid: anchor, output scale and floor weight set from it.

    Returns ``(network, cap)``; ``cap`` is the largest target value (see :func:`value_cap`).
    """
    cap = value_cap(vg, settings.value_quantile)
    scale = max(cap, 1e-6)
    anchor = choose_anchor(vg, system.goal.double(), cap)
    eps = min(settings.epsilon, max_floor_weight(vg, anchor, scale, cap, settings.cone_smoothing))
    gen = torch.Generator().manual_seed(settings.seed)
    net = SubsystemCLVF(vg.grid.lo, vg.grid.hi, vg.grid.periodic, anchor=anchor, scale=scale,
                        hidden=settings.hidden, activation=settings.activation,
                        output_features=settings.output_features, epsilon=eps,
                        delta=settings.cone_smoothing,
                        state_names=getattr(system, "state_names", None), generator=gen)
    return net, cap


def validation_targets(vg: ValueGrid, system, settings: FitSettings, cap: float) -> FitTargets:
    """The held-out states (seed ``settings.seed + 1``) and their grid targets."""
    gen = torch.Generator().manual_seed(settings.seed + 1)
    states = sample_box(vg.grid.lo, vg.grid.hi, settings.val_samples, gen)
    return make_targets(vg, system, states, cap, settings.decrease_tol * max(cap, 1e-6))


def fit_subsystem(vg: ValueGrid, system, settings: Optional[FitSettings] = None,
                  log_dir: str | Path = "fit_logs", name: str = "subsystem") -> FitResult:
    """Train a :class:`SubsystemCLVF` on the grid CLVF ``vg`` of ``system``.

    Args:
        vg: the solved grid (its ``gamma`` is the decay rate of the decrease condition).
        system: the subsystem (a ControlAffineSystem over the grid's states).
        settings: FitSettings (validated here).
        log_dir: TensorBoard logs and the best checkpoint go to ``<log_dir>/<name>/version_<k>/``
            (the losses and validation figures per epoch, and at the end the image ``fit/slice``
            of the best network against the grid, :mod:`ndclf.neural.fit_images`).
        name: run name.
    """
    settings = (settings or FitSettings()).validate()
    if system.state_dim != vg.ndim:
        raise ValueError(f"system {system.name!r} has {system.state_dim} states but the grid has "
                         f"{vg.ndim} axes")
    pl = _lightning()
    from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint
    from lightning.pytorch.loggers import TensorBoardLogger

    start = time.perf_counter()
    pl.seed_everything(settings.seed, workers=True, verbose=False)
    net, cap = build_network(vg, system, settings)
    scale = float(net.scale)
    tol_abs = settings.decrease_tol * scale
    kinks = kink_weights(vg.values, vg.grid)
    gen = torch.Generator().manual_seed(settings.seed)
    train = make_targets(vg, system,
                         sample_box(vg.grid.lo, vg.grid.hi, settings.train_samples, gen), cap,
                         tol_abs, kinks)
    val = validation_targets(vg, system, settings, cap)
    data = torch.utils.data.TensorDataset(*train.tensors())
    # Whole batches are indexed at once (a per-sample collate costs more than the step itself).
    sampler = torch.utils.data.BatchSampler(
        torch.utils.data.RandomSampler(data,
                                       generator=torch.Generator().manual_seed(settings.seed)),
        batch_size=settings.batch_size, drop_last=False)
    loader = torch.utils.data.DataLoader(data, batch_size=None, sampler=sampler)
    # The validation "loader" yields one dummy item; validation_step evaluates all held-out states.
    val_loader = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.zeros(1)),
                                             batch_size=1)
    module = make_module(net, system, vg.gamma, settings, val, tol_abs)
    # dirpath None: the best checkpoint goes to the logger's fresh version folder, never next
    # to a previous run's.
    ckpt = ModelCheckpoint(dirpath=None, monitor=MONITOR, mode="min",
                           save_top_k=1, save_weights_only=True, filename="best")
    callbacks = [ckpt, EarlyStopping(monitor=MONITOR, mode="min", patience=settings.patience)]
    # Lightning's bar redraws with carriage returns: only on a terminal; elsewhere (a log file)
    # plain lines of ndclf.progress, one every 5% of the epochs or minute
    import sys

    from ndclf.progress import is_terminal
    bar_on_tty = settings.progress and is_terminal(sys.stderr)
    if settings.progress and not bar_on_tty:
        callbacks.append(_plain_epochs(pl, settings.max_epochs, f"fit {name}"))
    trainer = pl.Trainer(
        accelerator="cpu", devices=1, max_epochs=settings.max_epochs,
        max_time=timedelta(seconds=settings.max_time) if settings.max_time else None,
        logger=TensorBoardLogger(str(Path(log_dir)), name=name), callbacks=callbacks,
        enable_model_summary=False, enable_progress_bar=bar_on_tty,
        num_sanity_val_steps=0, inference_mode=False, deterministic=True,
        log_every_n_steps=max(1, len(loader)))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*does not have many workers.*")
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        trainer.fit(module, loader, val_loader)
    if ckpt.best_model_path:
        state = torch.load(ckpt.best_model_path, map_location="cpu",
                           weights_only=True)["state_dict"]
        net.load_state_dict({k[len("net."):]: v for k, v in state.items() if k.startswith("net.")})
    net.eval()
    metrics = fit_metrics(net, system, val, vg.gamma, tol_abs, half_ranges(vg.grid))
    metrics.update({"fit_seconds": time.perf_counter() - start,
                    "epochs": int(trainer.current_epoch),
                    "scale": scale, "cap": cap, "decrease_tol_abs": tol_abs,
                    "epsilon": float(net.epsilon)})
    from ndclf.neural.fit_images import log_fit_image  # fit/slice: network vs grid, decrease
    log_fit_image(trainer.logger.experiment, net, vg, system, cap, tol_abs,
                  step=int(trainer.global_step), title=name)
    return FitResult(net, metrics, val)
