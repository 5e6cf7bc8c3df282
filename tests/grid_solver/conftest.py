"""Fixtures of the grid-solver tests (helpers live in solver_helpers.py)."""

import sys
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def fast():
    """Solver overrides for tests: no progress bar, no torch.compile."""
    return {"progress": False, "compile": False}
