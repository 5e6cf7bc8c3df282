"""Evaluate time-invariant vector fields on a grid without materializing the states.

A component c of a field F: R^n -> R^C usually depends on a few state axes only (for the Dubins
car, ẋ₁ = cos θ depends on θ alone). We find those axes by probing F with random states (a
component that does not change when axis k is resampled does not depend on k), then evaluate each
component on the broadcastable sub-grid of just its axes (built from :meth:`Grid.axis_view`), so a
component costs ∏_{k ∈ deps} N_k values instead of N·C. The result is verified against direct
evaluation on a random sample of grid nodes; if they disagree (a dependence the probes missed) we
fall back to evaluating on the full materialized grid, with a warning. Before any of this the
field is evaluated once on every node, in chunks, and a NaN or ±inf anywhere raises
:class:`NonFiniteFieldError` naming the state (probes and verification would miss a field that is
non-finite on part of the box only).
"""

from __future__ import annotations

import math
import warnings
from typing import Callable, Optional

import torch

from ndclf.grid_solver.grid import Grid

Tensor = torch.Tensor


def probe_dependencies(fn: Callable[[Tensor], Tensor], grid: Grid, samples: int = 64,
                       seed: int = 0) -> tuple[list[tuple[int, ...]], list[bool]]:
    """Which axes each output component of ``fn`` depends on, and which components are zero.

    Args:
        fn: maps states ``(B, n)`` (float64) to ``(B, C)``.
        grid: the grid whose box the probes are drawn from.
    Returns:
        ``deps[c]`` sorted axis indices, ``zero[c]`` True if component c was 0 at every probe.
    """
    gen = torch.Generator().manual_seed(seed)
    lo = torch.tensor(grid.lo, dtype=torch.float64)
    hi = torch.tensor(grid.hi, dtype=torch.float64)

    def draw():
        return lo + torch.rand(samples, grid.ndim, generator=gen, dtype=torch.float64) * (hi - lo)

    X = draw()
    Y = fn(X)
    Y2 = draw()
    zero = (Y == 0).all(0)
    depends = torch.zeros(Y.shape[1], grid.ndim, dtype=torch.bool)
    for k in range(grid.ndim):
        Xk = X.clone()
        Xk[:, k] = Y2[:, k]
        Yk = fn(Xk)
        zero &= (Yk == 0).all(0)
        scale = 1e-12 * (1.0 + Y.abs() + Yk.abs())
        depends[:, k] = ((Yk - Y).abs() > scale).any(0)
    deps = [tuple(torch.nonzero(depends[c]).flatten().tolist()) for c in range(Y.shape[1])]
    return deps, zero.tolist()


class NonFiniteFieldError(ValueError):
    """The vector field (dynamics) returns NaN or ±inf on grid states."""


def _format_state(grid: Grid, index) -> str:
    coords = [float(grid.axis(k)[int(i)]) for k, i in enumerate(index)]
    return "(" + ", ".join(f"{v:.4g}" for v in coords) + ")"


