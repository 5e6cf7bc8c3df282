"""Settings of shaped RL training (the ``rl:`` section of an experiment config).

Kept free of heavy imports (no torch, no torchrl) so that configs load fast. Every dataclass has a
``validate()`` that raises ``ValueError`` naming the field and the allowed values; the config
loader prefixes the section path (``rl.sac.batch_size``).

Only ``shaping``, ``beta``, ``shaping_mode``, ``clip`` and ``gamma`` are meant to differ between a
baseline run and a shaped run of the same study; everything else (budget, seeds, env, networks,
optimizers) is shared.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal, Optional

ALGOS = ("sac", "ppo")
SHAPINGS = ("none", "dclf", "dclf_grid", "clvf")
SHAPING_MODES = ("difference", "potential")


def _number(obj, name: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open=False,
            hi_open=False, allow_none=False) -> None:
    v = getattr(obj, name)
    if v is None and allow_none:
        return
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
        raise ValueError(f"{name} must be a number, got {v!r}")
    if (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
        left = "(" if lo_open else "["
        right = ")" if hi_open or hi == math.inf else "]"
        raise ValueError(f"{name} must be in {left}{lo}, {hi}{right}, got {v!r}")


def _integer(obj, name: str, lo: int, allow_none=False) -> None:
    v = getattr(obj, name)
    if v is None and allow_none:
        return
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")


def _choice(obj, name: str, allowed) -> None:
    v = getattr(obj, name)
    if v not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}; got {v!r}")


def _hidden(obj, name: str) -> None:
    v = getattr(obj, name)
    if not isinstance(v, (list, tuple)) or not v or any(
            isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in v):
        raise ValueError(f"{name} must be a non-empty list of layer widths >= 1, got {v!r}")


def _flag(obj, name: str) -> None:
    if not isinstance(getattr(obj, name), bool):
        raise ValueError(f"{name} must be true or false, got {getattr(obj, name)!r}")


@dataclass
class SACSettings:
    """Soft actor-critic (the ``rl.sac:`` section).

    Attributes:
        hidden: widths of the hidden layers of the actor and of each critic (paper Dubins: 2×256).
        actor_lr, critic_lr, alpha_lr: Adam learning rates.
        batch_size: transitions per gradient update.
        buffer_size: replay capacity in transitions (uniform sampling).
        frames_per_batch: env transitions collected between rounds of updates (all envs together).
        updates_per_batch: gradient updates after each collected batch (None: one per frame,
            i.e. ``frames_per_batch``).
        init_random_frames: transitions collected with uniform random actions before learning.
        tau: soft target update rate, θ' ← (1−τ)θ' + τθ.
        alpha: a fixed entropy coefficient (None: learn it towards ``target_entropy``).
        alpha_init: initial entropy coefficient when it is learned.
        target_entropy: target policy entropy in nats (None: −m, the usual −dim(action)).
        num_critics: number of Q networks (minimum taken, clipped double Q).
    """

    hidden: list[int] = field(default_factory=lambda: [256, 256])
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    batch_size: int = 256
    buffer_size: int = 10_000
    frames_per_batch: int = 50
    updates_per_batch: Optional[int] = None
    init_random_frames: int = 1000
    tau: float = 0.005
    alpha: Optional[float] = None
    alpha_init: float = 1.0
    target_entropy: Optional[float] = None
    num_critics: int = 2

    def validate(self) -> "SACSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        _hidden(self, "hidden")
        for name in ("actor_lr", "critic_lr", "alpha_lr"):
            _number(self, name, 0.0, lo_open=True)
        _integer(self, "batch_size", 1)
        _integer(self, "buffer_size", 1)
        _integer(self, "frames_per_batch", 1)
        _integer(self, "updates_per_batch", 0, allow_none=True)
        _integer(self, "init_random_frames", 0)
        _number(self, "tau", 0.0, 1.0, lo_open=True)
        _number(self, "alpha", 0.0, allow_none=True)
        _number(self, "alpha_init", 0.0, lo_open=True)
        _number(self, "target_entropy", allow_none=True)
        _integer(self, "num_critics", 1)
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size ({self.batch_size}) must not exceed buffer_size "
                             f"({self.buffer_size})")
        return self


@dataclass
class PPOSettings:
    """Proximal policy optimization with GAE (the ``rl.ppo:`` section).

    Attributes:
        policy_hidden, value_hidden: hidden layer widths (paper Lunar Lander: 3×64).
        policy_lr, value_lr: Adam learning rates of the policy and of the value network.
        frames_per_batch: on-policy transitions per iteration (all envs together).
        epochs: passes over each batch.
        minibatch_size: transitions per gradient step.
        clip_epsilon: PPO ratio clip ε.
        gae_lambda: GAE λ.
        entropy_coef: weight of the entropy bonus.
        critic_coef: weight of the value loss.
        max_grad_norm: gradient norm clip (None: no clipping).
        normalize_advantage: standardize advantages per minibatch.
    """

    policy_hidden: list[int] = field(default_factory=lambda: [64, 64])
    value_hidden: list[int] = field(default_factory=lambda: [64, 64])
    policy_lr: float = 3e-4
    value_lr: float = 3e-4
    frames_per_batch: int = 2048
    epochs: int = 10
    minibatch_size: int = 64
    clip_epsilon: float = 0.2
    gae_lambda: float = 0.95
    entropy_coef: float = 0.0
    critic_coef: float = 0.5
    max_grad_norm: Optional[float] = 0.5
    normalize_advantage: bool = True

    def validate(self) -> "PPOSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        _hidden(self, "policy_hidden")
        _hidden(self, "value_hidden")
        _number(self, "policy_lr", 0.0, lo_open=True)
        _number(self, "value_lr", 0.0, lo_open=True)
        _integer(self, "frames_per_batch", 1)
        _integer(self, "epochs", 1)
        _integer(self, "minibatch_size", 1)
        _number(self, "clip_epsilon", 0.0, lo_open=True)
        _number(self, "gae_lambda", 0.0, 1.0)
        _number(self, "entropy_coef", 0.0)
        _number(self, "critic_coef", 0.0)
        _number(self, "max_grad_norm", 0.0, lo_open=True, allow_none=True)
        _flag(self, "normalize_advantage")
        if self.minibatch_size > self.frames_per_batch:
            raise ValueError(f"minibatch_size ({self.minibatch_size}) must not exceed "
                             f"frames_per_batch ({self.frames_per_batch})")
        return self


@dataclass
class RLSettings:
    """One RL run (the ``rl:`` section).

    Attributes:
        algo: ``"sac"`` or ``"ppo"``.
        shaping: ``"none"`` (env reward), ``"dclf"`` (neural DCLF from the checkpoint folder),
            ``"dclf_grid"`` (DCLF interpolated from the solved subsystem grids) or ``"clvf"``
            (full-dimensional grid CLVF at ``<grid_dir>/full.pt``).
        beta: weight β of the shaping term (units of reward per unit of W).
        shaping_mode: ``"difference"``: r − β(W(x') − W(x)); ``"potential"``:
            r − β(γ·W(x') − W(x)) (potential-based, preserves the optimal policy).
        clip: clip the shaping term to [−clip, clip] (None: no clipping).
        gamma: RL discount factor γ_RL (also used by the potential mode).
        seed: seeds torch, numpy, Python and the envs.
        frames: total env transitions of the run (all envs together).
        num_envs: batched envs collected in parallel.
        eval_every: run a deterministic evaluation every this many frames (0: only at the end).
        eval_episodes: episodes per evaluation (run as one batch of envs).
        checkpoint_every: write a checkpoint every this many frames (0: only at the end).
        log_every: write scalar training statistics every this many updates (limits host syncs).
        log_dir: TensorBoard root; runs go to ``<log_dir>/<experiment>/<algo>-<shaping>-seed<k>``.
        device: torch device string.
        progress: show a tqdm progress bar.
        env: settings passed to ``ndclf.rl.envs.make_env`` (the env's own settings dataclass
            fields, as a mapping).
        sac, ppo: algorithm settings.
    """

    algo: Literal["sac", "ppo"] = "sac"
    shaping: Literal["none", "dclf", "dclf_grid", "clvf"] = "none"
    beta: float = 1.0
    shaping_mode: Literal["difference", "potential"] = "difference"
    clip: Optional[float] = None
    gamma: float = 0.99
    seed: int = 0
    frames: int = 30_000
    num_envs: int = 1
    eval_every: int = 3000
    eval_episodes: int = 20
    checkpoint_every: int = 3000
    log_every: int = 100
    log_dir: str = "runs"
    device: str = "cpu"
    progress: bool = True
    env: dict = field(default_factory=dict)
    sac: SACSettings = field(default_factory=SACSettings)
    ppo: PPOSettings = field(default_factory=PPOSettings)

    def validate(self) -> "RLSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        _choice(self, "algo", ALGOS)
        _choice(self, "shaping", SHAPINGS)
        _number(self, "beta", 0.0)
        if not math.isfinite(self.beta):
            raise ValueError(f"beta must be finite, got {self.beta!r}")
        _choice(self, "shaping_mode", SHAPING_MODES)
        _number(self, "clip", 0.0, lo_open=True, allow_none=True)
        _number(self, "gamma", 0.0, 1.0, hi_open=False)
        _integer(self, "seed", 0)
        _integer(self, "frames", 1)
        _integer(self, "num_envs", 1)
        _integer(self, "eval_every", 0)
        _integer(self, "eval_episodes", 1)
        _integer(self, "checkpoint_every", 0)
        _integer(self, "log_every", 1)
        if not isinstance(self.log_dir, str) or not self.log_dir:
            raise ValueError(f"log_dir must be a non-empty path string, got {self.log_dir!r}")
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"device must be a torch device string such as 'cpu' or 'cuda', "
                             f"got {self.device!r}")
        _flag(self, "progress")
        if not isinstance(self.env, dict):
            raise ValueError(f"env must be a mapping of env settings, got {self.env!r}")
        if isinstance(self.sac, SACSettings):
            self.sac.validate()
        if isinstance(self.ppo, PPOSettings):
            self.ppo.validate()
        return self

    @property
    def run_name(self) -> str:
        """``<algo>-<shaping>-seed<k>``, the run's folder name below the experiment."""
        return f"{self.algo}-{self.shaping}-seed{self.seed}"

    def to_dict(self) -> dict:
        """JSON-serializable copy of the fields (nested sections as dicts)."""
        return asdict(self)
