"""Fixtures of the controller tests (helpers live in control_helpers.py)."""

import sys
from pathlib import Path

import torch

torch.set_num_threads(1)
sys.path.insert(0, str(Path(__file__).parent))
