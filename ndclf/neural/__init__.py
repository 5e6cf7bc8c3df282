"""Floor 3: neural subsystem CLVFs fitted to the grids, and the differentiable DCLF W.

Public API::

    from ndclf.neural import load_dclf
    W = load_dclf("checkpoints/drone")      # stacked subsystem networks
    w = W(x)                                # (batch,) for full states x (batch, n)
    w, grad = W.value_and_grad(x)           # ((batch,), (batch, n)), hand-written backward

Lightning is imported only when fitting (:func:`fit_subsystem`).
"""

from ndclf.neural.decrease_check import check_dclf, decrease_check
from ndclf.neural.dclf import DCLF, GridDCLF, load_dclf, load_grid_dclf, read_metadata
from ndclf.neural.fit import FitResult, fit_metrics, fit_subsystem
from ndclf.neural.model import SubsystemCLVF
from ndclf.neural.settings import FitSettings

__all__ = ["DCLF", "GridDCLF", "SubsystemCLVF", "FitSettings", "FitResult", "load_dclf",
           "load_grid_dclf", "read_metadata", "fit_subsystem", "fit_metrics", "check_dclf",
           "decrease_check"]
