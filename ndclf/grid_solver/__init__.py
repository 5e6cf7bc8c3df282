"""Floor 2: grid CLVF solver (Hamilton-Jacobi time marching in PyTorch) and its result class.

    from ndclf.grid_solver import Grid, solve_clvf
    clvf = solve_clvf(system, Grid(lo=[-3.0], hi=[3.0], shape=[201]), gamma=1.0)
    clvf.values, clvf.converged, clvf.residual; clvf(x), clvf.grad(x); clvf.save(path)
    T = solve_reach_time(system, grid, target=lambda x: x.norm(dim=-1) - 0.2)  # time to reach, s
"""

from ndclf.grid_solver.clf_check import clf_check_fraction
from ndclf.grid_solver.clvf import solve_clvf
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.reach import solve_reach_time
from ndclf.grid_solver.settings import SolverSettings
from ndclf.grid_solver.value_grid import ValueGrid

__all__ = ["Grid", "SolverSettings", "ValueGrid", "clf_check_fraction", "solve_clvf",
           "solve_reach_time"]
