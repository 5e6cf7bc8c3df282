"""Decompositions read off the dynamics: check a declared one, report sharing, find the finest.

Everything here is computed from the dynamics alone, through the sparsity pattern of the Jacobians
∂f/∂x (n × n) and ∂f/∂u (n × m) sampled at random states of a box and random controls of the
control set. Entry (i, j) of the state pattern is set when ẋ_i depends on x_j at some sample (a
non-finite derivative counts as a dependence). Sampling cannot prove a zero, but a dependence that
vanishes at every one of a few hundred random points is structural for the smooth models here.

Definitions used throughout:

* a group of states S is *self-contained* when every ẋ_i, i ∈ S, depends only on states in S (and
  on controls): the subsystem on S then evolves on its own, whatever the other states do;
* the *closure* of state i is i together with every state its derivative depends on, transitively:
  the smallest self-contained group containing i;
* the *finest self-contained decomposition* is the set of closures that are not contained in
  another closure (the maximal ones). Every state lies in its own closure and so in one of the
  maximal ones, so they cover the state; each is the smallest self-contained group containing the
  state that generates it, so none can be split further. Non-maximal closures are dropped because
  a group that already contains them covers them. Maximal closures may overlap: those are the
  shared states (the Dubins car's heading).
* the *controls used* by a group are those u_j with ∂ẋ_i/∂u_j ≠ 0 for some i in the group (for a
  control-affine system: column j of G nonzero on the group's rows).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import torch

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem, SubsystemSpec

Group = Union[Sequence[int], SubsystemSpec]


@dataclass(frozen=True)
class DependencyPattern:
    """Sampled sparsity of the dynamics' Jacobians.

    Attributes:
        states: ``(n, n)`` bool, ``states[i, j]`` iff ẋ_i depends on x_j.
        controls: ``(n, m)`` bool, ``controls[i, j]`` iff ẋ_i depends on u_j.
    """

    states: torch.Tensor
    controls: torch.Tensor

    def state_deps(self, i: int) -> tuple[int, ...]:
        """Indices of the states ẋ_i depends on (sorted)."""
        return tuple(self.states[i].nonzero().flatten().tolist())

    def control_deps(self, rows: Sequence[int]) -> tuple[int, ...]:
        """Indices of the controls any of ẋ_rows depends on (sorted)."""
        if not rows:
            return ()
        return tuple(self.controls[list(rows)].any(0).nonzero().flatten().tolist())


@dataclass(frozen=True)
class DecompositionReport:
    """What :func:`check_decomposition` found for a self-contained decomposition.

    Attributes:
        groups: the state index groups, each sorted.
        controls: for each group, the sorted control indices it uses.
        shared_states: state index -> indices of the groups containing it (only states in >= 2).
        shared_controls: control index -> indices of the groups using it (only controls in >= 2).
        state_names, control_names: labels, for messages and reports.
    """

    groups: tuple[tuple[int, ...], ...]
    controls: tuple[tuple[int, ...], ...]
    shared_states: dict = field(default_factory=dict)
    shared_controls: dict = field(default_factory=dict)
    state_names: tuple[str, ...] = ()
    control_names: tuple[str, ...] = ()

    @property
    def decoupled(self) -> bool:
        """True when no state and no control is shared (the max of subsystem CLVFs is exact)."""
        return not self.shared_states and not self.shared_controls

    def summary(self) -> str:
        """One line per group plus the shared states and controls, for logs."""
        lines = []
        for k, (g, c) in enumerate(zip(self.groups, self.controls)):
            lines.append(f"group {k}: states ({', '.join(self.state_names[i] for i in g)}), "
                         f"controls ({', '.join(self.control_names[j] for j in c)})")
        shared = ", ".join(f"{self.state_names[i]} in groups {list(gs)}"
                           for i, gs in self.shared_states.items()) or "none"
        sharedc = ", ".join(f"{self.control_names[j]} in groups {list(gs)}"
                            for j, gs in self.shared_controls.items()) or "none"
        lines.append(f"shared states: {shared}; shared controls: {sharedc}")
        return "\n".join(lines)


def _box(system, lo, hi) -> tuple[torch.Tensor, torch.Tensor]:
    n = system.state_dim
    lo = system.state_lo if lo is None else lo
    hi = system.state_hi if hi is None else hi
    if lo is None or hi is None:
        raise ValueError(
            f"{system.name}: lo and hi are required (the system declares no state box)")
    lo_t = torch.as_tensor(lo, dtype=torch.float64).flatten()
    hi_t = torch.as_tensor(hi, dtype=torch.float64).flatten()
    for label, t in (("lo", lo_t), ("hi", hi_t)):
        if t.numel() != n:
            raise ValueError(f"{label} must have {n} entries (one per state of {system.name}), "
                             f"got {t.numel()}")
    bad = (~(lo_t < hi_t)).nonzero().flatten().tolist()
    if bad:
        i = bad[0]
        raise ValueError(f"lo[{i}] = {lo_t[i].item()} must be < hi[{i}] = {hi_t[i].item()} "
                         f"(state {system.state_names[i]!r})")
    return lo_t, hi_t


def _sample_controls(system, count: int, gen: torch.Generator) -> torch.Tensor:
    if isinstance(system, FiniteControlSystem):
        rows = torch.randint(system.controls.shape[0], (count,), generator=gen)
        return system.controls[rows].clone()
    lo, hi = system.control_lo, system.control_hi
    return lo + torch.rand(count, system.control_dim, generator=gen,
                           dtype=torch.float64) * (hi - lo)


def dependency_pattern(system: ControlAffineSystem | FiniteControlSystem, lo=None, hi=None, *,
                       samples: int = 256, seed: int = 0, tol: float = 1e-12) -> DependencyPattern:
    """Sparsity of ∂f/∂x and ∂f/∂u over ``samples`` random states of the box [lo, hi].

    Args:
        system: a :class:`ControlAffineSystem` (controls sampled uniformly in its box) or a
            :class:`FiniteControlSystem` (controls drawn from its finite set).
        lo, hi: the state box, length n each (default: the system's state box).
        samples: number of random (state, control) pairs; seed: their generator's seed.
        tol: a derivative counts as nonzero when its magnitude exceeds ``tol`` (or is not finite).
    """
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    lo_t, hi_t = _box(system, lo, hi)
    gen = torch.Generator().manual_seed(seed)
    x = lo_t + torch.rand(samples, system.state_dim, generator=gen,
                          dtype=torch.float64) * (hi_t - lo_t)
    u = _sample_controls(system, samples, gen)
    x.requires_grad_(True)
    u.requires_grad_(True)
    f = system.dynamics(x, u)
    dx = torch.zeros(system.state_dim, system.state_dim, dtype=torch.bool)
    du = torch.zeros(system.state_dim, system.control_dim, dtype=torch.bool)
    for i in range(system.state_dim):
        # Rows of f are independent samples, so the gradient of a column sum is the per-sample row.
        gx, gu = torch.autograd.grad(f[:, i].sum(), (x, u), retain_graph=True, allow_unused=True)
        if gx is not None:
            dx[i] = (~(gx.abs() <= tol)).any(0)
        if gu is not None:
            du[i] = (~(gu.abs() <= tol)).any(0)
    return DependencyPattern(states=dx, controls=du)


def closure(pattern: DependencyPattern, i: int) -> tuple[int, ...]:
    """State i and every state its derivative depends on, transitively (sorted)."""
    seen, todo = {i}, [i]
    while todo:
        k = todo.pop()
        for j in pattern.state_deps(k):
            if j not in seen:
                seen.add(j)
                todo.append(j)
    return tuple(sorted(seen))


def find_decomposition(system: ControlAffineSystem | FiniteControlSystem, lo=None, hi=None, *,
                       samples: int = 256, seed: int = 0) -> list[tuple[int, ...]]:
    """The finest self-contained decomposition: the maximal state closures (module docstring).

    Args:
        system: the full system; lo, hi: the sampled state box (default: the system's box).

    Returns:
        The groups as sorted tuples of state indices, in lexicographic order. A system that does
        not decompose gives one group with every state.
    """
    pattern = dependency_pattern(system, lo, hi, samples=samples, seed=seed)
    closures = {closure(pattern, i) for i in range(system.state_dim)}
    maximal = [c for c in closures if not any(set(c) < set(d) for d in closures)]
    return sorted(maximal)


def _as_groups(system, groups) -> list[tuple[tuple[int, ...], Optional[tuple[int, ...]], str]]:
    if isinstance(groups, (SubsystemSpec, str)) or not isinstance(groups, Sequence) or not groups:
        raise ValueError("groups must be a non-empty list of state index groups or SubsystemSpecs, "
                         f"got {groups!r}")
    out = []
    for k, g in enumerate(groups):
        declared = None
        label = f"group {k}"
        if isinstance(g, SubsystemSpec):
            declared, label, g = tuple(sorted(g.controls)), f"subsystem {g.name!r}", g.states
        try:
            idx = tuple(sorted(int(i) for i in g))
        except (TypeError, ValueError):
            raise ValueError(f"{label} must be a sequence of state indices, got {g!r}") from None
        if not idx or len(set(idx)) != len(idx):
            raise ValueError(f"{label} must hold distinct state indices, got {list(g)}")
        for i in idx:
            if not 0 <= i < system.state_dim:
                raise ValueError(f"{label}: state index {i} out of range 0..{system.state_dim - 1}")
        out.append((idx, declared, label))
    return out


def check_decomposition(system: ControlAffineSystem | FiniteControlSystem, groups, lo=None,
                        hi=None, *, samples: int = 256, seed: int = 0) -> DecompositionReport:
    """Verify that ``groups`` is a self-contained decomposition of ``system`` and report sharing.

    Args:
        system: the full system.
        groups: index groups over the state (sequences of ints) or :class:`SubsystemSpec`s; for a
            spec, its declared controls must include every control its states depend on.
        lo, hi: the sampled state box (default: the system's box).

    Returns:
        A :class:`DecompositionReport` (controls used per group, shared states and controls).

    Raises:
        ValueError: a group's state derivative depends on a state outside the group (the message
            names both states), a state belongs to no group, or a spec omits a control it uses.
    """
    specs = _as_groups(system, groups)
    pattern = dependency_pattern(system, lo, hi, samples=samples, seed=seed)
    names = system.state_names
    cnames = tuple(getattr(system, "control_names", None) or
                   (f"u{j}" for j in range(system.control_dim)))
    for idx, declared, label in specs:
        inside = set(idx)
        for i in idx:
            outside = [j for j in pattern.state_deps(i) if j not in inside]
            if outside:
                j = outside[0]
                raise ValueError(
                    f"{label} ({', '.join(names[k] for k in idx)}) of {system.name} is not "
                    f"self-contained: d{names[i]}/dt depends on state {names[j]!r} (index {j}), "
                    f"which is outside the group")
        if declared is not None:
            missing = [j for j in pattern.control_deps(idx) if j not in declared]
            if missing:
                j = missing[0]
                raise ValueError(f"{label} of {system.name} uses control {cnames[j]!r} (index {j}) "
                                 f"but does not declare it; declared controls: {list(declared)}")
    covered = set().union(*(set(idx) for idx, _, _ in specs))
    for i in range(system.state_dim):
        if i not in covered:
            raise ValueError(f"state {names[i]!r} (index {i}) of {system.name} is in no group")
    group_idx = tuple(idx for idx, _, _ in specs)
    controls = tuple(pattern.control_deps(idx) for idx in group_idx)
    shared_states = {i: tuple(k for k, g in enumerate(group_idx) if i in g)
                     for i in range(system.state_dim)}
    shared_controls = {j: tuple(k for k, c in enumerate(controls) if j in c)
                       for j in range(system.control_dim)}
    return DecompositionReport(
        groups=group_idx, controls=controls,
        shared_states={i: g for i, g in shared_states.items() if len(g) > 1},
        shared_controls={j: g for j, g in shared_controls.items() if len(g) > 1},
        state_names=tuple(names), control_names=cnames)
