"""The control box as centre and half-width: the one place they are computed.

A box ``[lo, hi]`` (one interval per control, lo <= hi) is ``{u : |u − c| <= r}`` with centre
c = (lo + hi)/2 and half-width r = (hi − lo)/2, both in the controls' units. Every user of the
control box (the optimal control and Hamiltonian of :class:`~ndclf.systems.ControlAffineSystem`,
the grid solver's dynamics, the tasks' and envs' action maps) takes c and r from :class:`Box`, so
they are the same float operations everywhere (``0.5 * (lo + hi)``, ``0.5 * (hi − lo)``, in the
dtype of ``lo`` and ``hi``: convert the bounds first, then build the box).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

Tensor = torch.Tensor


@dataclass(frozen=True, eq=False)
class Box:
    """An axis-aligned box by centre and half-width, tensors of shape ``(m,)`` (same dtype and
    device). Build it with :meth:`from_bounds`."""

    centre: Tensor
    half_width: Tensor

    @classmethod
    def from_bounds(cls, lo: Tensor, hi: Tensor) -> Box:
        """The box ``[lo, hi]`` (``(m,)`` each): centre ``0.5 * (lo + hi)``, half-width
        ``0.5 * (hi - lo)``."""
        return cls(0.5 * (lo + hi), 0.5 * (hi - lo))

    def from_unit(self, a: Tensor) -> Tensor:
        """The affine map of ``[-1, 1]^m`` onto the box, ``c + r·a``, ``(..., m)`` (``a`` is not
        clipped here: a ∈ [-1, 1] gives a point of the box)."""
        return self.centre + self.half_width * a

    def to_unit(self, u: Tensor) -> Tensor:
        """The inverse of :meth:`from_unit`, ``(u − c) / r``, ``(..., m)`` (inf/nan where a
        control's interval is a single point, r = 0)."""
        return (u - self.centre) / self.half_width
