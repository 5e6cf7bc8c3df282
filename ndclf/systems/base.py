"""Control-affine systems ẋ = f(x) + G(x) u with a box of controls, and their subsystem views.

Conventions used everywhere in ndclf:

* states are tensors of shape ``(..., n)``, controls ``(..., m)``; any leading batch shape;
* ``drift(x)`` returns ``(..., n)``, ``control_matrix(x)`` returns ``(..., n, m)``;
* the control set is the box ``[control_lo, control_hi]`` (one bound per control);
* the goal is a state (default the origin); angles are marked in ``periodic`` and wrap to
  ``[state_lo, state_hi)`` of that axis.

The same object is used by the grid solver (through :meth:`ControlAffineSystem.subsystem`), by the
networks' decrease loss and by the RL environments, so that there is one model of each system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import torch

from ndclf.systems.box import Box

Tensor = torch.Tensor
VectorField = Callable[[Tensor], Tensor]


def _as_float_list(name: str, values, length: int) -> list[float]:
    try:
        out = [float(v) for v in values]
    except TypeError as exc:
        raise TypeError(f"{name} must be a sequence of {length} numbers, got {values!r}") from exc
    if len(out) != length:
        raise ValueError(f"{name} must have {length} entries (one per dimension), got {len(out)}")
    if any(math.isnan(v) for v in out):
        raise ValueError(f"{name} must not contain NaN, got {out}")
    return out


def _check_dims(state_dim, control_dim) -> None:
    """ValueError unless both dimensions are positive integers (n states, m controls)."""
    for name, value in (("state_dim", state_dim), ("control_dim", control_dim)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class SubsystemSpec:
    """One group of a decomposition: which full-state indices and which controls it uses.

    Attributes:
        name: short identifier, used for file names (``"x1_theta"``).
        states: sorted indices into the full state.
        controls: sorted indices into the full control vector that act on these states.
    """

    name: str
    states: tuple[int, ...]
    controls: tuple[int, ...]


class ControlAffineSystem:
    """ẋ = f(x) + G(x) u, u in the box [control_lo, control_hi].

    Args:
        state_dim: n, number of states.
        control_dim: m, number of controls.
        drift: f, maps ``(..., n) -> (..., n)``.
        control_matrix: G, maps ``(..., n) -> (..., n, m)``.
        control_lo, control_hi: bounds of each control (length m, lo <= hi).
        name: identifier of the system (``"dubins"``).
        state_names, control_names: labels for reports and logs.
        state_lo, state_hi: the state box used for grids, sampling and environment bounds
            (optional; length n). Periodic axes wrap to ``[lo, hi)``.
        periodic: which state axes are angles (length n, default none).
        goal: the goal state (length n, default the origin).
        decomposition: the declared subsystems (``SubsystemSpec`` list, optional).
        constant_control_matrix: a promise that G does not depend on x (the drone, the Dubins
            car), which lets integrators evaluate G u once per step instead of once per stage.
    """

    def __init__(
        self,
        state_dim: int,
        control_dim: int,
        drift: VectorField,
        control_matrix: VectorField,
        control_lo: Sequence[float],
        control_hi: Sequence[float],
        *,
        name: str = "system",
        state_names: Optional[Sequence[str]] = None,
        control_names: Optional[Sequence[str]] = None,
        state_lo: Optional[Sequence[float]] = None,
        state_hi: Optional[Sequence[float]] = None,
        periodic: Optional[Sequence[bool]] = None,
        goal: Optional[Sequence[float]] = None,
        decomposition: Optional[Sequence[SubsystemSpec]] = None,
        constant_control_matrix: bool = False,
    ):
        _check_dims(state_dim, control_dim)
        if not callable(drift):
            raise TypeError("drift must be a callable (..., n) -> (..., n)")
        if not callable(control_matrix):
            raise TypeError("control_matrix must be a callable (..., n) -> (..., n, m)")
        self.state_dim = state_dim
        self.control_dim = control_dim
        self._drift = drift
        self._control_matrix = control_matrix
        lo = _as_float_list("control_lo", control_lo, control_dim)
        hi = _as_float_list("control_hi", control_hi, control_dim)
        for j, (a, b) in enumerate(zip(lo, hi)):
            if a > b:
                raise ValueError(f"control_lo[{j}] = {a} must be <= control_hi[{j}] = {b}")
        self.control_lo = torch.tensor(lo, dtype=torch.float64)
        self.control_hi = torch.tensor(hi, dtype=torch.float64)
        self.name = str(name)
        self.state_names = tuple(state_names) if state_names is not None else tuple(
            f"x{i}" for i in range(state_dim))
        self.control_names = tuple(control_names) if control_names is not None else tuple(
            f"u{j}" for j in range(control_dim))
        if len(self.state_names) != state_dim:
            raise ValueError(
                f"state_names must have {state_dim} entries, got {len(self.state_names)}")
        if len(self.control_names) != control_dim:
            raise ValueError(
                f"control_names must have {control_dim} entries, got {len(self.control_names)}")
        self.state_lo = None if state_lo is None else torch.tensor(
            _as_float_list("state_lo", state_lo, state_dim), dtype=torch.float64)
        self.state_hi = None if state_hi is None else torch.tensor(
            _as_float_list("state_hi", state_hi, state_dim), dtype=torch.float64)
        if self.state_lo is not None and self.state_hi is not None:
            bad = (self.state_lo >= self.state_hi).nonzero().flatten().tolist()
            if bad:
                i = bad[0]
                raise ValueError(f"state_lo[{i}] = {self.state_lo[i].item()} must be < "
                                 f"state_hi[{i}] = {self.state_hi[i].item()}")
        self.periodic = tuple(bool(p) for p in periodic) if periodic is not None else (
            False,) * state_dim
        if len(self.periodic) != state_dim:
            raise ValueError(f"periodic must have {state_dim} entries, got {len(self.periodic)}")
        self.goal = torch.tensor(
            _as_float_list("goal", goal, state_dim) if goal is not None else [0.0] * state_dim,
            dtype=torch.float64)
        self.decomposition = tuple(decomposition) if decomposition is not None else ()
        self.constant_control_matrix = bool(constant_control_matrix)
        for spec in self.decomposition:
            for i in spec.states:
                if not 0 <= i < state_dim:
                    raise ValueError(f"subsystem {spec.name!r}: state index {i} out of range "
                                     f"0..{state_dim - 1}")
            for j in spec.controls:
                if not 0 <= j < control_dim:
                    raise ValueError(f"subsystem {spec.name!r}: control index {j} out of range "
                                     f"0..{control_dim - 1}")

    # ------------------------------------------------------------------ dynamics
    def _check_state(self, x: Tensor) -> None:
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"state must be a torch.Tensor, got {type(x).__name__}")
        if x.shape[-1:] != (self.state_dim,):
            raise ValueError(f"{self.name}: state must have shape (..., {self.state_dim}), "
                             f"got {tuple(x.shape)}")

    def drift(self, x: Tensor) -> Tensor:
        """f(x): ``(..., n) -> (..., n)``; raises ValueError if the callable returns another
        shape."""
        self._check_state(x)
        out = self._drift(x)
        if not isinstance(out, torch.Tensor) or out.shape != x.shape:
            shape = tuple(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
            raise ValueError(f"{self.name}: drift must return shape {tuple(x.shape)} for a state "
                             f"of that shape, got {shape}")
        return out

    def control_matrix(self, x: Tensor) -> Tensor:
        """G(x): ``(..., n) -> (..., n, m)``; raises ValueError on a wrong returned shape."""
        self._check_state(x)
        out = self._control_matrix(x)
        want = (*x.shape, self.control_dim)
        if not isinstance(out, torch.Tensor) or tuple(out.shape) != want:
            shape = tuple(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
            raise ValueError(f"{self.name}: control_matrix must return shape {want}, got {shape}")
        return out

    def dynamics(self, x: Tensor, u: Tensor) -> Tensor:
        """ẋ = f(x) + G(x) u for states ``(..., n)`` and controls ``(..., m)`` (not clipped)."""
        if u.shape[-1:] != (self.control_dim,):
            raise ValueError(f"{self.name}: control must have shape (..., {self.control_dim}), "
                             f"got {tuple(u.shape)}")
        G = self.control_matrix(x)
        return self.drift(x) + (G @ u.to(G.dtype).unsqueeze(-1)).squeeze(-1)

    __call__ = dynamics

    def control_bounds(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """Control bounds as tensors on the device and dtype of ``like``."""
        return (self.control_lo.to(like.device, like.dtype),
                self.control_hi.to(like.device, like.dtype))

    def control_box(self, like: Tensor) -> Box:
        """The control box (centre, half-width) on the device and dtype of ``like``."""
        return Box.from_bounds(*self.control_bounds(like))

    def clip_control(self, u: Tensor) -> Tensor:
        """Project controls onto the box."""
        lo, hi = self.control_bounds(u)
        return torch.maximum(torch.minimum(u, hi), lo)

    def optimal_control(self, x: Tensor, p: Tensor) -> Tensor:
        """argmin over the box of p·G(x)u: bang-bang per component (centre where p·G = 0).

        Args:
            x: states ``(..., n)``; p: costates (value gradients) ``(..., n)``.
        Returns:
            controls ``(..., m)``.
        """
        pG = (p.unsqueeze(-1) * self.control_matrix(x)).sum(-2)
        box = self.control_box(pG)
        return box.centre - box.half_width * torch.sign(pG)

    def hamiltonian(self, x: Tensor, p: Tensor) -> Tensor:
        """min over the control box of p·(f(x) + G(x)u), ``(...,)``.

        Uses min_u p·G u = Σ_j (c_j (pG)_j − r_j |(pG)_j|) with the control box's centre c and
        half-width r (:class:`~ndclf.systems.box.Box`).
        """
        pG = (p.unsqueeze(-1) * self.control_matrix(x)).sum(-2)
        box = self.control_box(pG)
        return (p * self.drift(x)).sum(-1) + (box.centre * pG - box.half_width * pG.abs()).sum(-1)

    def wrap(self, x: Tensor) -> Tensor:
        """Wrap periodic state components into ``[state_lo, state_hi)`` (no-op without bounds)."""
        if not any(self.periodic):
            return x
        if self.state_lo is None or self.state_hi is None:
            raise ValueError(f"{self.name}: wrapping periodic axes needs state_lo and state_hi")
        out = x.clone()
        for i, per in enumerate(self.periodic):
            if per:
                lo, hi = float(self.state_lo[i]), float(self.state_hi[i])
                out[..., i] = torch.remainder(x[..., i] - lo, hi - lo) + lo
        return out

    # ------------------------------------------------------------------ subsystems
    def subsystem_spec(self, name: str) -> SubsystemSpec:
        """The declared subsystem called ``name``; raises KeyError listing the known names."""
        for spec in self.decomposition:
            if spec.name == name:
                return spec
        known = ", ".join(s.name for s in self.decomposition) or "(none declared)"
        raise KeyError(f"{self.name} has no subsystem {name!r}; known subsystems: {known}")

    def subsystem(self, states: Sequence[int] | str, controls: Optional[Sequence[int]] = None,
                  name: Optional[str] = None) -> "ControlAffineSystem":
        """The subsystem on the state indices ``states`` as a system of its own.

        The subsystem's dynamics are the full dynamics evaluated at the full state whose entries
        outside ``states`` equal the goal; for a self-contained group (see
        :func:`ndclf.systems.check_decomposition`) that choice does not matter.

        Args:
            states: full-state indices (sorted on use) or the name of a declared subsystem.
            controls: full-control indices that act on the subsystem; default: those declared, or
                all controls whose column of G is not identically zero on the group (sampled).
            name: name of the new system (default ``"<system>/<group>"``).
        """
        if isinstance(states, str):
            spec = self.subsystem_spec(states)
            states, controls = spec.states, spec.controls if controls is None else controls
            name = name or f"{self.name}/{spec.name}"
        idx = tuple(sorted(int(i) for i in states))
        if not idx or len(set(idx)) != len(idx) or not all(0 <= i < self.state_dim for i in idx):
            raise ValueError(f"subsystem states must be distinct indices "
                             f"in 0..{self.state_dim - 1}, got {list(states)}")
        if controls is None:
            controls = self._used_controls(idx)
        cidx = tuple(sorted(int(j) for j in controls))
        if not cidx or not all(0 <= j < self.control_dim for j in cidx):
            raise ValueError(f"subsystem controls must be indices in 0..{self.control_dim - 1}, "
                             f"got {list(controls)}")
        full = self
        index = torch.tensor(idx)
        cindex = torch.tensor(cidx)

        def embed(z: Tensor) -> Tensor:
            x = full.goal.to(z.device, z.dtype).expand(*z.shape[:-1], full.state_dim).clone()
            x[..., index.to(z.device)] = z
            return x

        def sub_drift(z: Tensor) -> Tensor:
            return full.drift(embed(z))[..., index.to(z.device)]

        def sub_control_matrix(z: Tensor) -> Tensor:
            G = full.control_matrix(embed(z))
            return G[..., index.to(z.device), :][..., cindex.to(z.device)]

        def pick(t: Optional[Tensor]):
            return None if t is None else t[list(idx)].tolist()

        return ControlAffineSystem(
            state_dim=len(idx), control_dim=len(cidx), drift=sub_drift,
            control_matrix=sub_control_matrix,
            control_lo=self.control_lo[list(cidx)].tolist(),
            control_hi=self.control_hi[list(cidx)].tolist(),
            name=name or f"{self.name}/{'_'.join(self.state_names[i] for i in idx)}",
            state_names=[self.state_names[i] for i in idx],
            control_names=[self.control_names[j] for j in cidx],
            state_lo=pick(self.state_lo), state_hi=pick(self.state_hi),
            periodic=[self.periodic[i] for i in idx], goal=self.goal[list(idx)].tolist(),
            constant_control_matrix=self.constant_control_matrix)

    def _used_controls(self, idx: tuple[int, ...], samples: int = 64) -> tuple[int, ...]:
        x = self.sample_states(samples, generator=torch.Generator().manual_seed(0))
        G = self.control_matrix(x)[:, list(idx), :]
        used = (G.abs().amax(dim=(0, 1)) > 0).nonzero().flatten().tolist()
        return tuple(used) if used else tuple(range(self.control_dim))

    def sample_states(self, count: int, generator: Optional[torch.Generator] = None,
                      dtype: torch.dtype = torch.float64) -> Tensor:
        """``count`` states uniform in the state box (``[-1, 1]^n`` around the goal if unset)."""
        lo = self.state_lo if self.state_lo is not None else self.goal - 1.0
        hi = self.state_hi if self.state_hi is not None else self.goal + 1.0
        r = torch.rand(count, self.state_dim, generator=generator, dtype=torch.float64)
        return (lo + r * (hi - lo)).to(dtype)

    def project(self, x: Tensor, states: Sequence[int] | str) -> Tensor:
        """Full states ``(..., n)`` -> subsystem states ``(..., k)`` (index group or declared
        name)."""
        self._check_state(x)
        idx = self.subsystem_spec(states).states if isinstance(states, str) else tuple(states)
        return x[..., list(idx)]

    def __repr__(self) -> str:
        return (f"ControlAffineSystem(name={self.name!r}, state_dim={self.state_dim}, "
                f"control_dim={self.control_dim})")


def project(x: Tensor, states: Sequence[int]) -> Tensor:
    """Full states ``(..., n)`` -> the components ``states`` ``(..., k)``."""
    return x[..., list(states)]


class FiniteControlSystem:
    """General dynamics ẋ = f(x, u) with a finite set of controls (the fallback for non-affine f).

    Args:
        state_dim: n. control_dim: m.
        dynamics: f, maps states ``(..., n)`` and controls ``(..., m)`` to ``(..., n)``.
        controls: the admissible controls, a ``(K, m)`` array-like; min over u is over these rows.
        Other keyword arguments as for :class:`ControlAffineSystem`.
    """

    def __init__(self, state_dim: int, control_dim: int,
                 dynamics: Callable[[Tensor, Tensor], Tensor],
                 controls, *, name: str = "system", state_names=None, state_lo=None, state_hi=None,
                 periodic=None, goal=None):
        _check_dims(state_dim, control_dim)
        if not callable(dynamics):
            raise TypeError("dynamics must be a callable (x (..., n), u (..., m)) -> (..., n)")
        U = torch.as_tensor(controls, dtype=torch.float64)
        if U.ndim != 2 or U.shape[1] != control_dim or U.shape[0] < 1:
            raise ValueError(f"controls must have shape (K, {control_dim}) with K >= 1, "
                             f"got {tuple(U.shape)}")
        self.state_dim, self.control_dim = state_dim, control_dim
        self._dynamics = dynamics
        self.controls = U
        self.name = str(name)
        self.state_names = tuple(state_names) if state_names is not None else tuple(
            f"x{i}" for i in range(state_dim))
        self.state_lo = None if state_lo is None else torch.tensor(
            _as_float_list("state_lo", state_lo, state_dim), dtype=torch.float64)
        self.state_hi = None if state_hi is None else torch.tensor(
            _as_float_list("state_hi", state_hi, state_dim), dtype=torch.float64)
        self.periodic = tuple(bool(p) for p in periodic) if periodic is not None else (
            False,) * state_dim
        self.goal = torch.tensor(
            _as_float_list("goal", goal, state_dim) if goal is not None else [0.0] * state_dim,
            dtype=torch.float64)

    def dynamics(self, x: Tensor, u: Tensor) -> Tensor:
        """f(x, u) for states ``(..., n)`` and controls ``(..., m)``; checks the returned shape."""
        out = self._dynamics(x, u)
        if not isinstance(out, torch.Tensor) or out.shape[-1:] != (self.state_dim,):
            shape = tuple(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
            raise ValueError(f"{self.name}: dynamics must return shape (..., {self.state_dim}), "
                             f"got {shape}")
        return out

    __call__ = dynamics

    def hamiltonian(self, x: Tensor, p: Tensor) -> Tensor:
        """min over the K controls of p·f(x, u), ``(...,)``."""
        best = None
        for u in self.controls.to(x.device, x.dtype):
            h = (p * self.dynamics(x, u.expand(*x.shape[:-1], self.control_dim))).sum(-1)
            best = h if best is None else torch.minimum(best, h)
        return best

    def optimal_control(self, x: Tensor, p: Tensor) -> Tensor:
        """The row of ``controls`` minimizing p·f(x, u), ``(..., m)``."""
        U = self.controls.to(x.device, x.dtype)
        hs = torch.stack([(p * self.dynamics(x, u.expand(*x.shape[:-1], self.control_dim))).sum(-1)
                          for u in U], dim=-1)
        return U[hs.argmin(-1)]
