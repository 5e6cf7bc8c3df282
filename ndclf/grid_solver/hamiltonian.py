"""The Lax-Friedrichs numerical Hamiltonian of min_u ∇V·f(x, u), with the dynamics on the grid.

For a control-affine system ẋ = f(x) + G(x)u with the box u ∈ [c - r, c + r] the minimum over u
is analytic (bang-bang per control):

    min_u p·(f + G u) = p·f̃ − Σ_j |Σ_i p_i G̃_ij|,   f̃ = f + G c,   G̃_ij = r_j G_ij.

For a :class:`~ndclf.systems.FiniteControlSystem` it is the minimum over the K rows of its
control set. The Lax-Friedrichs form used by the march is

    Ĥ(p⁻, p⁺) = H(x, (p⁻ + p⁺)/2) + Σ_i α_i (p⁺_i − p⁻_i)/2,

written with the sign of the backward march V_τ = Ĥ + γV (the dissipation term is α·h/2·V_xx).
α_i bounds |∂H/∂p_i| = max_u |ẋ_i|: per node ("local") or its grid maximum ("global").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional, get_args

import torch

from ndclf.grid_solver.broadcast_fields import broadcast_field
from ndclf.grid_solver.grid import Grid
from ndclf.systems.box import Box

Tensor = torch.Tensor


#: what a :class:`GridDynamics` holds: the affine form f + G·u, or one velocity field per control
DynamicsKind = Literal["affine", "finite"]
DYNAMICS_KINDS = get_args(DynamicsKind)


@dataclass
class GridDynamics:
    """The dynamics of one system on one grid, as broadcastable tensors (see module docstring).

    Attributes:
        kind: ``"affine"`` (a :class:`~ndclf.systems.ControlAffineSystem`: ``drift`` and
            ``gain``) or ``"finite"`` (a :class:`~ndclf.systems.FiniteControlSystem`:
            ``velocities``); one of :data:`DYNAMICS_KINDS`, checked on construction.
        drift: affine: f̃_i per axis (None where identically zero).
        gain: affine: gain[j][i] = G̃_ij (None where zero); control columns that are zero are
            dropped.
        velocities: finite: velocities[k][i] = f_i(x, u_k).
        alpha: per axis, the bound max_u |ẋ_i| (tensor broadcastable to the grid, or 0-dim tensor).
        info: dependency report of the broadcast evaluation.
    """

    kind: DynamicsKind
    drift: list[Optional[Tensor]] = field(default_factory=list)
    gain: list[list[Optional[Tensor]]] = field(default_factory=list)
    velocities: list[list[Optional[Tensor]]] = field(default_factory=list)
    alpha: list[Tensor] = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in DYNAMICS_KINDS:
            raise ValueError(
                f"GridDynamics.kind must be one of {DYNAMICS_KINDS}, got {self.kind!r}")

    def hamiltonian(self, p: list[Tensor]) -> Tensor:
        """min_u p·f(x, u) at every node, for per-axis costates ``p[i]`` of the grid shape."""
        if self.kind == "affine":
            H = _dot(p, self.drift)
            for col in self.gain:
                s = _dot(p, col)
                if s is not None:
                    H = -s.abs() if H is None else H - s.abs()
            return H if H is not None else torch.zeros_like(p[0])
        best = None
        for vel in self.velocities:
            h = _dot(p, vel)
            h = torch.zeros_like(p[0]) if h is None else h
            best = h if best is None else torch.minimum(best, h)
        return best

    def max_rate(self, spacing: tuple[float, ...]) -> float:
        """max over nodes of Σ_i α_i / h_i (1/s), which sets the CFL time step."""
        total = None
        for a, h in zip(self.alpha, spacing):
            term = a / h
            total = term if total is None else total + term
        return float(total.max())


def _dot(p: list[Tensor], coeffs: list[Optional[Tensor]]) -> Optional[Tensor]:
    out = None
    for pi, ci in zip(p, coeffs):
        if ci is None:
            continue
        out = pi * ci if out is None else out + pi * ci
    return out


def grid_dynamics(system, grid: Grid, *, dissipation: str = "local", dtype=torch.float64,
                  device=None) -> GridDynamics:
    """Evaluate ``system``'s dynamics once on ``grid`` (time-invariant), states kept implicit.

    Args:
        system: a :class:`~ndclf.systems.ControlAffineSystem` or
            :class:`~ndclf.systems.FiniteControlSystem` with ``state_dim == grid.ndim``.
        dissipation: ``"local"`` (α per node) or ``"global"`` (α = its grid maximum per axis).
    """
    n = grid.ndim
    if getattr(system, "state_dim", None) != n:
        raise ValueError(f"system state_dim = {getattr(system, 'state_dim', None)} does not match "
                         f"the grid's {n} dimensions")
    if dissipation not in ("local", "global"):
        raise ValueError(f"dissipation must be 'local' or 'global', got {dissipation!r}")
    if hasattr(system, "control_matrix"):
        box = Box.from_bounds(system.control_lo.to(torch.float64),
                              system.control_hi.to(torch.float64))
        m = system.control_dim

        def fn(x: Tensor) -> Tensor:
            f = system.drift(x)
            G = system.control_matrix(x)
            ft = f + (G * box.centre).sum(-1)
            Gt = G * box.half_width
            return torch.cat([ft, Gt.transpose(-1, -2).reshape(*x.shape[:-1], m * n)], dim=-1)

        comps, info = broadcast_field(fn, grid, dtype=dtype, device=device)
        drift = comps[:n]
        gain = [comps[n + j * n: n + (j + 1) * n] for j in range(m)]
        gain = [col for col in gain if any(c is not None for c in col)]
        alpha = []
        for i in range(n):
            a = drift[i].abs() if drift[i] is not None else None
            for col in gain:
                if col[i] is not None:
                    a = col[i].abs() if a is None else a + col[i].abs()
            alpha.append(a if a is not None else torch.zeros((), dtype=dtype, device=device))
        dyn = GridDynamics("affine", drift=drift, gain=gain, alpha=alpha, info=info)
    elif hasattr(system, "controls"):
        U = system.controls.to(torch.float64)
        K = U.shape[0]

        def fn(x: Tensor) -> Tensor:
            outs = [system.dynamics(x, u.expand(*x.shape[:-1], U.shape[1])) for u in U]
            for o in outs:
                if o.shape != x.shape:
                    raise ValueError(f"{system.name}: dynamics must return shape {tuple(x.shape)}, "
                                     f"got {tuple(o.shape)}")
            return torch.cat(outs, dim=-1)

        comps, info = broadcast_field(fn, grid, dtype=dtype, device=device)
        velocities = [comps[k * n:(k + 1) * n] for k in range(K)]
        alpha = []
        for i in range(n):
            a = None
            for vel in velocities:
                if vel[i] is not None:
                    a = vel[i].abs() if a is None else torch.maximum(a, vel[i].abs())
            alpha.append(a if a is not None else torch.zeros((), dtype=dtype, device=device))
        dyn = GridDynamics("finite", velocities=velocities, alpha=alpha, info=info)
    else:
        raise TypeError(f"system must be a ControlAffineSystem or FiniteControlSystem, got "
                        f"{type(system).__name__}")
    if dissipation == "global":
        dyn.alpha = [a.max().reshape(()) for a in dyn.alpha]
    return dyn


def lax_friedrichs(dyn: GridDynamics, p_minus: list[Tensor], p_plus: list[Tensor]) -> Tensor:
    """Ĥ = H(x, p̄) + Σ_i α_i (p⁺_i − p⁻_i)/2 at every node (see module docstring)."""
    pbar = [0.5 * (a + b) for a, b in zip(p_minus, p_plus)]
    H = dyn.hamiltonian(pbar)
    for a, pm, pp in zip(dyn.alpha, p_minus, p_plus):
        H = H + 0.5 * a * (pp - pm)
    return H


def column_split(dyn: GridDynamics) -> tuple[list[list[Tensor]], list[list[Optional[Tensor]]]]:
    """The control columns of an affine :class:`GridDynamics` split for axis-by-axis sums.

    Returns ``(single, coupled)``: ``single[i]`` the gains G̃_ij of the columns whose only
    nonzero entry is on axis i (their |p̄_i G̃_ij| is folded in at axis i), ``coupled`` the
    columns with several nonzero entries (Σ_i p̄_i G̃_ij summed over the axes, |·| at the end).
    """
    n = len(dyn.alpha)
    single: list[list[Tensor]] = [[] for _ in range(n)]
    coupled = []
    for col in dyn.gain:
        axes = [i for i, c in enumerate(col) if c is not None]
        if len(axes) == 1:
            single[axes[0]].append(col[axes[0]])
        else:
            coupled.append(col)
    return single, coupled


def axis_fields(dyn: GridDynamics, i: int, single: list[Tensor],
                coupled: list[list[Optional[Tensor]]]) -> tuple:
    """The dynamics tensors axis i's share of Ĥ reads, as a flat tuple for :func:`axis_terms`:
    ``(α_i, f̃_i or None, (G̃_ij of the single columns), (G̃_ij or None of the coupled columns))``.
    """
    return (dyn.alpha[i], dyn.drift[i], tuple(single), tuple(col[i] for col in coupled))


def axis_terms(pm: Tensor, pp: Tensor, fields: tuple) -> tuple[Tensor, list[Optional[Tensor]]]:
    """Axis i's share of Ĥ from its one-sided derivatives and :func:`axis_fields` (any common
    slab of the grid: every operation is per node)."""
    alpha, drift, single, coupled = fields
    pbar = 0.5 * (pm + pp)
    term = 0.5 * alpha * (pp - pm)
    if drift is not None:
        term = term + pbar * drift
    for gain in single:
        term = term - (pbar * gain).abs()
    parts = [None if c is None else pbar * c for c in coupled]
    return term, parts


def lax_friedrichs_axis(dyn: GridDynamics, i: int, pm: Tensor, pp: Tensor,
                        single: list[Tensor], coupled: list[list[Optional[Tensor]]]
                        ) -> tuple[Tensor, list[Optional[Tensor]]]:
    """Axis i's share of Ĥ for an affine system: ``(term, parts)``.

    ``term`` = p̄_i f̃_i + α_i (p⁺_i − p⁻_i)/2 − Σ_{single j} |p̄_i G̃_ij| and ``parts[j]`` =
    p̄_i G̃_ij for each coupled column j (None where G̃_ij = 0), with p̄_i = (p⁻_i + p⁺_i)/2 and
    ``(single, coupled)`` from :func:`column_split`; Ĥ = Σ_i term_i − Σ_j |Σ_i parts_i[j]|.
    """
    return axis_terms(pm, pp, axis_fields(dyn, i, single, coupled))


def lax_friedrichs_by_axis(dyn: GridDynamics, pairs) -> Tensor:
    """Ĥ of :func:`lax_friedrichs` from per-axis pairs consumed one at a time.

    Args:
        dyn: the :class:`GridDynamics`.
        pairs: an iterable yielding ``(p⁻_i, p⁺_i)`` for i = 0 .. n−1 in axis order (a generator
            computes each axis's derivatives only when it is reached).
    Returns:
        Ĥ at every node (grid shape), equal to ``lax_friedrichs`` up to the order of the sums.

    Memory: for a control-affine system only one running sum, plus one per control column that
    couples several axes, is held between axes (:func:`lax_friedrichs_axis`), instead of all 2n
    one-sided derivatives and n averages. A finite control set collects the pairs and calls
    :func:`lax_friedrichs`.
    """
    if dyn.kind != "affine":
        pm, pp = [], []
        for a, b in pairs:
            pm.append(a)
            pp.append(b)
        return lax_friedrichs(dyn, pm, pp)
    single, coupled = column_split(dyn)
    H = None
    sums: list[Optional[Tensor]] = [None] * len(coupled)
    for i, (pm, pp) in enumerate(pairs):
        term, parts = lax_friedrichs_axis(dyn, i, pm, pp, single[i], coupled)
        del pm, pp
        H = term if H is None else H.add_(term)
        del term
        sums = accumulate(sums, parts)
    return subtract_abs(H, sums)


def accumulate(sums: list[Optional[Tensor]],
               parts: list[Optional[Tensor]]) -> list[Optional[Tensor]]:
    """``sums[j] += parts[j]`` where parts[j] is not None (a None sum takes the part)."""
    return [a if b is None else (b if a is None else a.add_(b)) for a, b in zip(sums, parts)]


def subtract_abs(H: Tensor, sums: list[Optional[Tensor]]) -> Tensor:
    """H − Σ_j |sums[j]| (the coupled control columns' bang-bang minimum)."""
    for s in sums:
        if s is not None:
            H = H - s.abs()
    return H
