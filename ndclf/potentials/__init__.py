"""The kinds of W: one registry entry per kind, the only place a kind is named.

Every command asks the entry (:class:`PotentialKind`) instead of naming a kind: the settings
(``rl.shaping``, ``rl.explore.potential`` and the default ``rl.combine``), ``ndclf solve`` (the
grids it writes), ``ndclf train`` / ``study`` / ``scale`` (loading W, checking its files), the run
fingerprint (the files hashed), the study's reuse check (the config sections W depends on),
``ndclf control`` (its variants, their decay rate and certified level) and ``ndclf run`` (what to
fit and solve when missing).

=================  ========================================================  ===================
kind               W                                                         files
=================  ========================================================  ===================
``none``           no shaping                                                –
``dclf``           Σᵢ (or maxᵢ) of the fitted subsystem networks             ``dclf.json``, nets
``dclf_grid``      the same combination of the solved subsystem CLVF grids   ``<name>.pt``
``dclf_certified`` the neural DCLF clipped at its certified level c          ``check.json`` too
``clvf``           the full-dimensional CLVF grid                            ``full.pt``
``reach``          maxᵢ Tᵢ, the subsystems' minimum times to reach (s)       ``reach_<name>.pt``
``reach_full``     the full-system minimum time to reach (s)                 ``reach_full.pt``
``reach_sampled``  maxᵢ T_Δ,ᵢ, sampled-data minimum times at the env's Δ (s)  ``reach_sampled_*``
``reach_sampled_full`` T_Δ of the full system on ``full_grid`` (s)          ``reach_sampled_full.pt``
``gym_shaping``    −shaping of Gymnasium's Lunar Lander reward               –
=================  ========================================================  ===================

How to add a kind
-----------------
1. Write ``ndclf/potentials/<kind>.py`` with one ``register(PotentialKind(...))``:

   * ``name``: the ``rl.shaping`` value (letters, digits, ``_``; it names run folders);
   * ``combine``: its default combination (None for one full-state W);
   * ``files(cfg) -> {"grid_dir/<file>" | "checkpoint_dir/<file>": Path}``: every file it reads
     (the fingerprint hashes exactly these; the default check asks that they all exist);
   * ``sections``: the config sections its W depends on (a study compares them before reusing
     a recorded run);
   * ``grids(cfg) -> [GridJob(stem, solver, subsystem)]``: the grids ``ndclf solve CONFIG``
     writes for it when the config asks for them; ``solver`` is ``"clvf"``, ``"reach"`` or
     your own ``(cfg, system, path) -> report row`` (it solves and saves ``path``);
   * ``load(cfg, combine) -> W``: W on full states ``(B, n) -> (B,)`` with
     ``value_and_grad(x) -> ((B,), (B, n))`` for the controllers;
   * ``fix(cfg) -> str``: what to run when a file is missing; ``check(cfg)`` only if the
     default check (every file of ``files`` exists) is not enough;
   * ``controls`` (its ``ndclf control`` variants, e.g. ``("<kind>",)``) and
     ``decay_rate(cfg, W) -> γ`` (1/s, what the CLF-QP asks for) to offer it to the
     controllers; ``fit=True`` if it reads the fitted networks; ``certified``/
     ``check_backend`` for kinds tied to ``ndclf check``.
2. Import the module in the list at the end of this file.

Nothing else changes: ``rl.shaping: <kind>`` validates, ``ndclf solve`` writes its grids,
``train``/``study``/``scale``/``control`` load it and the fingerprint records its files
(``tests/potentials/test_toy_kind.py`` registers a toy kind this way and runs it through all of
them). A kind registered at run time (:func:`register`) is known to the process that registered
it; a study's spawned workers import this package afresh, so a kind a study trains must be one
of the modules listed below.

The floors: this package sits between ``control`` and ``rl``. It imports the solver, neural and
control floors lazily (inside the loaders) and nothing heavy at module level, so that
``ndclf.rl.settings`` and the config loader can read the kinds' names quickly. The reward
shaping itself (``DCLFShaping``, ``DCLFShapingWrapper``) stays in ``ndclf.rl.shaping``: it is the
TorchRL ``Transform`` and Gymnasium wrapper of the ``rl:`` section's mechanism (its
``terminal_W``, ``beta_schedule`` and ``shaping_mode`` settings), the same for every kind.
"""

from __future__ import annotations

from ndclf.potentials.registry import (CONTROL_ALIASES, CONTROLLERS, DEFAULT_COMBINE, KINDS,
                                       NAMES, W_SECTIONS, KindNames, GridJob, KindTable, PotentialKind,
                                       ShapingSourceError, canonical_variant, certified_level,
                                       check_kind_sources, check_shaping_source, control_names,
                                       control_variant, control_variants, default_combine,
                                       kind_names, kind_of, load_kind, load_potential,
                                       potential_mismatch, register, shaping_source, unregister,
                                       w_files)

# the built-in kinds, registered in this order (which is also the order of `ndclf solve`'s
# grids and of `ndclf control`'s default variants); a new kind's module goes here
from ndclf.potentials import dclf as _dclf  # noqa: E402,F401  dclf, dclf_grid, dclf_certified
from ndclf.potentials import grids as _grids  # noqa: E402,F401  clvf, reach, reach_full
from ndclf.potentials import sampled as _sampled  # noqa: E402,F401  reach_sampled(_full)
from ndclf.potentials import gymnasium_shaping as _gym  # noqa: E402,F401  gym_shaping

__all__ = [
    "CONTROL_ALIASES", "CONTROLLERS", "DEFAULT_COMBINE", "KINDS", "NAMES", "W_SECTIONS",
    "GridJob", "KindNames", "KindTable", "PotentialKind", "ShapingSourceError", "canonical_variant", "certified_level",
    "check_kind_sources", "check_shaping_source", "control_names", "control_variant",
    "control_variants", "default_combine", "kind_names", "kind_of", "load_kind",
    "load_potential", "potential_mismatch", "register", "shaping_source", "unregister",
    "w_files",
]
