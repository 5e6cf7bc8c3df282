"""How large the shaping term is against the env's own reward: the scale of β (``ndclf scale``).

:func:`shaping_scale` builds the config's training env exactly as a run does
(:func:`ndclf.rl.loop.build_train_env`: the env of ``cfg.system`` with ``rl.env``, ``RewardSum``
and :class:`~ndclf.rl.shaping.DCLFShaping` with the W of ``rl.shaping`` / ``rl.combine``,
``rl.shaping_mode``, ``rl.gamma`` and ``rl.terminal_W``), with two changes for the measurement:
β = 1 and no clip. It runs episodes with uniformly random actions and reads, per env step, the
env's own reward r (``("next", "env_reward")``) and the shaping term at β = 1,
F₁ = shaped reward − r (``("next", "reward")`` minus ``("next", "env_reward")``), i.e.
F₁ = −(W̄(x') − W(x)) in ``"difference"`` mode and −(γ·W̄(x') − W(x)) in ``"potential"`` mode,
with the terminal rules of :mod:`ndclf.rl.shaping` (W̄ = 0 on a success by default). The term a
run adds at weight β is β·F₁ (then clipped to ±``rl.clip`` when set).

Units: r in reward units per env step; F₁ in units of W per env step (reward units per unit of
β); β* = median|r| / median|F₁| in reward units per unit of W: the weight at which the median
magnitudes of the two terms per step are equal.

Imports: loop and settings of this layer at module level; the env and W lazily.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Optional

import numpy as np
import torch

from ndclf.rl.loop import build_train_env
from ndclf.rl.run_config import RunConfig

Tensor = torch.Tensor
#: safety cap on batched env steps of one measurement (every env shipped truncates far earlier)
MAX_BATCHED_STEPS = 1_000_000


def random_action(spec, generator: torch.Generator) -> Tensor:
    """Uniform random action in a ``Bounded`` action spec: ``low + (high − low)·U[0, 1)``, drawn
    on the CPU as ``torch.rand(spec.shape, generator=generator)`` (float32) and moved to the
    spec's device and dtype."""
    space = getattr(spec, "space", None)
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        raise ValueError(f"ndclf scale draws uniform actions in a bounded (continuous) action "
                         f"spec; this env's action spec is {type(spec).__name__}")
    u = torch.rand(tuple(spec.shape), generator=generator)
    low, high = low.cpu().to(u.dtype), high.cpu().to(u.dtype)
    return (low + (high - low) * u).to(device=spec.device, dtype=spec.dtype)


