"""The old import path of the kinds of W: they live in :mod:`ndclf.potentials` (one registry
entry per kind); these names are re-exported so that ``from ndclf.rl.potentials import …``
keeps working."""

from __future__ import annotations

from ndclf.potentials import (KINDS, PotentialKind, ShapingSourceError,  # noqa: F401
                              check_shaping_source, kind_of, load_potential, potential_mismatch,
                              shaping_source)

__all__ = ["KINDS", "PotentialKind", "ShapingSourceError", "check_shaping_source", "kind_of",
           "load_potential", "potential_mismatch", "shaping_source"]
