"""The subsystem CLVF network: nonnegative by construction, exactly zero at its anchor.

Structure, for subsystem states ``z`` of shape ``(batch, k)``:

    f(z)  = features: a non-angle state becomes (z − centre)/half_range ∈ [−1, 1] on the grid box;
            an angle (periodic) state becomes (sin ωz, cos ωz) with ω = 2π / period;
    φ(f)  = an MLP f -> R^q;
    r(z)  = mean_q (φ(f(z)) − φ(f(z*)))² + ε · Σ_{non-angle j} (f_j(z) − f_j(z*))² + δ²;
    V(z)  = scale · (√r(z) − δ).

So V >= 0 everywhere and V(z*) = 0 exactly, for any weights. It is a (smoothed) *norm* of
φ(f) − φ(f*), not its square: a CLVF built on g = ‖z‖ is cone-shaped at its zero set
(V = |x| near the goal for ẋ = u), which a square (quadratic at every zero) cannot match in value
or gradient; δ (small, in units of the scale) rounds the cone's tip so that V is smooth.

The anchor z* is the goal when the grid value there is (numerically) zero, and otherwise the
grid's minimizing node: the constant-speed Dubins car's (x₁, θ) CLVF is zero on x₁ = 0, θ = ±π/2
but not at the goal heading θ = 0, so a structure forcing V(goal) = 0 would contradict the grid.
Zeros elsewhere are allowed (φ may take the value φ(f*) again), and the floor ε acts only on
non-angle states, with a weight the fit caps at what the grid's values allow, so nothing forces
positivity where the grid says zero. ``scale`` is the grid's value range, so φ works at O(1).
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from torch import nn

Tensor = torch.Tensor

KIND_LINEAR, KIND_SIN, KIND_COS = 0, 1, 2


def apply_features(z: Tensor, kind: Tensor, a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """Feature slots and their derivatives with respect to the state they read.

    Slot j reads one state value ``z[..., j]`` (already gathered) and computes
    ``a_j z + b_j`` (kind 0), ``sin(a_j z + b_j)`` (kind 1) or ``cos(a_j z + b_j)`` (kind 2).
    A padding slot is kind 0 with a = b = 0.

    Args:
        z: gathered states ``(..., F)``; kind, a, b: ``(F,)`` or broadcastable to ``z``.
    Returns:
        ``(f, df/dz)``, both shaped like ``z``.
    """
    arg = a * z + b
    s, c = torch.sin(arg), torch.cos(arg)
    is_sin, is_cos = kind == KIND_SIN, kind == KIND_COS
    f = torch.where(is_sin, s, torch.where(is_cos, c, arg))
    df = torch.where(is_sin, a * c, torch.where(is_cos, -a * s, a.expand_as(arg)))
    return f, df


def feature_plan(lo: Sequence[float], hi: Sequence[float], periodic: Sequence[bool]
                 ) -> dict[str, list]:
    """The feature slots of a subsystem box: which state each reads, its kind and coefficients.

    Returns a dict of lists ``state`` (index into z), ``kind``, ``a``, ``b``, ``floor`` (1.0 on
    non-angle slots, where the quadratic floor acts). Non-angle: a = 1/half_range,
    b = −centre/half_range. Angle: a = 2π/(hi − lo), b = 0, one sin and one cos slot.
    """
    plan = {"state": [], "kind": [], "a": [], "b": [], "floor": []}
    for i, (l, h, p) in enumerate(zip(lo, hi, periodic)):
        if p:
            w = 2 * math.pi / (h - l)
            for kind in (KIND_SIN, KIND_COS):
                for key, val in (("state", i), ("kind", kind), ("a", w), ("b", 0.0),
                                 ("floor", 0.0)):
                    plan[key].append(val)
        else:
            half, centre = 0.5 * (h - l), 0.5 * (h + l)
            for key, val in (("state", i), ("kind", KIND_LINEAR), ("a", 1.0 / half),
                             ("b", -centre / half), ("floor", 1.0)):
                plan[key].append(val)
    return plan


def smoothed_norm(q: Tensor, delta: Tensor, scale: Tensor) -> Tensor:
    """scale·(√(q + δ²) − δ) for q >= 0, written as scale·q / (√(q + δ²) + δ) so that it is
    exactly 0 where q = 0 and never negative through rounding."""
    return scale * q / (torch.sqrt(q + delta * delta) + delta)


def activation_and_derivative(name: str, pre: Tensor) -> tuple[Tensor, Tensor]:
    """``(σ(pre), σ'(pre))`` for the activations of :data:`ndclf.neural.settings.ACTIVATIONS`."""
    if name == "tanh":
        h = torch.tanh(pre)
        return h, 1 - h * h
    if name == "softplus":
        return nn.functional.softplus(pre), torch.sigmoid(pre)
    raise ValueError(f"activation must be 'tanh' or 'softplus', got {name!r}")


class SubsystemCLVF(nn.Module):
    """A nonnegative network V(z) for one subsystem's CLVF (structure in the module docstring).

    Args:
        lo, hi: the grid box of the subsystem states (length k; physical units).
        periodic: which states are angles (length k).
        anchor: z*, where V is exactly zero (length k; default the origin).
        scale: output scale in units of V (> 0), normally the grid's value range.
        hidden: hidden widths of φ. activation: ``"tanh"`` or ``"softplus"``.
        output_features: q, the width of φ's output.
        epsilon: weight ε >= 0 of the floor on non-angle normalized states.
        delta: δ > 0, the rounding of the cone tip (units of ``scale``).
        state_names: labels for the metadata.
        generator: seeds the initialization (default: torch's global generator).
    Call: ``V(z)`` for ``z`` ``(batch, k)`` returns ``(batch,)`` in the module's dtype,
    differentiable by autograd.
    """

    def __init__(self, lo: Sequence[float], hi: Sequence[float], periodic: Sequence[bool], *,
                 anchor: Sequence[float] | None = None, scale: float = 1.0,
                 hidden: Sequence[int] = (64, 64), activation: str = "tanh",
                 output_features: int = 8, epsilon: float = 0.0, delta: float = 1e-3,
                 state_names: Sequence[str] | None = None,
                 generator: torch.Generator | None = None):
        super().__init__()
        k = len(lo)
        if not (len(hi) == k and len(periodic) == k) or k < 1:
            raise ValueError(f"lo, hi and periodic must have the same length >= 1, got "
                             f"{len(lo)}, {len(hi)}, {len(periodic)}")
        if any(float(h) <= float(l) for l, h in zip(lo, hi)):
            raise ValueError(f"every lo must be < hi, got lo={list(lo)}, hi={list(hi)}")
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a finite number > 0, got {scale!r}")
        if not (math.isfinite(epsilon) and epsilon >= 0):
            raise ValueError(f"epsilon must be a finite number >= 0, got {epsilon!r}")
        if not (math.isfinite(delta) and delta > 0):
            raise ValueError(f"delta must be a finite number > 0, got {delta!r}")
        if activation not in ("tanh", "softplus"):
            raise ValueError(f"activation must be 'tanh' or 'softplus', got {activation!r}")
        self.lo = [float(v) for v in lo]
        self.hi = [float(v) for v in hi]
        self.periodic = [bool(p) for p in periodic]
        self.hidden = [int(h) for h in hidden]
        self.activation = activation
        self.output_features = int(output_features)
        self.state_names = (list(state_names) if state_names is not None
                            else [f"z{i}" for i in range(k)])
        plan = feature_plan(self.lo, self.hi, self.periodic)
        self.plan = plan
        self.register_buffer("slot_state", torch.tensor(plan["state"], dtype=torch.long))
        self.register_buffer("slot_kind", torch.tensor(plan["kind"], dtype=torch.long))
        self.register_buffer("slot_a", torch.tensor(plan["a"], dtype=torch.float32))
        self.register_buffer("slot_b", torch.tensor(plan["b"], dtype=torch.float32))
        self.register_buffer("slot_floor", torch.tensor(plan["floor"], dtype=torch.float32))
        anchor = [0.0] * k if anchor is None else [float(v) for v in anchor]
        if len(anchor) != k:
            raise ValueError(f"anchor must have {k} entries, got {len(anchor)}")
        self.register_buffer("anchor", torch.tensor(anchor, dtype=torch.float32))
        self.register_buffer("scale", torch.tensor(float(scale), dtype=torch.float32))
        self.register_buffer("epsilon", torch.tensor(float(epsilon), dtype=torch.float32))
        self.register_buffer("delta", torch.tensor(float(delta), dtype=torch.float32))
        widths = [len(plan["state"]), *self.hidden, self.output_features]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self._init_weights(generator)

    @property
    def state_dim(self) -> int:
        """k, the number of subsystem states."""
        return len(self.lo)

    @property
    def feature_dim(self) -> int:
        """F, the number of feature slots (angles count twice)."""
        return int(self.slot_state.numel())

    def _init_weights(self, generator):
        with torch.no_grad():
            for layer in self.layers:
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.uniform_(-bound, bound, generator=generator)

    def features(self, z: Tensor) -> Tensor:
        """f(z): ``(batch, k) -> (batch, F)``."""
        if z.ndim != 2 or z.shape[1] != self.state_dim:
            raise ValueError(
                f"states must have shape (batch, {self.state_dim}), got {tuple(z.shape)}")
        z = z.to(self.slot_a.dtype)[:, self.slot_state]
        return apply_features(z, self.slot_kind, self.slot_a, self.slot_b)[0]

    def phi(self, f: Tensor) -> Tensor:
        """φ(f): ``(batch, F) -> (batch, q)``."""
        h = f
        for layer in self.layers[:-1]:
            h = activation_and_derivative(self.activation, layer(h))[0]
        return self.layers[-1](h)

    def forward(self, z: Tensor) -> Tensor:
        """V(z) ``(batch,)`` for subsystem states ``z`` ``(batch, k)``."""
        f = self.features(z)
        f_star = self.features(self.anchor.unsqueeze(0))
        d = self.phi(f) - self.phi(f_star)
        floor = (self.slot_floor * (f - f_star) ** 2).sum(-1)
        return smoothed_norm((d * d).mean(-1) + self.epsilon * floor, self.delta, self.scale)

    def architecture(self) -> dict:
        """JSON-serializable description, enough to rebuild the module (without weights)."""
        return {"lo": self.lo, "hi": self.hi, "periodic": self.periodic,
                "anchor": self.anchor.tolist(), "scale": float(self.scale),
                "epsilon": float(self.epsilon), "delta": float(self.delta), "hidden": self.hidden,
                "activation": self.activation, "output_features": self.output_features,
                "state_names": self.state_names}

    @classmethod
    def from_architecture(cls, arch: dict) -> "SubsystemCLVF":
        """Inverse of :meth:`architecture` (weights freshly initialized)."""
        return cls(arch["lo"], arch["hi"], arch["periodic"], anchor=arch["anchor"],
                   scale=arch["scale"], hidden=arch["hidden"], activation=arch["activation"],
                   output_features=arch["output_features"], epsilon=arch["epsilon"],
                   delta=arch.get("delta", 1e-3),
                   state_names=arch.get("state_names"))
