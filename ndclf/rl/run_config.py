"""What the functions of ``ndclf.rl`` read of an experiment config: :class:`RunConfig`.

``ndclf.config.ExperimentConfig`` is a floor above this layer, so the layer names the fields it
uses in a Protocol instead of importing the class; the functions here that take a whole config
(``prepare``, the fingerprints, the cost estimate, the shaping scale, the TensorBoard board)
are annotated with it. An ``ExperimentConfig`` is one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

from ndclf.rl.settings import RLSettings

__all__ = ["RunConfig"]


class RunConfig(Protocol):
    """What a training run reads of an experiment config (``ndclf.config.ExperimentConfig``,
    a floor above: this layer names the fields it uses instead of importing it).

    Attributes:
        experiment: the experiment's name (``<rl.log_dir>/<experiment>/…``).
        system: the system spec (a built-in name, an import path or a file); system_name: the
            system's own name.
        rl: the ``rl:`` section (:class:`~ndclf.rl.settings.RLSettings`).
        env_settings: the system's env settings, parsed from ``rl.env`` at load.
        checkpoint_path: folder of the fitted networks; grid_dir: folder of the solved grids
            (where W is read from, per ``rl.shaping``).
        subsystems, full_grid: the grids of the decomposition and the full grid (which grid
            files W is read from, :mod:`ndclf.potentials`).
        solver: the ``solver:`` section (``gamma`` read by the guide's default QP rate), with
            ``solver_for(grid)`` a grid's own.
        reach: the ``reach:`` section (``control_samples`` read by the lookahead guide).
    """

    experiment: str
    system: str
    rl: RLSettings
    solver: Any
    reach: Any
    subsystems: list
    full_grid: Any

    @property
    def system_name(self) -> str: ...

    @property
    def env_settings(self) -> Any: ...

    @property
    def checkpoint_path(self) -> Path: ...

    @property
    def grid_dir(self) -> Path: ...

    def solver_for(self, grid: Any) -> Any: ...
