"""The result of a grid solve: values on a :class:`Grid` plus metadata, with interpolation.

Interpolation rule (value and gradient), for a batch of states ``x`` of shape ``(batch, k)``:

* periodic axes are wrapped into ``[lo, hi)`` (the node at ``hi`` is the node at ``lo``);
* non-periodic axes are **clamped** to ``[lo, hi]``: a state outside the box gets the value and the
  gradient at its nearest point of the box (the projection), so results stay finite and bounded;
* the value is the multilinear interpolant of the node values;
* the gradient is the multilinear interpolant of *node gradients* (second-order central
  differences inside, second-order one-sided at non-periodic ends, wrapped on periodic axes). It is
  continuous, unlike the derivative of the multilinear interpolant, which jumps at every cell face.

Save format: one ``torch.save`` file holding ``{"values": tensor, "metadata": json string}``, loaded
with ``weights_only=True``.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Optional

import torch

from ndclf.files import atomic_write
from ndclf.grid_solver.clf_check import clf_check_fraction
from ndclf.grid_solver.gradient import node_gradient  # noqa: F401 - re-exported
from ndclf.grid_solver.grid import Grid

Tensor = torch.Tensor
FORMAT_VERSION = 1


def _cell_coordinates(x: Tensor, grid: Grid) -> tuple[list[Tensor], list[Tensor], list[Tensor]]:
    """Per axis: lower node index, upper node index and fraction t in [0, 1] of each state."""
    lower, upper, frac = [], [], []
    for i in range(grid.ndim):
        i0, i1, t = grid.bracket(i, x[:, i])
        lower.append(i0)
        upper.append(i1)
        frac.append(t)
    return lower, upper, frac


def interpolate(fields: Tensor, grid: Grid, x: Tensor) -> Tensor:
    """Multilinear interpolation of node fields at states.

    Args:
        fields: ``(c, *grid.shape)`` node values of c fields.
        grid: the grid.
        x: states ``(batch, ndim)`` in the grid's units and dtype.
    Returns:
        ``(c, batch)`` interpolated fields (see the module docstring for the off-grid rule).
    """
    c = fields.shape[0]
    flat = fields.reshape(c, -1)
    lower, upper, frac = _cell_coordinates(x, grid)
    strides = [math.prod(grid.shape[i + 1:]) for i in range(grid.ndim)]
    # All 2^k cell corners at once, (corners, batch): corner j has bit i set when it takes the
    # upper node on axis i. Indices and weights are built axis by axis in the same order, and the
    # corners summed one by one, so the result is bit-identical to a corner-by-corner loop.
    index = torch.zeros(1, x.shape[0], dtype=lower[0].dtype, device=x.device)
    weight = torch.ones(1, x.shape[0], dtype=frac[0].dtype, device=x.device)
    for i in range(grid.ndim):
        index = torch.cat([index + lower[i] * strides[i], index + upper[i] * strides[i]])
        weight = torch.cat([weight * (1 - frac[i]), weight * frac[i]])
    terms = weight * flat[:, index]                     # (c, corners, batch)
    out = torch.zeros(c, x.shape[0], dtype=fields.dtype, device=fields.device)
    for corner in range(terms.shape[1]):
        out += terms[:, corner]
    return out


class ValueGrid:
    """A value function sampled on a grid, with solve metadata.

    Attributes:
        values: tensor of ``grid.shape`` (the CLVF V at each node; diverged cells hold values at or
            above ``divergence_threshold``).
        grid: the :class:`Grid`.
        gamma: decay rate γ in 1/s the values were solved for.
        converged: whether max |ΔV|/dt fell below the tolerance.
        residual: final max |ΔV|/dt over the non-diverged cells.
        iterations: time steps taken.
        wall_time: seconds the solve took.
        scis_level: minimum m of the γ = 0 value (None if that pass was not run).
        settings: the solver settings used, as a dict.
        system_name: name of the (sub)system solved.
        divergence_threshold: the threshold above which cells were frozen (None if unknown).
        extras: further JSON-serializable facts about the solve (marched time, diverged fraction…).
    """

    def __init__(self, values: Tensor, grid: Grid, *, gamma: float = 0.0, converged: bool = False,
                 residual: float = math.nan, iterations: int = 0, wall_time: float = 0.0,
                 scis_level: Optional[float] = None, settings: Optional[dict] = None,
                 system_name: str = "", divergence_threshold: Optional[float] = None,
                 extras: Optional[dict] = None):
        if not isinstance(grid, Grid):
            raise TypeError(f"grid must be an ndclf.grid_solver.Grid, got {type(grid).__name__}")
        if not isinstance(values, torch.Tensor) or tuple(values.shape) != grid.shape:
            shape = (tuple(values.shape) if isinstance(values, torch.Tensor)
                     else type(values).__name__)
            raise ValueError(f"values must be a tensor of the grid shape {grid.shape}, got {shape}")
        if not values.is_floating_point():
            raise ValueError(f"values must be floating point, got {values.dtype}")
        self.values = values
        self.grid = grid
        self.gamma = float(gamma)
        self.converged = bool(converged)
        self.residual = float(residual)
        self.iterations = int(iterations)
        self.wall_time = float(wall_time)
        self.scis_level = None if scis_level is None else float(scis_level)
        self.settings = dict(settings or {})
        self.system_name = str(system_name)
        self.divergence_threshold = (None if divergence_threshold is None
                                     else float(divergence_threshold))
        self.extras = dict(extras or {})
        self._grad_cache: Optional[Tensor] = None
        self._fields_cache: Optional[tuple[Tensor, Tensor]] = None

    # ------------------------------------------------------------------ evaluation
    @property
    def ndim(self) -> int:
        """Number of state dimensions k of the grid."""
        return self.grid.ndim

    def _check(self, x: Tensor) -> Tensor:
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"states must be a torch.Tensor, got {type(x).__name__}")
        if x.ndim != 2 or x.shape[1] != self.ndim:
            raise ValueError(f"states must have shape (batch, {self.ndim}), got {tuple(x.shape)}")
        return x.to(self.values.device, self.values.dtype)

    def node_gradients(self) -> Tensor:
        """Node gradients ``(k, *grid.shape)`` (computed once and cached)."""
        if self._grad_cache is None or self._grad_cache.device != self.values.device \
                or self._grad_cache.dtype != self.values.dtype:
            self._grad_cache = node_gradient(self.values, self.grid)
        return self._grad_cache

    def __call__(self, x: Tensor) -> Tensor:
        """V at states ``x`` ``(batch, k)`` -> ``(batch,)`` (dtype and device of ``x``)."""
        xv = self._check(x)
        return interpolate(self.values.unsqueeze(0), self.grid, xv)[0].to(x.device, x.dtype)

    def grad(self, x: Tensor) -> Tensor:
        """∇V at states ``x`` ``(batch, k)`` -> ``(batch, k)`` (interpolated node gradients)."""
        xv = self._check(x)
        return interpolate(self.node_gradients(), self.grid, xv).T.to(x.device, x.dtype)

    def value_and_grad(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(V(x), ∇V(x))`` with shapes ``(batch,)`` and ``(batch, k)`` in one interpolation."""
        xv = self._check(x)
        grads = self.node_gradients()
        if self._fields_cache is None or self._fields_cache[1] is not grads:
            # values and gradients stacked once, not per call (a 4D grid is megabytes to copy)
            self._fields_cache = (torch.cat([self.values.unsqueeze(0), grads]), grads)
        out = interpolate(self._fields_cache[0], self.grid, xv).to(x.device, x.dtype)
        return out[0], out[1:].T.contiguous()

    def to(self, device=None, dtype: Optional[torch.dtype] = None) -> "ValueGrid":
        """Move the values to another device and/or dtype (in place); returns self."""
        self.values = self.values.to(device=device, dtype=dtype)
        self._grad_cache = self._fields_cache = None
        return self

    @property
    def min_value(self) -> float:
        """Smallest node value."""
        return float(self.values.min())

    def diverged_mask(self) -> Tensor:
        """Boolean tensor of ``grid.shape``: cells at or above the divergence threshold."""
        if self.divergence_threshold is None:
            return torch.zeros(self.grid.shape, dtype=torch.bool, device=self.values.device)
        return self.values >= self.divergence_threshold

    def clf_check(self, system, tol: float = 1e-3) -> float:
        """Fraction of interior, non-diverged cells where min_u ∇V·f + γV <= tol.

        See :func:`ndclf.grid_solver.clf_check.clf_check_fraction` (``system`` must be the system
        the grid was solved for; ``tol`` is in units of V per second).
        """
        return clf_check_fraction(self, system, tol=tol)["fraction"]

    # ------------------------------------------------------------------ persistence
    def metadata(self) -> dict:
        """JSON-serializable description of everything but the values."""
        return {"format_version": FORMAT_VERSION, "grid": self.grid.to_dict(), "gamma": self.gamma,
                "converged": self.converged, "residual": self.residual,
                "iterations": self.iterations, "wall_time": self.wall_time,
                "scis_level": self.scis_level, "settings": self.settings,
                "system_name": self.system_name,
                "divergence_threshold": self.divergence_threshold, "extras": self.extras}

    def save(self, path: str | os.PathLike) -> None:
        """Write values and metadata to ``path`` atomically (temp file then ``os.replace``)."""
        meta = json.dumps(self.metadata(), allow_nan=True)
        payload = {"values": self.values.detach().cpu().contiguous(), "metadata": meta}
        atomic_write(path, lambda tmp: torch.save(payload, tmp))

    @classmethod
    def load(cls, path: str | os.PathLike, map_location: Any = "cpu") -> "ValueGrid":
        """Read a file written by :meth:`save` (``torch.load(..., weights_only=True)``)."""
        data = torch.load(path, map_location=map_location, weights_only=True)
        if not isinstance(data, dict) or "values" not in data or "metadata" not in data:
            raise ValueError(f"{path}: not a ValueGrid file (expected keys 'values', 'metadata')")
        meta = json.loads(data["metadata"])
        version = meta.get("format_version")
        if version != FORMAT_VERSION:
            raise ValueError(f"{path}: unsupported ValueGrid format_version {version!r} "
                             f"(this version reads {FORMAT_VERSION})")
        return cls(data["values"], Grid.from_dict(meta["grid"]), gamma=meta["gamma"],
                   converged=meta["converged"], residual=meta["residual"],
                   iterations=meta["iterations"], wall_time=meta["wall_time"],
                   scis_level=meta["scis_level"], settings=meta["settings"],
                   system_name=meta["system_name"],
                   divergence_threshold=meta["divergence_threshold"], extras=meta["extras"])

    def __repr__(self) -> str:
        return (f"ValueGrid(system={self.system_name!r}, shape={self.grid.shape}, "
                f"gamma={self.gamma}, converged={self.converged}, residual={self.residual:.3g}, "
                f"iterations={self.iterations})")
