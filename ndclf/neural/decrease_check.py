"""The full-system decrease check: does W decrease under some admissible control? (Assumption 1)

At sampled full states x the check evaluates the residual

    ρ(x) = min_u ∇W(x)·f(x, u) + γ W(x)

with the *full* system's dynamics (so shared controls between subsystems are accounted for) and
counts ρ <= tol. γ is the smallest of the subsystems' decay rates. Besides the fraction over all
sampled states, it reports the fraction over the states where every subsystem's own condition
ρᵢ(zᵢ) = min_uᵢ ∇Vᵢ·fᵢ + γᵢVᵢ <= tolᵢ holds: there a failure of W is due to the combination
(shared states or controls), not to a subsystem outside its stabilizable region. For decoupled
subsystems (no shared states or controls) the sum then always decreases, and the max does too.
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch

from ndclf.neural.dclf import DCLF, GridDCLF

Tensor = torch.Tensor


def sample_full_states(system,
                       boxes: Sequence[tuple[Sequence[int], Sequence[float], Sequence[float]]],
                       count: int, generator: torch.Generator, dtype=torch.float32) -> Tensor:
    """``count`` full states ``(count, n)`` uniform in a box.

    Each state takes its range from the first ``(states, lo, hi)`` entry of ``boxes`` naming it
    (the subsystem grid boxes), else from the system's state box.
    """
    if system.state_lo is None or system.state_hi is None:
        raise ValueError(f"{system.name}: the check needs the system's state_lo and state_hi")
    lo, hi = system.state_lo.clone(), system.state_hi.clone()
    done = set()
    for states, blo, bhi in boxes:
        for j, i in enumerate(states):
            if i not in done:
                lo[i], hi[i] = float(blo[j]), float(bhi[j])
                done.add(i)
    r = torch.rand(count, system.state_dim, generator=generator, dtype=torch.float64)
    return (lo + r * (hi - lo)).to(dtype)


def subsystem_values_and_grads(W: DCLF | GridDCLF, x: Tensor) -> tuple[Tensor, list[Tensor]]:
    """Each subsystem's value ``(S, batch)`` and gradient w.r.t. its own states (list of
    ``(batch, kᵢ)``)."""
    if isinstance(W, GridDCLF):
        pairs = [vg.value_and_grad(x[:, list(g)]) for vg, g in zip(W.grids, W.groups)]
        return torch.stack([v.float() for v, _ in pairs]), [g.float() for _, g in pairs]
    xr = x.detach().to(torch.float32).requires_grad_(True)
    with torch.enable_grad():
        values = W.subsystem_values(xr)
        grads = [torch.autograd.grad(values[s].sum(), xr, retain_graph=True)[0][:, list(g)]
                 for s, g in enumerate(W.groups)]
    return values.detach(), grads


def decrease_check(W: DCLF | GridDCLF, system, states: Tensor, gamma: float, tol: float,
                   subsystems: Optional[Sequence] = None, gammas: Optional[Sequence[float]] = None,
                   tols: Optional[Sequence[float]] = None) -> dict:
    """The fraction of ``states`` ``(N, n)`` where ρ(x) <= ``tol`` (see the module docstring).

    Args:
        W: the combined function (its ``combine`` is used). system: the full system.
        gamma: decay rate in 1/s. tol: tolerance on ρ in units of W per second.
        subsystems, gammas, tols: each subsystem's system, decay rate and tolerance, to also
            report the conditional fraction (omit to skip it).
    Returns:
        dict with ``fraction``, ``count``, ``residual_quantiles`` (5/50/95 %) and, with
        subsystems, ``subsystems_hold`` (fraction of states where all subsystem conditions hold)
        and ``fraction_where_subsystems_hold``.
    """
    w, g = W.value_and_grad(states)
    x = states.to(g.dtype)
    rho = system.hamiltonian(x, g) + gamma * w
    holds = rho <= tol
    q = torch.quantile(rho.double(), torch.tensor([0.05, 0.5, 0.95], dtype=torch.float64))
    out = {"combine": W.combine, "fraction": float(holds.float().mean()), "count": int(len(x)),
           "gamma": float(gamma), "tol": float(tol), "residual_quantiles": [float(v) for v in q]}
    if subsystems is not None:
        values, grads = subsystem_values_and_grads(W, x)
        all_hold = torch.ones(len(x), dtype=torch.bool)
        for s, (sub, group) in enumerate(zip(subsystems, W.groups)):
            z = x[:, list(group)]
            rho_s = sub.hamiltonian(z, grads[s].to(z.dtype)) + gammas[s] * values[s].to(z.dtype)
            all_hold &= rho_s <= tols[s]
        out["subsystems_hold"] = float(all_hold.float().mean())
        out["fraction_where_subsystems_hold"] = (
            float(holds[all_hold].float().mean()) if all_hold.any() else float("nan"))
    return out


def check_dclf(W: DCLF | GridDCLF, system, entries: Sequence[dict], count: int = 20_000,
               seed: int = 0, decrease_tol: float = 1e-3) -> dict:
    """Run :func:`decrease_check` for the sum and the max combination of ``W``.

    Args:
        W: the combined function. system: the full system.
        entries: the checkpoint metadata entries (``states``, ``architecture`` with ``lo``, ``hi``
            and ``scale``, ``gamma``) of the subsystems, in W's order.
        count, seed: sampled states (uniform in the subsystem boxes).
        decrease_tol: tolerance as a fraction of each subsystem's scale per second; W's tolerance
            is the sum of the subsystem tolerances.
    Returns:
        ``{"sum": {...}, "max": {...}}`` of :func:`decrease_check` results.
    """
    boxes = [(e["states"], e["architecture"]["lo"], e["architecture"]["hi"]) for e in entries]
    states = sample_full_states(system, boxes, count, torch.Generator().manual_seed(seed))
    gammas = [float(e["gamma"]) for e in entries]
    tols = [decrease_tol * float(e["architecture"]["scale"]) for e in entries]
    subs = [system.subsystem(e["name"]) for e in entries]
    return {combine: decrease_check(W.with_combine(combine), system, states, min(gammas),
                                    sum(tols), subs, gammas, tols)
            for combine in ("sum", "max")}
