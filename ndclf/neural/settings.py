"""Settings of the neural CLVF fit (the ``fit:`` section of an experiment config)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Optional

from ndclf.validation import (check_choice, check_flag, check_integer, check_number, check_widths,
                              replace_validated)

ACTIVATIONS = ("tanh", "softplus")
COMBINATIONS = ("sum", "max")


@dataclass
class FitSettings:
    """How :func:`ndclf.neural.fit_subsystem` trains one subsystem network on its grid CLVF.

    Network (see :class:`ndclf.neural.SubsystemCLVF`):
        hidden: widths of the hidden layers of φ (each >= 1; at least one layer).
        activation: ``"tanh"`` or ``"softplus"``.
        output_features: q, width of the feature map φ whose squared distance to φ(anchor) is V.
        epsilon: weight of the floor ε‖ẑ − ẑ*‖² (inside the norm) on the non-angle normalized
            states (>= 0). The fit lowers it to the largest value the grid allows (never forces V
            above the grid values), so it is an upper bound.
        cone_smoothing: δ > 0, rounding of the cone tip of V = S·(√(‖φ − φ*‖² + … + δ²) − δ), in
            units of the output scale S.

    Data (states sampled uniformly in the grid box, not only at nodes):
        train_samples: training states drawn once per fit (>= 1).
        val_samples: held-out validation states (>= 1), drawn with another seed.
        batch_size: states per optimizer step (>= 1).
        value_quantile: targets are clipped at this quantile of the finite node values, in (0, 1]
            (keeps the frozen, diverged cells from dominating the scale).

    Loss (all terms in units normalized by the output scale):
        grad_weight: λ_g, weight of the Huber gradient error (>= 0).
        huber_delta: δ of the Huber loss on the gradient error (> 0).
        kink_weighting: down-weight the gradient error where left and right grid differences
            disagree (a kink of the grid value).
        decrease_weight: λ_d, weight of the hinge on the continuous decrease condition
            min_u ∇V·f + γV <= 0 (>= 0).
        discrete_weight: weight of the hinge on its one-step form V(z + dt·f(z, u*)) <= e^{−γ dt}
            V(z) (>= 0).
        decrease_dt: dt of the one-step form in s (> 0).
        decrease_tol: tolerance of the decrease check, as a fraction of the output scale per second
            (>= 0): the condition holds where min_u ∇V·f + γV <= decrease_tol · scale.

    Optimization:
        learning_rate: Adam step size (> 0).
        weight_decay: Adam weight decay (>= 0).
        max_epochs: most passes over the training states (>= 1).
        max_time: most wall-clock seconds per subsystem (None: no limit).
        patience: early-stop after this many validations without improvement of ``val/rel_l2``
            (>= 1).
        seed: seed of sampling, initialization and shuffling.
        progress: show Lightning's tqdm progress bar.

    Output:
        combine: how :func:`ndclf.neural.load_dclf` combines the subsystems by default:
            ``"sum"`` (W = Σᵢ Vᵢ, the paper's DCLF) or ``"max"`` (W = maxᵢ Vᵢ).
        eval_samples: size of the fixed evaluation set whose network-only figures are recorded in
            the checkpoint metadata (>= 1).
        log_dir: TensorBoard log folder (None: ``<output_dir>/fit_logs``).
    """

    hidden: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    output_features: int = 8
    epsilon: float = 1e-2
    cone_smoothing: float = 1e-3
    train_samples: int = 60_000
    val_samples: int = 8_192
    batch_size: int = 512
    value_quantile: float = 1.0
    grad_weight: float = 0.1
    huber_delta: float = 0.5
    kink_weighting: bool = True
    decrease_weight: float = 0.1
    discrete_weight: float = 0.1
    decrease_dt: float = 0.01
    decrease_tol: float = 1e-3
    learning_rate: float = 3e-3
    weight_decay: float = 0.0
    max_epochs: int = 60
    max_time: Optional[float] = 110.0
    patience: int = 15
    seed: int = 0
    progress: bool = True
    combine: str = "sum"
    eval_samples: int = 1024
    log_dir: Optional[str] = None

    def validate(self) -> "FitSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""

        def number(name, lo, hi=math.inf, **kw):
            check_number(self, name, lo, hi, finite=True, **kw)

        def integer(name, lo):
            check_integer(self, name, lo)

        def flag(name):
            check_flag(self, name)

        check_widths(self, "hidden")
        check_choice(self, "activation", ACTIVATIONS)
        check_choice(self, "combine", COMBINATIONS)
        for name in ("output_features", "train_samples", "val_samples", "batch_size",
                     "max_epochs", "patience", "eval_samples"):
            integer(name, 1)
        integer("seed", 0)
        number("epsilon", 0.0)
        number("value_quantile", 0.0, 1.0, lo_open=True)
        for name in ("grad_weight", "decrease_weight", "discrete_weight", "weight_decay",
                     "decrease_tol"):
            number(name, 0.0)
        for name in ("huber_delta", "decrease_dt", "learning_rate", "cone_smoothing"):
            number(name, 0.0, lo_open=True)
        number("max_time", 0.0, lo_open=True, allow_none=True)
        flag("kink_weighting")
        flag("progress")
        if self.log_dir is not None and (not isinstance(self.log_dir, str) or not self.log_dir):
            raise ValueError(
                f"log_dir must be a non-empty path string or null, got {self.log_dir!r}")
        return self

    def replace(self, **overrides) -> "FitSettings":
        """A validated copy with some fields changed; unknown names raise ValueError."""
        return replace_validated(self, "fit", **overrides)

    def to_dict(self) -> dict:
        """JSON-serializable copy of the fields."""
        return asdict(self)