def collect_steps(cfg: RunConfig, episodes: int = 20, seed: int = 0, *,
                  env_factory: Optional[Callable] = None,
                  potential: Optional[Callable[[Tensor], Tensor]] = None) -> dict:
    """Per-step env rewards and shaping terms at β = 1 of ``episodes`` random-action episodes.

    The env is ``build_train_env(env_factory, rl)`` with ``rl = cfg.rl`` except ``beta = 1``,
    ``clip = None``, ``num_envs = episodes`` and ``seed = seed`` (an env that takes one copy
    only, i.e. whose factory raises ValueError for more, runs the episodes one after the other).
    Each copy runs its episodes with auto-reset; steps after a copy's quota of episodes are
    dropped. Actions: :func:`random_action` with a ``torch.Generator`` seeded by ``seed``, one
    draw of shape ``action_spec.shape`` per batched step.

    Args:
        cfg: an ``ExperimentConfig`` (reads ``system``, ``checkpoint_path``, ``grid_dir``, ``rl``).
        episodes: episodes to measure (>= 1).
        seed: seed of the env's start states and of the actions.
        env_factory: ``(num_envs, seed) -> EnvBase`` (default: the training env factory of ``cfg``).
        potential: W (default: loaded for ``rl.shaping`` as training does).
    Returns:
        ``{"env_reward": (S,) float64, "term": (S,) float64, "episodes": int, "copies": int}``
        with S the steps measured (in step order, copy order within a step).
    Raises:
        ValueError: ``rl.shaping`` is ``"none"``, ``episodes`` < 1, or an unbounded action spec.
        ShapingSourceError: the files W is read from are missing.
        ShapingError: (a ValueError) W is not finite on a visited state.
    """
    from ndclf.potentials import kind_names, load_potential
    from ndclf.rl.run import default_env_factory

    rl = cfg.rl
    if rl.shaping == "none":
        others = ", ".join(k for k in kind_names() if k not in ("none", "dclf"))
        raise ValueError(f"rl.shaping is 'none': the env reward is not shaped, so there is no "
                         f"shaping term to measure; name a W with --set rl.shaping=dclf (or "
                         f"{others})")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if potential is None:
        potential = load_potential(cfg)
    env_factory = env_factory or default_env_factory(cfg)
    measured = dataclasses.replace(rl, beta=1.0, clip=None, num_envs=episodes, seed=int(seed))
    try:
        env = build_train_env(env_factory, measured, potential)
    except ValueError:
        if episodes == 1:
            raise
        measured = dataclasses.replace(measured, num_envs=1)
        env = build_train_env(env_factory, measured, potential)
    copies = max(1, math.prod(env.batch_size))
    quota = torch.full((copies,), episodes // copies, dtype=torch.int64)
    quota[: episodes % copies] += 1
    finished = torch.zeros(copies, dtype=torch.int64)
    generator = torch.Generator().manual_seed(int(seed))
    rewards, terms = [], []
    try:
        td = env.reset()
        for _ in range(MAX_BATCHED_STEPS):
            td.set("action", random_action(env.action_spec, generator))
            td, root = env.step_and_maybe_reset(td)
            nxt = td.get("next")
            r = nxt.get("env_reward").reshape(copies).double().cpu()
            shaped = nxt.get("reward").reshape(copies).double().cpu()
            active = finished < quota
            rewards.append(r[active])
            terms.append((shaped - r)[active])
            finished += (nxt.get("done").reshape(copies).cpu() & active).long()
            if bool((finished >= quota).all()):
                break
            td = root
        else:
            raise RuntimeError(f"{episodes} episodes did not end within {MAX_BATCHED_STEPS} "
                               f"batched steps")
    finally:
        env.close()
    return {"env_reward": torch.cat(rewards), "term": torch.cat(terms), "episodes": episodes,
            "copies": copies}


def shaping_scale(cfg: RunConfig, episodes: int = 20, seed: int = 0, *,
                  env_factory: Optional[Callable] = None,
                  potential: Optional[Callable[[Tensor], Tensor]] = None) -> dict:
    """The magnitudes per step of the env reward and of the shaping term at β = 1, and β*.

    Measured by :func:`collect_steps` (arguments as there; conventions in the module docstring).

    Returns:
        a dict of plain numbers and strings:

        * ``shaping``, ``combine`` (the W's combination, None for a full grid), ``shaping_mode``,
          ``episodes``, ``seed``, ``steps`` (env steps measured, all episodes together);
        * ``env_reward_abs_median``, ``env_reward_abs_mean``: of |r| per step, reward units;
        * ``term_abs_median``, ``term_abs_mean``: of |F₁| per step (shaping term at β = 1),
          units of W;
        * ``beta_star`` = median|r| / median|F₁| (inf when median|F₁| is 0);
        * ``beta``, ``clip``: the config's ``rl.beta`` and ``rl.clip``; ``ratio_at_beta`` =
          median|clip(β·F₁)| / median|r| (inf when median|r| is 0): how the term the config's
          runs add weighs against the env reward (1 at β = β* without a clip).
    """
    if potential is None and cfg.rl.shaping != "none":
        from ndclf.potentials import load_potential
        potential = load_potential(cfg)
    steps = collect_steps(cfg, episodes, seed, env_factory=env_factory, potential=potential)
    r, term = steps["env_reward"].abs(), steps["term"]
    beta, clip = float(cfg.rl.beta), cfg.rl.clip
    at_beta = term * beta
    if clip is not None:
        at_beta = at_beta.clamp(-float(clip), float(clip))
    med_r, med_t = _median(r), _median(term.abs())
    combine = getattr(potential, "combine", None)
    return {
        "shaping": cfg.rl.shaping,
        "combine": combine if combine is not None else cfg.rl.combine,
        "shaping_mode": cfg.rl.shaping_mode,
        "episodes": int(steps["episodes"]),
        "seed": int(seed),
        "steps": int(r.numel()),
        "env_reward_abs_median": med_r,
        "env_reward_abs_mean": float(r.mean()),
        "term_abs_median": med_t,
        "term_abs_mean": float(term.abs().mean()),
        "beta_star": med_r / med_t if med_t > 0 else math.inf,
        "beta": beta,
        "clip": None if clip is None else float(clip),
        "ratio_at_beta": _median(at_beta.abs()) / med_r if med_r > 0 else math.inf,
    }


def _median(x: Tensor) -> float:
    """The median (the mean of the two middle values for an even count, as ``numpy.median``;
    ``torch.median`` would take the lower one)."""
    return float(np.median(x.numpy()))
