"""Floor 3½: controllers and certificates from a decomposed CLF W (no learning, no torchrl).

    from ndclf.control import clf_qp_control, greedy_control
    u = clf_qp_control(W, system, x, gamma=0.2)      # (B, m), inside the control box
    u = greedy_control(W, system, x)                 # (B, m), bang-bang on ∇W·G

``W`` is anything with ``value_and_grad(x) -> ((B,), (B, n))`` on full states: a
:class:`~ndclf.neural.DCLF`, a :class:`~ndclf.neural.GridDCLF` or a
:class:`~ndclf.grid_solver.ValueGrid` of a system solved whole. :mod:`ndclf.control.certify`
computes the admissible control sets of the subsystems and the certified sublevel set of a
combination.
"""

from ndclf.control.certify import (CertifiedW, admissible_gap, certified_level, combination_gap,
                                   subsystem_constraints)
from ndclf.control.decrease import decrease_constraint, equilibrium_control
from ndclf.control.greedy import greedy_control
from ndclf.control.qp import clf_qp_control, solve_box_qp

__all__ = ["CertifiedW", "admissible_gap", "certified_level", "clf_qp_control", "combination_gap",
           "decrease_constraint", "equilibrium_control", "greedy_control", "solve_box_qp",
           "subsystem_constraints"]
