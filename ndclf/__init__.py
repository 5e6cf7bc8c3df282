"""ndclf: reinforcement learning shaped by Decomposed Control Lyapunov Functions.

Layers (imports run one way only): ``systems`` -> ``grid_solver`` -> ``neural`` -> ``rl``
-> ``config``/``cli``.
"""

__version__ = "0.1.0"
