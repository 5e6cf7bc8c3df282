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
from typing import Literal, Optional, Union, get_args

from ndclf.potentials import DEFAULT_COMBINE, NAMES, kind_names
from ndclf.potentials import default_combine  # noqa: F401  (the old import path)
from ndclf.validation import (check_choice, check_device, check_flag, check_integer, check_number,
                              check_widths)

# The choices of each field, spelled once: the field is annotated with the Literal (the config
# parser checks it) and the tuple is its arguments (for validate() and messages).
Algo = Literal["sac", "ppo"]
#: ``rl.shaping``: a kind of W of the registry :mod:`ndclf.potentials` (a plain string checked
#: against it, so that a registered kind needs no edit here)
Shaping = str
Combine = Literal["sum", "max", "smoothmax"]
ShapingMode = Literal["difference", "potential"]
TerminalSuccess = Literal["zero", "value"]
Schedule = Literal["constant", "linear", "exponential"]
Guide = Literal["none", "greedy", "qp", "lookahead"]
ALGOS: tuple[str, ...] = get_args(Algo)
#: the registered kinds of W (``ndclf.potentials``), always current: a kind registered later is
#: a choice too
SHAPINGS = NAMES
COMBINES: tuple[str, ...] = get_args(Combine)
SHAPING_MODES: tuple[str, ...] = get_args(ShapingMode)
SCHEDULES: tuple[str, ...] = get_args(Schedule)
GUIDES: tuple[str, ...] = get_args(Guide)
#: seeds are integers in [0, SEED_LIMIT): ``rl.seed`` and the ``--seed`` of ``ndclf control`` and
#: ``ndclf scale`` (the envs draw their per-reset generator seeds below it, and torch and numpy
#: take it as a 64-bit integer)
SEED_LIMIT = 2 ** 62
#: the largest ``rl.explore.noise`` (std in action units; the actions are clipped to [-1, 1], so
#: above a few units the guide's action no longer matters: the warm-up is uniform-random-like)
MAX_EXPLORE_NOISE = 10.0
#: the smallest ``rl.combine_temperature``: W is computed in float32, where V/τ overflows to inf
#: (and the smooth maximum to NaN) for τ near 1e-37; 1e-6 leaves a wide margin
MIN_TEMPERATURE = 1e-6


#: How each ``rl.shaping`` kind combines its subsystem values when ``rl.combine`` is None: a
#: read-only view of the registry's entries (:attr:`ndclf.potentials.PotentialKind.combine`),
#: read by the run-folder names, the reach potential's loader and the study's summary rows.
KIND_COMBINE = DEFAULT_COMBINE


def idle_message(rl, field: str, why: str) -> str:
    """``"rl.<field>: <value> has no effect in this run: <why>; …"``, the refusal of a setting
    :meth:`RLSettings.idle_settings` lists."""
    value = rl
    for part in field.split("."):
        value = getattr(value, part)
    return (f"rl.{field}: {value!r} has no effect in this run: {why}; remove the setting (or "
            f"change what makes it count)")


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
        check_widths(self, "hidden")
        for name in ("actor_lr", "critic_lr", "alpha_lr"):
            check_number(self, name, 0.0, lo_open=True)
        check_integer(self, "batch_size", 1)
        check_integer(self, "buffer_size", 1)
        check_integer(self, "frames_per_batch", 1)
        check_integer(self, "updates_per_batch", 0, allow_none=True)
        check_integer(self, "init_random_frames", 0)
        check_number(self, "tau", 0.0, 1.0, lo_open=True)
        check_number(self, "alpha", 0.0, allow_none=True)
        check_number(self, "alpha_init", 0.0, lo_open=True)
        check_number(self, "target_entropy", allow_none=True)
        check_integer(self, "num_critics", 1)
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
        check_widths(self, "policy_hidden")
        check_widths(self, "value_hidden")
        check_number(self, "policy_lr", 0.0, lo_open=True)
        check_number(self, "value_lr", 0.0, lo_open=True)
        check_integer(self, "frames_per_batch", 1)
        check_integer(self, "epochs", 1)
        check_integer(self, "minibatch_size", 1)
        check_number(self, "clip_epsilon", 0.0, lo_open=True)
        check_number(self, "gae_lambda", 0.0, 1.0)
        check_number(self, "entropy_coef", 0.0)
        check_number(self, "critic_coef", 0.0)
        check_number(self, "max_grad_norm", 0.0, lo_open=True, allow_none=True)
        check_flag(self, "normalize_advantage")
        if self.minibatch_size > self.frames_per_batch:
            raise ValueError(f"minibatch_size ({self.minibatch_size}) must not exceed "
                             f"frames_per_batch ({self.frames_per_batch})")
        return self


