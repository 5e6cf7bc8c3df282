"""A network's value, its input gradient and the CLF decrease residual, by autograd.

Shared by the fit's losses and metrics (:mod:`ndclf.neural.fit`), its TensorBoard picture
(:mod:`ndclf.neural.fit_images`) and the checkpoint's figures (:mod:`ndclf.neural.checkpoint`),
so that none of them imports another for these. Shapes: states ``z`` ``(N, k)`` in the
subsystem's physical units; V ``(N,)``; ∇_z V ``(N, k)``.
"""

from __future__ import annotations

import torch
from torch import nn

Tensor = torch.Tensor


def value_and_input_grad(net: nn.Module, z: Tensor, create_graph: bool) -> tuple[Tensor, Tensor]:
    """V(z) ``(N,)`` and ∇_z V ``(N, k)`` by autograd (``create_graph`` to train through it)."""
    z = z.detach().requires_grad_(True)
    v = net(z)
    (g,) = torch.autograd.grad(v.sum(), z, create_graph=create_graph)
    return v, g


def decrease_residual(system, z: Tensor, v: Tensor, g: Tensor, gamma: float) -> Tensor:
    """min_u ∇V·f(z, u) + γV at each state ``(N,)`` (<= 0 means V can decay at rate γ, 1/s)."""
    return system.hamiltonian(z, g) + gamma * v
