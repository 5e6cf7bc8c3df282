"""``ndclf bench dclf``: time W and ∇W of the neural DCLF against interpolating the grids.

On one CPU thread, for full states of the chosen system at a fixed batch size, it measures (best and
median over rounds, µs per call, all variants timed in turn within each round): the stacked
networks' forward ``W(x)``, ``W.value_and_grad(x)`` with the hand-written backward, the same
through autograd, the anchor ``GridDCLF.value_and_grad`` (multilinear interpolation of the
subsystem grids), and the issue's reference size (three stacked 4→64→64→1 networks through the
same code) to show what this machine gives right now. Networks come from the checkpoint folder if it
exists, else are freshly initialized with the config's ``fit:`` architecture; grids come from the
config's grid folder if solved, else are random grids of the configured shapes (interpolation cost
does not depend on the values). The output says which were used.

The speed target (issue 24): ``value_and_grad`` at least 3× plain autograd through separate MLPs
of the same sizes (:func:`plain_mlps`: one ``nn.Sequential`` per subsystem on its states,
W = Σ mean(MLP(z)²), ∇W by ``torch.autograd.grad``), with the activation of W's networks and,
as the issue words it, with softplus (a softplus DCLF of the same sizes, random weights). Also
printed: the matmuls of the hand-written path alone at their shapes, the floor of any eager
implementation doing the same multiply-adds (plain autograd does the same ones).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

TARGET_US = 300.0


def add_arguments(parser) -> None:
    """Arguments of ``ndclf bench dclf``."""
    parser.add_argument("--config", default="configs/drone.yaml",
                        help="experiment YAML (default configs/drone.yaml)")
    parser.add_argument("--batch", type=int, default=256, help="states per call (default 256)")
    parser.add_argument("--calls", type=int, default=200, help="calls per round (default 200)")
    parser.add_argument("--rounds", type=int, default=7,
                        help="rounds; the best and the median are printed (default 7)")
    parser.add_argument("--seed", type=int, default=0, help="seed of states and random weights")


def _time(fns: dict, calls: dict, rounds: int) -> dict:
    """``name -> (best, median)`` over rounds of the mean µs per call, the functions timed in
    turn in every round (A B C A B C …) so that a load change on a shared machine hits all
    alike; best: the least disturbed. ``calls``: calls per round of each."""
    for name, fn in fns.items():
        for _ in range(max(3, calls[name] // 10)):
            fn()
    per = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(calls[name]):
                fn()
            per[name].append((time.perf_counter() - t0) / calls[name] * 1e6)
    return {name: (min(v), statistics.median(v)) for name, v in per.items()}


def build(cfg, seed: int):
    """``(DCLF, GridDCLF, source of networks, source of grids)`` for the config."""
    import torch

    from ndclf.grid_solver import Grid, ValueGrid
    from ndclf.neural.dclf import DCLF, GridDCLF, load_dclf
    from ndclf.neural.model import SubsystemCLVF
    from ndclf.systems import get_system

    system = get_system(cfg.system)
    groups, grids, nets = [], [], []
    grid_source = "solved grids"
    gen = torch.Generator().manual_seed(seed)
    for sub in cfg.subsystems:
        spec = system.subsystem_spec(sub.name)
        groups.append(spec.states)
        path = Path(cfg.grid_dir) / f"{sub.name}.pt"
        if path.is_file():
            vg = ValueGrid.load(path)
        else:
            grid_source = "random grids of the configured shapes"
            lo = sub.lo or [float(system.state_lo[i]) for i in spec.states]
            hi = sub.hi or [float(system.state_hi[i]) for i in spec.states]
            grid = Grid(lo, hi, sub.shape, [system.periodic[i] for i in spec.states])
            vg = ValueGrid(torch.rand(grid.shape, generator=gen, dtype=torch.float64), grid)
        grids.append(vg)
        nets.append(SubsystemCLVF(vg.grid.lo, vg.grid.hi, vg.grid.periodic, hidden=cfg.fit.hidden,
                                  activation=cfg.fit.activation,
                                  output_features=cfg.fit.output_features, generator=gen))
    if (Path(cfg.checkpoint_path) / "dclf.json").is_file():
        W, net_source = load_dclf(cfg.checkpoint_path), f"fitted networks in {cfg.checkpoint_path}"
    else:
        W, net_source = DCLF(nets, groups, system.state_dim), "untrained networks (no checkpoint)"
    names = [s.name for s in cfg.subsystems]
    return (W, GridDCLF(grids, groups, system.state_dim, names=names), net_source, grid_source,
            system)


def reference_mlps(seed: int):
    """The reference of the issue: three stacked 4→64→64→1 networks (q = 1, no floor), as a DCLF
    on 12 states, to time the same code path at the reference size."""
    import torch

    from ndclf.neural.dclf import DCLF
    from ndclf.neural.model import SubsystemCLVF

    gen = torch.Generator().manual_seed(seed)
    nets = [SubsystemCLVF([-1.0] * 4, [1.0] * 4, [False] * 4, hidden=[64, 64], output_features=1,
                          generator=gen) for _ in range(3)]
    return DCLF(nets, [(0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11)], 12)


def plain_mlps(W, activation: str, seed: int):
    """The anchor of the speed target: ``x -> (W(x), ∇W(x))`` by plain autograd through one
    ``nn.Sequential`` MLP per subsystem of ``W`` (a :class:`DCLF`), of the same widths (its
    group's states → hidden → q), with ``activation``; W = Σₛ mean_q(MLPₛ(x[:, groupₛ])²)."""
    import torch
    from torch import nn

    act = {"tanh": nn.Tanh, "softplus": nn.Softplus}[activation]
    torch.manual_seed(seed)
    widths = [getattr(W, f"weight{i}").shape[2] for i in range(W.num_layers)]
    mlps, index = [], []
    for group in W.groups:
        layers, width = [], len(group)
        for i, out in enumerate(widths):
            layers.append(nn.Linear(width, out))
            if i < len(widths) - 1:
                layers.append(act())
            width = out
        mlps.append(nn.Sequential(*layers))
        index.append(torch.tensor(group))

    def value_and_grad(x):
        xr = x.detach().requires_grad_(True)
        w = sum(mlp(xr.index_select(1, i)).square().mean(-1) for mlp, i in zip(mlps, index))
        return w.detach(), torch.autograd.grad(w.sum(), xr)[0]
    return value_and_grad


def matmul_floor(W, batch: int):
    """The matmuls of ``W.value_and_grad`` alone, on random operands of their shapes: the first
    layer folded over full states in and back, and one ``bmm`` per further layer each way."""
    import torch

    p = W._derived()
    S = p.num_subsystems
    x = torch.randn(batch, p.matrix.shape[0])
    out = torch.randn(batch, p.matrix.shape[1])
    acts = [torch.randn(S, batch, w.shape[1]) for w, _ in p.layers]
    grads = [torch.randn(S, batch, w.shape[2]) for w, _ in p.layers]

    def run():
        torch.addmm(p.bias, x, p.matrix)
        for (w, b), h, g, wt in zip(p.layers, acts, grads, p.transposed):
            torch.baddbmm(b, h, w)
            torch.bmm(g, wt)
        torch.mm(out, p.matrix_t)
    return run


def softplus_twin(W, seed: int):
    """A DCLF with W's layout and widths but softplus networks (random weights, a floor)."""
    import torch

    from ndclf.neural.dclf import DCLF
    from ndclf.neural.model import SubsystemCLVF

    gen = torch.Generator().manual_seed(seed)
    hidden = [getattr(W, f"weight{i}").shape[2] for i in range(W.num_layers - 1)]
    q = getattr(W, f"weight{W.num_layers - 1}").shape[2]
    nets = [SubsystemCLVF([-1.0] * len(g), [1.0] * len(g), [False] * len(g), hidden=hidden,
                          activation="softplus", output_features=q, epsilon=1e-3, generator=gen)
            for g in W.groups]
    return DCLF(nets, W.groups, W.state_dim)


def main(args) -> int:
    """Entry point of ``ndclf bench dclf``."""
    import torch

    from ndclf.config import load_config

    torch.set_num_threads(1)
    cfg = load_config(args.config)
    W, G, net_source, grid_source, system = build(cfg, args.seed)
    x = system.sample_states(args.batch, torch.Generator().manual_seed(args.seed), torch.float32)

    def autograd_path():
        xr = x.clone().requires_grad_(True)
        torch.autograd.grad(W(xr).sum(), xr)

    def forward():
        with torch.no_grad():
            W(x)

    ref = reference_mlps(args.seed)
    x12 = torch.randn(args.batch, 12, generator=torch.Generator().manual_seed(args.seed))
    act = W.activation
    twin = softplus_twin(W, args.seed)
    plain, sp_plain = plain_mlps(W, act, args.seed), plain_mlps(W, "softplus", args.seed)
    fns = {"forward": forward, "vg": lambda: W.value_and_grad(x), "autograd": autograd_path,
           "plain": lambda: plain(x), "floor": matmul_floor(W, args.batch),
           "sp_vg": lambda: twin.value_and_grad(x), "sp_plain": lambda: sp_plain(x),
           "grid": lambda: G.value_and_grad(x), "ref": lambda: ref.value_and_grad(x12)}
    calls = {name: args.calls for name in fns}
    calls["grid"] = max(10, args.calls // 4)
    t = _time(fns, calls, args.rounds)
    widths = [tuple(getattr(W, f"weight{i}").shape[1:]) for i in range(W.num_layers)]
    print(f"ndclf bench dclf: {cfg.system}, {W.num_subsystems} subsystems, batch {args.batch}, "
          f"1 CPU thread, torch {torch.__version__}; us per call, best / median of "
          f"{args.rounds} interleaved rounds")
    print(f"  networks: {net_source}; {act}; layers (in, out) {widths}")
    print(f"  grids:    {grid_source}; shapes {[vg.grid.shape for vg in G.grids]}")
    best = t["vg"][0]

    def target(ratio):
        return f"(target >= 3: {'met' if ratio >= 3 else 'NOT met'})"
    r_plain, r_sp = t["plain"][0] / best, t["sp_plain"][0] / t["sp_vg"][0]
    rows = [("W(x) forward (no grad)", t["forward"], ""),
            ("value_and_grad, hand-written", t["vg"],
             f"target <= {TARGET_US:.0f} us: {'met' if best <= TARGET_US else 'NOT met'}"),
            ("value_and_grad via autograd", t["autograd"],
             f"autograd / hand-written = {t['autograd'][0] / best:.2f}"),
            (f"plain autograd, 3 {act} MLPs", t["plain"],
             f"plain / hand-written = {r_plain:.2f} {target(r_plain)}"),
            ("  its matmuls alone (floor)", t["floor"],
             f"plain / floor = {t['plain'][0] / t['floor'][0]:.2f} (the most any path gets)"),
            ("softplus twin, hand-written", t["sp_vg"], ""),
            ("plain autograd, 3 softplus MLPs", t["sp_plain"],
             f"plain / hand-written = {r_sp:.2f} {target(r_sp)}; / {act} W = "
             f"{t['sp_plain'][0] / best:.2f}"),
            ("grid interpolation value_and_grad", t["grid"],
             f"grid / hand-written = {t['grid'][0] / best:.2f}"),
            ("reference 3 x 4-64-64-1, hand-written", t["ref"],
             f"W / reference = {best / t['ref'][0]:.2f} (facts: reference ~290 us)")]
    for label, (b, m), note in rows:
        print(f"  {label:<38}{b:>9.1f} /{m:>9.1f}   {note}")
    return 0
