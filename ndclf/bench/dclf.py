"""``ndclf bench dclf``: time W and ∇W of the neural DCLF against interpolating the grids.

On one CPU thread, for full states of the chosen system at a fixed batch size, it measures (best and
median over rounds, µs per call): the stacked networks' forward ``W(x)``, ``W.value_and_grad(x)``
with the hand-written backward, the same through autograd, the anchor ``GridDCLF.value_and_grad``
(multilinear interpolation of the subsystem grids), and the issue's reference size (three stacked
4→64→64→1 networks through the same code) to show what this machine gives right now. Networks come from the checkpoint folder if it
exists, else are freshly initialized with the config's ``fit:`` architecture; grids come from the
config's grid folder if solved, else are random grids of the configured shapes (interpolation cost
does not depend on the values). The output says which were used.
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
    parser.add_argument("--rounds", type=int, default=7, help="rounds; the best and the median are printed (default 7)")
    parser.add_argument("--seed", type=int, default=0, help="seed of states and random weights")


def _time(fn, calls: int, rounds: int) -> tuple[float, float]:
    """``(best, median)`` over rounds of the mean µs per call (best: least disturbed by the
    other jobs sharing the cores)."""
    for _ in range(max(3, calls // 10)):
        fn()
    per = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        per.append((time.perf_counter() - t0) / calls * 1e6)
    return min(per), statistics.median(per)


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
    return W, GridDCLF(grids, groups, system.state_dim, names=names), net_source, grid_source, system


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

    t_fwd = _time(forward, args.calls, args.rounds)
    t_vg = _time(lambda: W.value_and_grad(x), args.calls, args.rounds)
    t_auto = _time(autograd_path, args.calls, args.rounds)
    t_grid = _time(lambda: G.value_and_grad(x), max(10, args.calls // 4), args.rounds)
    ref = reference_mlps(args.seed)
    x12 = torch.randn(args.batch, 12, generator=torch.Generator().manual_seed(args.seed))
    t_ref = _time(lambda: ref.value_and_grad(x12), args.calls, args.rounds)
    widths = [tuple(getattr(W, f"weight{i}").shape[1:]) for i in range(W.num_layers)]
    print(f"ndclf bench dclf: {cfg.system}, {W.num_subsystems} subsystems, batch {args.batch}, "
          f"1 CPU thread, torch {torch.__version__}; us per call, best / median of "
          f"{args.rounds} rounds")
    print(f"  networks: {net_source}; layers (in, out) {widths}")
    print(f"  grids:    {grid_source}; shapes {[vg.grid.shape for vg in G.grids]}")
    best = t_vg[0]
    rows = [("W(x) forward (no grad)", t_fwd, ""),
            ("value_and_grad, hand-written", t_vg,
             f"target <= {TARGET_US:.0f} us: {'met' if best <= TARGET_US else 'NOT met'}"),
            ("value_and_grad via autograd", t_auto, f"autograd / hand-written = {t_auto[0] / best:.2f}"),
            ("grid interpolation value_and_grad", t_grid, f"grid / hand-written = {t_grid[0] / best:.2f}"),
            ("reference 3 x 4-64-64-1, hand-written", t_ref,
             f"W / reference = {best / t_ref[0]:.2f} (facts: reference ~290 us)")]
    for label, (b, m), note in rows:
        print(f"  {label:<38}{b:>9.1f} /{m:>9.1f}   {note}")
    return 0