@dataclass
class TerminalWSettings:
    """W(x') on terminating transitions, per kind of termination (the ``rl.terminal_W:`` section).

    Truncation (time limit) always keeps W(x'). A termination is a *success* (the goal was
    reached; the env's ``"success"`` flag) or a *failure* (left the box, crashed; ``"failure"``).

    Attributes:
        success: ``"zero"`` (default): W(x') counts as 0, the goal's potential; ``"value"``:
            W(x') itself.
        failure: ``"value"`` (default): W(x') itself, so failing is never paid for in the
            difference form; or a number b >= 0: W(x') counts as b (a stated bound on W, e.g. its
            maximum over the state box).
    """

    success: TerminalSuccess = "zero"
    failure: Union[Literal["value"], float] = "value"

    def validate(self) -> "TerminalWSettings":
        """Check both fields; raise ValueError naming the field and the allowed values."""
        check_choice(self, "success", get_args(TerminalSuccess))
        if self.failure != "value":
            if isinstance(self.failure, bool) or not isinstance(self.failure, (int, float)) \
                    or not math.isfinite(self.failure) or self.failure < 0:
                raise ValueError(f"failure must be 'value' or a finite number >= 0 (a bound on "
                                 f"W), got {self.failure!r}")
        return self


@dataclass
class BetaScheduleSettings:
    """How the shaping weight changes over a run (the ``rl.beta_schedule:`` section).

    The shaping term is scaled by s(t) ∈ [0, 1] at frame t (env transitions so far, all envs):

    * ``"constant"`` (default): s = 1 (the term as computed by the env transform);
    * ``"linear"``: s = max(0, 1 − t / until);
    * ``"exponential"``: s = 0.01^(t / until) for t < until, then 0 (1% left at ``until``).

    SAC applies s(t) when a minibatch is sampled (the replay buffer keeps the env reward and the
    unscaled term, so old transitions are re-weighted too); PPO when a batch is used. TensorBoard:
    ``shaping/beta`` (β·s(t)). Potential-based shaping with a potential that changes over time
    still leaves the optimum of the env reward in place once s reaches 0.

    Attributes:
        kind: ``"constant"``, ``"linear"`` or ``"exponential"``.
        until: frame at which the term reaches 0 (required > 0 unless constant).
    """

    kind: Schedule = "constant"
    until: int = 0

    def validate(self) -> "BetaScheduleSettings":
        """Check both fields; raise ValueError naming the field and the allowed values."""
        check_choice(self, "kind", SCHEDULES)
        check_integer(self, "until", 0)
        if self.kind != "constant" and self.until < 1:
            raise ValueError(f"until must be an integer >= 1 (the frame at which the shaping "
                             f"term reaches 0) for kind {self.kind!r}, got {self.until!r}")
        return self

    def factor(self, frames: int) -> float:
        """s(t) at ``frames`` (see the class docstring)."""
        if self.kind == "constant":
            return 1.0
        if frames >= self.until:
            return 0.0
        if self.kind == "linear":
            return 1.0 - frames / self.until
        return 0.01 ** (frames / self.until)


