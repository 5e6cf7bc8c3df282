"""Cartesian grids of dimension 1-6 with per-axis bounds, sizes and periodic axes.

Conventions:
* a non-periodic axis has ``N`` nodes on ``[lo, hi]`` inclusive, spacing ``(hi - lo) / (N - 1)``;
* a periodic axis (an angle) has ``N`` nodes on ``[lo, hi)``, spacing ``(hi - lo) / N``;
* states are never materialized as an ``(N..., d)`` array by the solver: :meth:`Grid.axis_view`
  gives each coordinate as a tensor that broadcasts against the grid shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import torch

MAX_DIM = 6


@dataclass(frozen=True)
class Grid:
    """A grid over a box.

    Args:
        lo, hi: lower and upper bound of each axis (lo < hi).
        shape: number of nodes per axis (>= 3 on a non-periodic axis, >= 4 on a periodic one).
        periodic: which axes wrap around (default none).
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...] = field(default=())

    def __init__(self, lo: Sequence[float], hi: Sequence[float], shape: Sequence[int],
                 periodic: Optional[Sequence[bool]] = None):
        lo_t, hi_t, shape_t = tuple(lo), tuple(hi), tuple(shape)
        d = len(shape_t)
        if not 1 <= d <= MAX_DIM:
            raise ValueError(f"Grid: shape must have 1 to {MAX_DIM} entries, got {d}")
        per_t = tuple(bool(p) for p in periodic) if periodic is not None else (False,) * d
        for label, seq in (("lo", lo_t), ("hi", hi_t), ("periodic", per_t)):
            if len(seq) != d:
                raise ValueError(f"Grid: {label} has {len(seq)} entries but shape has {d}")
        for i in range(d):
            n = shape_t[i]
            if isinstance(n, bool) or not float(n).is_integer() or int(n) <= 0:
                raise ValueError(f"Grid: shape[{i}] must be a positive integer, got {n!r}")
            minimum = 4 if per_t[i] else 3
            if int(n) < minimum:
                raise ValueError(f"Grid: shape[{i}] = {n} is too small; at least {minimum} nodes "
                                 f"are needed on a "
                                 f"{'periodic' if per_t[i] else 'non-periodic'} axis")
            a, b = float(lo_t[i]), float(hi_t[i])
            if not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError(f"Grid: lo[{i}] and hi[{i}] must be finite, got {a}, {b}")
            if a >= b:
                raise ValueError(f"Grid: lo[{i}] = {a} must be < hi[{i}] = {b}")
        object.__setattr__(self, "lo", tuple(float(v) for v in lo_t))
        object.__setattr__(self, "hi", tuple(float(v) for v in hi_t))
        object.__setattr__(self, "shape", tuple(int(n) for n in shape_t))
        object.__setattr__(self, "periodic", per_t)

    @property
    def ndim(self) -> int:
        """Number of axes."""
        return len(self.shape)

    @property
    def num_points(self) -> int:
        """Total number of nodes."""
        return math.prod(self.shape)

    @property
    def spacing(self) -> tuple[float, ...]:
        """Node spacing per axis (see the module docstring for the periodic convention)."""
        return tuple((b - a) / (n if p else n - 1)
                     for a, b, n, p in zip(self.lo, self.hi, self.shape, self.periodic))

    def axis(self, i: int, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
        """Node coordinates of axis ``i``, shape ``(shape[i],)``."""
        n, a = self.shape[i], self.lo[i]
        return a + self.spacing[i] * torch.arange(n, dtype=dtype, device=device)

    def axes(self, dtype: torch.dtype = torch.float64, device=None) -> list[torch.Tensor]:
        """All axes' node coordinates."""
        return [self.axis(i, dtype, device) for i in range(self.ndim)]

    def axis_view(self, i: int, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
        """Axis ``i`` shaped ``(1, .., shape[i], .., 1)`` so that it broadcasts against the grid."""
        view = [1] * self.ndim
        view[i] = self.shape[i]
        return self.axis(i, dtype, device).reshape(view)

    def bracket(self, i: int, coords: torch.Tensor):
        """The cell of coordinates ``coords`` (any shape, grid units) along axis ``i``: lower and
        upper node index (int64) and the weight t ∈ [0, 1] of the upper one. Periodic axes wrap;
        on the others coordinates are clamped to the axis (constant extrapolation)."""
        n, h, lo = self.shape[i], self.spacing[i], self.lo[i]
        s = (coords - lo) / h
        if self.periodic[i]:
            s = torch.remainder(s, n)
            i0 = torch.floor(s).clamp_(0, n - 1)
            t = s - i0
            i0 = i0.long()
            return i0, torch.remainder(i0 + 1, n), t
        s = s.clamp(0, n - 1)
        i0 = torch.floor(s).clamp_(0, n - 2)
        t = s - i0
        i0 = i0.long()
        return i0, i0 + 1, t

    def states(self, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
        """All node states as an ``(*shape, ndim)`` tensor (for tests and small grids only)."""
        return torch.stack(torch.meshgrid(*self.axes(dtype, device), indexing="ij"), dim=-1)

    def to_dict(self) -> dict:
        """JSON-serializable description."""
        return {"lo": list(self.lo), "hi": list(self.hi), "shape": list(self.shape),
                "periodic": list(self.periodic)}

    @classmethod
    def from_dict(cls, d: dict) -> "Grid":
        """Inverse of :meth:`to_dict`."""
        return cls(lo=d["lo"], hi=d["hi"], shape=d["shape"], periodic=d.get("periodic"))
