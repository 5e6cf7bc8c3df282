"""First-order against high-order 4D grids of run.sh: steps, nodes below WENO5, value differences.

    python docs/results/high_order_4d/compare.py ROOT    # ROOT: run.sh's output folder (/work/hires)
"""
import sys

from ndclf.grid_solver.value_grid import ValueGrid

root = sys.argv[1] if len(sys.argv) > 1 else "/work/hires"
for system, names in [("drone", ["x_vx_thx_wx"]), ("lunar_lander", ["x_vx_theta_omega", "y_vy_theta_omega"])]:
    for name in names:
        first = ValueGrid.load(f"{root}/{system}-first/grids/{name}.pt")
        high = ValueGrid.load(f"{root}/{system}-high/grids/{name}.pt")
        d = first.values.double() - high.values.double()
        scale = float(high.values.max())
        below = high.extras.get("lower_order_nodes", 0) / high.values.numel()
        print(f"{system} {name}: first order {first.iterations} steps, high order {high.iterations} "
              f"steps (converged {high.converged}), {100 * below:.1f}% of nodes below WENO5, "
              f"difference RMS {100 * float(d.pow(2).mean().sqrt()) / scale:.2f}% max "
              f"{100 * float(d.abs().max()) / scale:.2f}% mean {100 * float(d.mean()) / scale:+.2f}% of max V {scale:.1f}")