@dataclass
class ExploreSettings:
    """Controller-guided exploration (the ``rl.explore:`` section; SAC only).

    With ``guide`` set, the controller of W (:func:`ndclf.control.greedy_control`, the
    bang-bang minimiser of ∇W·(f + Gu), or the CLF-QP :func:`ndclf.control.clf_qp_control`) acts
    instead of uniform random actions during ``rl.sac.init_random_frames``, plus Gaussian noise of
    std ``noise`` in action units ([−1, 1]), clipped; so the replay buffer starts with data that
    reaches the goal (the guide-policy / jump-start idea). After the warm-up the guide may keep
    rolling in: it acts for the first h(t) steps of every episode, h decaying linearly from
    ``handover_steps`` at the end of the warm-up to 0 at frame ``handover_until`` (the learner
    acts for the rest of each episode). The env reward and the shaping are unchanged: only who
    chooses the actions that fill the buffer.

    Attributes:
        guide: ``"none"`` (uniform random warm-up, the default), ``"greedy"``, ``"qp"`` or
            ``"lookahead"`` (the one-step lookahead argmin_u W(F_Δ(x, u)) over the control
            samples of ``reach.control_samples`` per axis and the equilibrium control, at the
            env's own period: :mod:`ndclf.control.lookahead`; systems with their own task).
        potential: the W the guide descends, a shaping kind (``"dclf"``, ``"reach"``,
            ``"reach_full"``, …; None: ``rl.shaping``'s W, which must then not be ``"none"``).
        noise: std of the Gaussian noise added to the guide's action, in action units (>= 0).
        handover_steps: h at the end of the warm-up, steps of each episode (0: warm-up only).
        handover_until: frame at which h reaches 0 (> init_random_frames when handover_steps > 0).
        qp_gamma: decay rate the CLF-QP asks for, 1/s (None: the CLVFs' smallest γ).
    """

    guide: Guide = "none"
    potential: Optional[str] = None
    noise: float = 0.3
    handover_steps: int = 0
    handover_until: int = 0
    qp_gamma: Optional[float] = None

    def validate(self) -> "ExploreSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        check_choice(self, "guide", GUIDES)
        if self.potential is not None:
            check_choice(self, "potential", tuple(s for s in kind_names() if s != "none"))
        check_number(self, "noise", 0.0, MAX_EXPLORE_NOISE, finite=True)
        check_integer(self, "handover_steps", 0)
        check_integer(self, "handover_until", 0)
        check_number(self, "qp_gamma", 0.0, allow_none=True, finite=True)
        return self

    def handover(self, frames: int, warmup: int) -> float:
        """h(t): steps of each episode the guide acts at ``frames`` (inf during the warm-up)."""
        if frames < warmup:
            return math.inf
        if self.handover_steps == 0 or frames >= self.handover_until:
            return 0.0
        span = self.handover_until - warmup
        return self.handover_steps * (1.0 - (frames - warmup) / span)


