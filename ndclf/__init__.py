"""ndclf: reinforcement learning shaped by Decomposed Control Lyapunov Functions.

Layers (imports run one way only): ``systems`` -> ``grid_solver`` -> ``neural`` -> ``control``
-> ``rl`` -> ``config`` -> ``study`` -> ``commands``/``cli``/``bench`` (docs/architecture.md).
"""

__version__ = "0.1.0"