def check_finite_field(fn: Callable[[Tensor], Tensor], grid: Grid, seed: int = 0,
                       chunk: int = 1 << 16) -> None:
    """Raise :class:`NonFiniteFieldError` naming a grid state where ``fn`` is NaN or ±inf.

    Evaluates ``fn`` on every node in chunks of ``chunk`` states (float64), so it sees a field
    that is non-finite on part of the box only; nothing is kept. Cost: one full evaluation.
    """
    axes = grid.axes(torch.float64)
    total = grid.num_points
    strides = [math.prod(grid.shape[i + 1:]) for i in range(grid.ndim)]
    for start in range(0, total, chunk):
        idx = torch.arange(start, min(start + chunk, total))
        multi = [(idx // strides[i]) % grid.shape[i] for i in range(grid.ndim)]
        x = torch.stack([axes[i][multi[i]] for i in range(grid.ndim)], dim=-1)
        out = fn(x)
        finite = torch.isfinite(out)
        if not bool(finite.all()):
            row, comp = torch.nonzero(~finite)[0].tolist()
            node = [int(m[row]) for m in multi]
            bad_rows = int((~finite).any(-1).sum())
            kind = "nan" if bool(torch.isnan(out[row, comp])) else "inf"
            raise NonFiniteFieldError(
                f"the dynamics return non-finite values ({kind}) on the grid: output component "
                f"{comp} at state {_format_state(grid, node)} (grid node {node}; {bad_rows} "
                f"state(s) in that chunk of {x.shape[0]}; grid box lo={list(grid.lo)}, "
                f"hi={list(grid.hi)}); fix the model or shrink the grid box to where it is "
                f"defined")


def subgrid_states(grid: Grid, axes: tuple[int, ...], dtype=torch.float64, device=None) -> Tensor:
    """States on the sub-grid of ``axes``: shape ``(s_0, .., s_{n-1}, n)`` with s_k = N_k on
    ``axes`` and 1 elsewhere; coordinates off ``axes`` sit at the middle node of their axis."""
    n = grid.ndim
    shape = [grid.shape[k] if k in axes else 1 for k in range(n)]
    cols = []
    for k in range(n):
        if k in axes:
            cols.append(grid.axis_view(k, dtype, device).expand(shape))
        else:
            mid = grid.axis(k, dtype, device)[grid.shape[k] // 2]
            cols.append(mid.expand(shape))
    return torch.stack(cols, dim=-1)


def broadcast_field(fn: Callable[[Tensor], Tensor], grid: Grid, *, dtype=torch.float64,
                    device=None, verify_samples: int = 256, seed: int = 0,
                    ) -> tuple[list[Optional[Tensor]], dict]:
    """Each component of ``fn`` on the grid as a tensor that broadcasts against ``grid.shape``.

    Args:
        fn: maps states ``(..., n)`` (float64) to ``(..., C)`` (any batch shape).
        grid: the grid; ``dtype``/``device`` of the returned tensors.
    Returns:
        ``(components, info)``: ``components[c]`` is None for an identically zero component, else
        a tensor of shape ``(s_0, .., s_{n-1})`` (s_k ∈ {1, N_k}); ``info`` records the detected
        dependencies and whether the full-grid fallback was used.
    """
    check_finite_field(fn, grid, seed=seed)
    deps, zero = probe_dependencies(lambda x: fn(x), grid, seed=seed)
    C = len(deps)
    comps: list[Optional[Tensor]] = [None] * C
    groups: dict[tuple[int, ...], list[int]] = {}
    for c in range(C):
        if not zero[c]:
            groups.setdefault(deps[c], []).append(c)
    for axes, members in groups.items():
        out = fn(subgrid_states(grid, axes))
        for c in members:
            comps[c] = out[..., c]
    # verify on random nodes against direct evaluation
    gen = torch.Generator().manual_seed(seed + 1)
    idx = torch.stack([torch.randint(0, n, (verify_samples,), generator=gen)
                       for n in grid.shape], 1)
    X = torch.stack([grid.axis(k)[idx[:, k]] for k in range(grid.ndim)], dim=1)
    direct = fn(X)
    fallback = False
    for c in range(C):
        if comps[c] is None:
            got = torch.zeros(verify_samples, dtype=torch.float64)
        else:
            t = comps[c]
            sel = tuple(idx[:, k] if t.shape[k] > 1 else torch.zeros_like(idx[:, k])
                        for k in range(grid.ndim))
            got = t[sel]
        err = (got - direct[:, c]).abs()
        if bool((err > 1e-9 * (1.0 + direct[:, c].abs())).any()):
            fallback = True
            break
    if fallback:
        warnings.warn("broadcast evaluation of the dynamics disagreed with direct evaluation; "
                      "evaluating on the full grid instead (more memory)", RuntimeWarning)
        full = fn(grid.states())
        comps = [full[..., c] for c in range(C)]
        deps = [tuple(range(grid.ndim))] * C
    comps = [None if t is None else t.to(dtype=dtype, device=device).contiguous() for t in comps]
    info = {"dependencies": [list(d) for d in deps], "zero": list(map(bool, zero)),
            "fallback_full_grid": fallback,
            "stored_values": int(sum(0 if t is None else t.numel() for t in comps)),
            "full_values": int(C * math.prod(grid.shape))}
    return comps, info