@dataclass
class RLSettings:
    """One RL run (the ``rl:`` section).

    Attributes:
        algo: ``"sac"`` or ``"ppo"``.
        shaping: ``"none"`` (env reward), ``"dclf"`` (neural DCLF from the checkpoint folder),
            ``"dclf_grid"`` (DCLF interpolated from the solved subsystem grids), ``"clvf"``
            (full-dimensional grid CLVF at ``<grid_dir>/full.pt``),
            ``"dclf_certified"``: the neural DCLF restricted to its certified sublevel set
            {W < c} (c from ``<checkpoint_path>/check.json``, written by ``ndclf check``): W is
            clipped at c, so outside the set the potential is the constant c and the shaping
            term is 0; ``"reach"``: W = combination of the subsystems' minimum times to reach
            the goal set, ``<grid_dir>/reach_<subsystem>.pt`` (``ndclf solve CONFIG`` with
            ``reach: {subsystems: true}``, or ``ndclf control CONFIG --solve-reach``; maxᵢTᵢ is
            a lower bound of the full time), i.e. the potential −T; ``"reach_full"``: the
            full-system time to reach ``<grid_dir>/reach_full.pt`` (``reach: {full: true}``);
            ``"reach_sampled"`` / ``"reach_sampled_full"``: the sampled-data minimum times at the
            env's period (``reach: {sampled: true}``); ``"gym_shaping"`` (Lunar Lander only):
            −shaping of Gymnasium's own reward, on the state (legs counted off the ground).
        combine: how subsystem values combine into W: ``"sum"``, ``"max"`` or ``"smoothmax"``
            (τ·log of the mean of exp(Vᵢ/τ), τ = ``combine_temperature``; None: the combination
            recorded at fit time for the DCLF kinds, ``"max"`` for ``"reach"``); lets a study
            vary it without refitting.
        combine_temperature: τ of the smooth maximum, in units of the subsystem values (reach
            times: s), > 0.
        beta: weight β of the shaping term (units of reward per unit of W).
        shaping_mode: ``"difference"``: r − β(W(x') − W(x)); ``"potential"``:
            r − β(γ·W(x') − W(x)) (potential-based, preserves the optimal policy).
        clip: clip the shaping term to [−clip, clip] (None: no clipping).
        terminal_W: W(x') on success / failure terminations (:class:`TerminalWSettings`;
            defaults: 0 on success, W(x') on failure; truncation always keeps W(x')).
        beta_schedule: how the shaping term is scaled over the run
            (:class:`BetaScheduleSettings`; default constant).
        explore: controller-guided exploration (:class:`ExploreSettings`; default off).
        gamma: RL discount factor γ_RL (also used by the potential mode).
        seed: seeds torch, numpy, Python and the envs.
        frames: total env transitions of the run (all envs together).
        num_envs: batched envs collected in parallel.
        eval_every: run a deterministic evaluation every this many frames (0: only at the end).
        eval_episodes: episodes per evaluation (run as one batch of envs).
        checkpoint_every: write a checkpoint every this many frames (0: only at the end).
        log_every: write scalar training statistics every this many updates (limits host syncs).
        log_dir: TensorBoard root; runs go to ``<log_dir>/<experiment>/<run_name>``
            (``<algo>-<shaping>-seed<k>``, the combination appended when not the default).
        device: torch device string.
        progress: show progress (a tqdm bar on a terminal, plain lines every 5% otherwise).
        tb_images: draw the evaluation trajectories over W in TensorBoard at every evaluation
            (``eval/trajectories``, :mod:`ndclf.rl.tensorboard`).
        env: the env's settings as typed, a mapping of the fields of the system's env settings
            dataclass; the config loader parses it once into that dataclass
            (``cfg.env_settings``, what the envs are built with) and keeps this mapping as the
            record of what was typed.
        sac, ppo: algorithm settings.
    """

    algo: Algo = "sac"
    shaping: Shaping = "none"
    combine: Optional[Combine] = None
    combine_temperature: float = 0.1
    beta: float = 1.0
    shaping_mode: ShapingMode = "difference"
    clip: Optional[float] = None
    terminal_W: TerminalWSettings = field(default_factory=TerminalWSettings)
    beta_schedule: BetaScheduleSettings = field(default_factory=BetaScheduleSettings)
    explore: ExploreSettings = field(default_factory=ExploreSettings)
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
    tb_images: bool = True
    env: dict = field(default_factory=dict)
    sac: SACSettings = field(default_factory=SACSettings)
    ppo: PPOSettings = field(default_factory=PPOSettings)

    def validate(self) -> "RLSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        check_choice(self, "algo", ALGOS)
        check_choice(self, "shaping", SHAPINGS)
        if self.combine is not None:
            check_choice(self, "combine", COMBINES)
        check_number(self, "combine_temperature", 0.0, lo_open=True, finite=True)
        if self.combine_temperature < MIN_TEMPERATURE:
            raise ValueError(f"combine_temperature must be >= {MIN_TEMPERATURE:g} (units of the "
                             f"subsystem values; W is computed in float32, where V/τ overflows "
                             f"for a smaller τ and the smooth maximum becomes NaN), got "
                             f"{self.combine_temperature!r}")
        check_number(self, "beta", 0.0)
        if not math.isfinite(self.beta):
            raise ValueError(f"beta must be finite, got {self.beta!r}")
        check_choice(self, "shaping_mode", SHAPING_MODES)
        check_number(self, "clip", 0.0, lo_open=True, allow_none=True)
        check_number(self, "gamma", 0.0, 1.0, hi_open=False)
        check_integer(self, "seed", 0)
        if self.seed >= SEED_LIMIT:
            raise ValueError(f"seed must be an integer in [0, 2**62), got {self.seed!r}")
        check_integer(self, "frames", 1)
        check_integer(self, "num_envs", 1)
        check_integer(self, "eval_every", 0)
        check_integer(self, "eval_episodes", 1)
        check_integer(self, "checkpoint_every", 0)
        check_integer(self, "log_every", 1)
        if not isinstance(self.log_dir, str) or not self.log_dir:
            raise ValueError(f"log_dir must be a non-empty path string, got {self.log_dir!r}")
        check_device(self, "device")
        check_flag(self, "progress")
        check_flag(self, "tb_images")
        if not isinstance(self.env, dict):
            raise ValueError(f"env must be a mapping of env settings, got {self.env!r}")
        if not isinstance(self.terminal_W, TerminalWSettings):
            raise ValueError(f"terminal_W must be a mapping {{success: zero | value, failure: "
                             f"value | <number>}}, got {self.terminal_W!r}")
        try:
            self.terminal_W.validate()
        except ValueError as exc:
            raise ValueError(f"terminal_W.{exc}") from None
        for name, cls in (("beta_schedule", BetaScheduleSettings), ("explore", ExploreSettings)):
            sub = getattr(self, name)
            if not isinstance(sub, cls):
                raise ValueError(f"{name} must be a mapping of {cls.__name__} fields, got {sub!r}")
            try:
                sub.validate()
            except ValueError as exc:
                raise ValueError(f"{name}.{exc}") from None
        if self.explore.guide != "none":
            if self.algo != "sac":
                raise ValueError(f"explore.guide={self.explore.guide!r} needs algo 'sac' (it fills "
                                 f"the replay buffer); got algo {self.algo!r}")
            if self.explore.potential is None and self.shaping == "none":
                raise ValueError("explore.potential must name the W the guide descends (e.g. "
                                 "'reach' or 'dclf') when shaping is 'none'")
            warm = self.sac.init_random_frames if isinstance(self.sac, SACSettings) else 0
            if self.explore.handover_steps and self.explore.handover_until <= warm:
                raise ValueError(f"explore.handover_until ({self.explore.handover_until}) must "
                                 f"exceed sac.init_random_frames ({warm}) when "
                                 f"explore.handover_steps > 0")
        if self.beta_schedule.kind != "constant" and self.shaping == "none":
            raise ValueError(f"beta_schedule.kind={self.beta_schedule.kind!r} needs a shaping "
                             f"kind other than 'none'")
        if isinstance(self.sac, SACSettings):
            self.sac.validate()
        if isinstance(self.ppo, PPOSettings):
            self.ppo.validate()
        if self.algo == "sac" and isinstance(self.sac, SACSettings) \
                and self.frames < self.sac.init_random_frames:
            raise ValueError(f"frames ({self.frames}) is below sac.init_random_frames "
                             f"({self.sac.init_random_frames}): no gradient update would ever "
                             f"happen (SAC learns once that many random frames are collected); "
                             f"raise rl.frames or lower rl.sac.init_random_frames")
        if self.algo == "ppo" and isinstance(self.ppo, PPOSettings) \
                and self.frames < self.ppo.frames_per_batch:
            raise ValueError(f"frames ({self.frames}) is below one PPO batch "
                             f"(ppo.frames_per_batch = {self.ppo.frames_per_batch}): the run would "
                             f"train a whole batch anyway; raise rl.frames or lower "
                             f"rl.ppo.frames_per_batch")
        return self

    def idle_settings(self) -> list[tuple[str, str]]:
        """The settings given a value that has no effect in this run: ``[(field, what would make
        it count), …]`` (``field`` below ``rl``, e.g. ``"beta_schedule.until"``). ``ndclf train``
        refuses them (:func:`ndclf.rl.run.check_rl_settings`); a study whose shared overrides
        make one idle for a variant warns once instead. A setting at its default is never idle.

        * ``beta_schedule.until`` with ``beta_schedule.kind: constant``;
        * ``combine`` with a shaping kind that combines nothing (``none``, ``clvf``,
          ``reach_full``); ``combine_temperature`` unless the combination is ``smoothmax``
          (``combine: smoothmax``, or ``combine`` unset on a DCLF kind whose fit recorded it);
        * ``shaping_mode: potential`` with ``shaping: none``;
        * any ``explore`` field with ``explore.guide: none``.
        """
        out = []
        kinds = ", ".join(k for k in SHAPINGS if KIND_COMBINE[k] is not None)
        if self.beta_schedule.kind == "constant" and self.beta_schedule.until != 0:
            out.append(("beta_schedule.until", "it counts only with beta_schedule.kind "
                                               "'linear' or 'exponential'"))
        nothing = KIND_COMBINE.get(self.shaping, "sum") is None
        if self.combine is not None and nothing:
            out.append(("combine", f"shaping {self.shaping!r} combines nothing; it counts with "
                                   f"shaping {kinds}"))
        defaults = RLSettings.__dataclass_fields__
        if self.combine_temperature != defaults["combine_temperature"].default and (
                nothing or (self.combine or KIND_COMBINE.get(self.shaping)) != "smoothmax"
                and not (self.combine is None and self.shaping.startswith("dclf"))):
            out.append(("combine_temperature", "it counts only with combine: smoothmax (and a "
                                               f"shaping kind that combines: {kinds})"))
        if self.shaping == "none" and self.shaping_mode != "difference":
            out.append(("shaping_mode", "it counts only with a shaping kind other than 'none'"))
        if self.explore.guide == "none":
            base = ExploreSettings()
            for f in ("potential", "noise", "handover_steps", "handover_until", "qp_gamma"):
                if getattr(self.explore, f) != getattr(base, f):
                    out.append((f"explore.{f}", "it counts only with explore.guide 'greedy' or "
                                                "'qp'"))
        return out

    @property
    def run_name(self) -> str:
        """The run's folder name below the experiment: ``<algo>-<shaping>-seed<k>`` with the
        kind's default combination (``combine`` None, or ``"sum"``; for ``"reach"``, whose default
        is ``"max"``, None or ``"max"``), else ``<algo>-<shaping>-<combine>-seed<k>`` (e.g.
        ``sac-dclf-max-seed0``), so runs that differ only in ``combine`` get separate folders."""
        # kinds with nothing to combine name an explicit "sum" like None (the layout before
        # KIND_COMBINE said None for them)
        if self.combine is None or self.combine == (default_combine(self.shaping) or "sum"):
            return f"{self.algo}-{self.shaping}-seed{self.seed}"
        return f"{self.algo}-{self.shaping}-{self.combine}-seed{self.seed}"

    def to_dict(self) -> dict:
        """JSON-serializable copy of the fields (nested sections as dicts)."""
        return asdict(self)
