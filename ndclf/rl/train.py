"""One RL run: build the (shaped) env and the agent from a config, train, evaluate, log, checkpoint.

``train(prepared)`` takes a prepared run only (:func:`ndclf.rl.run.prepare`: the experiment
config checked once, W for ``rl.shaping`` loaded once — neural DCLF from ``<checkpoint_path>``,
grid DCLF from the subsystem grids, a reach-time grid or the full-dimensional CLVF, per the table
:mod:`ndclf.rl.potentials` — and the training env built once) and:

1. takes the run folder's lock, seeds torch, numpy and Python;
2. wraps the prepared env (``make_env(system, num_envs, cfg.env_settings, seed=rl.seed)``) with
   TorchRL's ``RewardSum`` (episode returns of the env's reward) and
   :class:`~ndclf.rl.shaping.DCLFShaping`, builds a separate unshaped eval env with
   ``eval_episodes`` copies reseeded identically at every evaluation, and the agent of
   ``rl.algo`` (:func:`ndclf.rl.loop.make_agent`);
3. loops like a CleanRL script: the agent collects a batch (SAC: TorchRL's ``Collector``; PPO:
   its own lean rollout) → updates (SAC from a uniform replay ``LazyTensorStorage``, or PPO
   epochs) → log (TensorBoard scalars to ``<log_dir>/<experiment>/<algo>-<shaping>-seed<k>/``) →
   evaluate every ``eval_every`` frames → checkpoint every ``checkpoint_every`` frames; then a
   last evaluation, checkpoint and the run's records (:mod:`ndclf.rl.records`). This file owns
   the loop; the agents (:mod:`ndclf.rl.agent`) and the leaf pieces of :mod:`ndclf.rl.loop`
   (env building, statistics, evaluation) do not call back into it.

The frame budget is rounded up to a whole number of collector batches, so a resumed run stops at
the same frame count as an uninterrupted one.

TensorBoard tags (x axis: frames): ``train/env_reward``, ``train/episode_return``,
``train/episode_length``, ``shaping/term``, ``shaping/W``, ``shaping/delta_W``,
``shaping/delta_W_std``, ``shaping/frac_delta_W_negative``; SAC ``loss/qvalue``, ``loss/actor``,
``loss/alpha``, ``train/alpha``, ``train/entropy``; PPO ``loss/objective``, ``loss/critic``,
``loss/entropy``, ``train/entropy``, ``train/kl_approx``; ``eval/mean_return``,
``eval/success_rate``, ``eval/final_distance``, ``eval/episode_length``; ``perf/fps``,
``perf/updates_per_s``.
"""

from __future__ import annotations

import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from ndclf.rl.agent import Agent
from ndclf.rl.checkpoint import load_checkpoint, save_checkpoint, set_rng_state
from ndclf.rl.evaluation import record_episodes
from ndclf.rl.fingerprint import run_fingerprint
from ndclf.rl.loop import (EVAL_SEED_OFFSET, REPLAY_KEYS, TrainLog, build_eval_env,
                           build_train_env, crossed, evaluate_agent, make_agent)
from ndclf.rl.records import resume_state, sim_seconds, step_seconds, write_run_record
from ndclf.rl.potentials import load_potential
from ndclf.rl.run import PreparedRun, RunConfig, run_dir_for
from ndclf.rl.run_folder import run_lock
from ndclf.rl.settings import RLSettings
from ndclf.rl.tensorboard import attach as attach_board, log_evaluation

Tensor = torch.Tensor
__all__ = ["train", "TrainResult", "build_guide", "seed_everything", "REPLAY_KEYS",
           "EVAL_SEED_OFFSET"]


@dataclass
class TrainResult:
    """What a run ends with.

    Attributes:
        run_dir: the run's folder (TensorBoard events, checkpoint, config).
        frames: env transitions collected in total; updates: gradient updates in total.
        final_eval: metrics of the last evaluation (see :mod:`ndclf.rl.evaluation`).
        evals: ``[{"frames", "sim_seconds", "episodes", "wall_time", **metrics}, …]`` of every
            evaluation of the run (those before a resume read back from ``evals.csv``; see
            :mod:`ndclf.rl.records`).
        episodes: training episodes finished in total; wall_time: seconds in ``train`` in total
            (over resumes); sim_seconds: ``frames × dt`` of the env, s (NaN if dt is unknown;
            the records then hold None/null, see :func:`ndclf.rl.records.sim_seconds`).
    """

    run_dir: Path
    frames: int
    updates: int
    final_eval: dict
    evals: list = field(default_factory=list)
    episodes: int = 0
    wall_time: float = 0.0
    sim_seconds: float = float("nan")

    def summary_line(self) -> str:
        """``final eval: success_rate=<float> mean_return=<float> frames=<int>``."""
        return (f"final eval: success_rate={self.final_eval['success_rate']:.4f} "
                f"mean_return={self.final_eval['mean_return']:.4f} frames={self.frames}")


# ---------------------------------------------------------------------------- setup helpers
def build_guide(cfg: RunConfig, potential=None):
    """``(controller, action_fn)`` of ``rl.explore`` (None when the guide is
    off): the greedy/QP controller of the W named by ``rl.explore.potential`` (default: the
    shaping W, ``potential`` when already loaded) on ``cfg.system``'s model."""
    import dataclasses

    from ndclf.rl.guide import make_guide
    from ndclf.systems import get_definition

    explore = cfg.rl.explore
    if explore.guide == "none":
        return None
    kind = explore.potential or cfg.rl.shaping
    if potential is None or kind != cfg.rl.shaping:
        combine = cfg.rl.combine if kind == cfg.rl.shaping else None  # the kind's default
        sub = dataclasses.replace(cfg, rl=dataclasses.replace(cfg.rl, shaping=kind,
                                                                combine=combine))
        potential = load_potential(sub)
    definition = get_definition(cfg.system)
    system = definition.system
    gamma = explore.qp_gamma
    if gamma is None:
        meta = getattr(potential, "metadata", None) or {}
        gammas = [float(e["gamma"]) for e in meta.get("subsystems", []) if "gamma" in e]
        gamma = min(gammas) if gammas else float(getattr(cfg.solver, "gamma", 0.2))
    task = samples = None
    if explore.guide == "lookahead":
        from ndclf.control.lookahead import equilibrium_samples
        if definition.task is None:
            raise ValueError(f"rl.explore.guide='lookahead' needs a system with its own task "
                             f"(step map); {cfg.system!r} runs an external env; allowed: "
                             f"greedy, qp")
        task = definition.make_task(cfg.env_settings)
        samples = equilibrium_samples(system, cfg.reach.control_samples)
    return (make_guide(potential, system, explore.guide, gamma, task=task, samples=samples),
            definition.action_of_control())


def seed_everything(seed: int) -> None:
    """Seed torch, numpy and Python's ``random``."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


@dataclass
class _Counters:
    """Where a run stands: frames (env transitions) and gradient updates so far, training
    episodes finished, the evaluation records, the last evaluation's metrics, and the clock
    (``wall_before``: seconds spent before a resume; ``t_start``: ``perf_counter`` at start)."""

    frames: int = 0
    updates: int = 0
    episodes: int = 0
    wall_before: float = 0.0
    t_start: float = field(default_factory=time.perf_counter)
    evals: list = field(default_factory=list)
    final_eval: Optional[dict] = None

    def wall_time(self) -> float:
        """Seconds in ``train`` so far, over resumes."""
        return self.wall_before + time.perf_counter() - self.t_start


def _resume(run_dir: Path, agent: Agent, env, rl: RLSettings) -> _Counters:
    """Restore agent, replay buffer, RNG and counters from ``<run_dir>/checkpoint.pt`` (and the
    records beside it); the env starts fresh episodes, reseeded from the run seed and frames."""
    state = load_checkpoint(run_dir)
    agent.load_state_dict(state)
    set_rng_state(state["rng"])
    frames = int(state["frames"])
    evals, episodes, wall_before = resume_state(run_dir, frames)
    env.set_seed(rl.seed + frames)
    return _Counters(frames=frames, updates=int(state["updates"]), episodes=episodes,
                     wall_before=wall_before, evals=evals)


def _record_meta(cfg: RunConfig, run: _Counters, total: int, dt_env: Optional[float]) -> dict:
    """The ``result.json`` fields (see :mod:`ndclf.rl.records`) of the run so far, with the
    run's fingerprint (:func:`ndclf.rl.fingerprint.run_fingerprint`, computed once per run)."""
    return {"run": cfg.rl.run_name, "experiment": cfg.experiment, "system": cfg.system,
            "frames": run.frames, "total_frames": total, "finished": run.frames >= total,
            "updates": run.updates, "episodes": run.episodes, "wall_time": run.wall_time(),
            "sim_seconds": sim_seconds(run.frames, dt_env), "dt": dt_env,
            "final_eval": run.final_eval, "fingerprint": run_fingerprint(cfg)}


def _evaluate(cfg: RunConfig, run: _Counters, agent: Agent, eval_env, writer, total: int,
              dt_env: Optional[float]) -> dict:
    """Evaluate the agent at ``run.frames``: TensorBoard ``eval/*``, a row of ``evals.csv`` and
    ``result.json`` rewritten; sets and returns ``run.final_eval``."""
    with record_episodes(cfg.rl.tb_images) as episodes:  # the visited states, for the picture
        metrics = evaluate_agent(agent, eval_env, cfg.rl)
    for k, v in metrics.items():
        writer.add_scalar(f"eval/{k}", v, run.frames)
    run.evals.append({"frames": run.frames, "sim_seconds": sim_seconds(run.frames, dt_env),
                      "episodes": run.episodes, "wall_time": run.wall_time(), **metrics})
    run.final_eval = metrics
    write_run_record(run_dir_for(cfg), run.evals, _record_meta(cfg, run, total, dt_env))
    log_evaluation(writer, run.frames, episodes, metrics)  # eval/trajectories (rl.tb_images)
    return metrics


def _checkpoint(cfg: RunConfig, run: _Counters, agent: Agent, total: int) -> None:
    """Write ``checkpoint.pt`` (agent, replay buffer, RNG, counters) atomically."""
    state = agent.state_dict()
    save_checkpoint(run_dir_for(cfg), agent_state=state["agent"], frames=run.frames,
                    updates=run.updates, replay_buffer=state["replay_buffer"],
                    extra={"run": cfg.rl.run_name, "experiment": cfg.experiment,
                           "total_frames": total, "episodes": run.episodes,
                           "wall_time": run.wall_time()})


def _log_mechanisms(writer, agent: Agent, rl: RLSettings, frames: int) -> None:
    """``shaping/beta`` (β·s(t), with a β schedule) and ``explore/guided_fraction`` (share of
    the steps since the last flush chosen by the guide)."""
    if agent.scheduled:
        writer.add_scalar("shaping/beta", rl.beta * rl.beta_schedule.factor(frames), frames)
    if agent.guided_policy is not None:
        writer.add_scalar("explore/guided_fraction", agent.guided_policy.guided_fraction(),
                          frames)


# ---------------------------------------------------------------------------- the run
def train(prepared: PreparedRun) -> TrainResult:
    """Train one prepared run (see module docstring), holding the run folder's lock
    (:func:`ndclf.rl.run_folder.run_lock`; re-entrant, so ``ndclf train`` and the study's
    workers, which take it first to record the config, keep it).

    Args:
        prepared: a :class:`~ndclf.rl.run.PreparedRun` (:func:`ndclf.rl.run.prepare`: checked,
            W loaded, training env built; its ``resume`` continues from
            ``<run_dir>/checkpoint.pt``).
    Returns:
        a :class:`TrainResult`.
    Raises:
        TypeError: ``prepared`` is not a PreparedRun (a config: ``train(prepare(cfg))``).
        RunFolderError: another process trains in the run folder.
    """
    if not isinstance(prepared, PreparedRun):
        raise TypeError(f"train() takes a PreparedRun, got {type(prepared).__name__}: prepare "
                        f"the config first, train(ndclf.rl.run.prepare(cfg, resume=..., "
                        f"env_factory=..., potential=...))")
    with run_lock(prepared.run_dir):
        return _train_locked(prepared)


def _train_locked(prepared: PreparedRun) -> TrainResult:
    """The run itself: build; collect → update → log → evaluate → checkpoint; records out."""
    from torch.utils.tensorboard import SummaryWriter

    from ndclf.progress import progress_bar

    cfg, resume, potential = prepared.cfg, prepared.resume, prepared.potential
    rl: RLSettings = cfg.rl
    run_dir = prepared.run_dir
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)
    seed_everything(rl.seed)

    # build: envs, agent (+ replay buffer), counters, writer
    env = build_train_env(prepared.env_factory, rl, potential, env=prepared.take_train_env())
    eval_env = build_eval_env(prepared.env_factory, rl)
    guide = build_guide(cfg, potential)
    if guide is not None:  # the hand-over reads the env's step counter when it writes one
        guide = (*guide, "episode_step" in env.observation_spec.keys())
    agent = make_agent(rl, env.observation_spec["observation"].shape[-1],
                       env.action_spec.shape[-1], guide=guide)
    run = _resume(run_dir, agent, env, rl) if resume else _Counters()
    dt_env = step_seconds(cfg.system, env)
    fpb = agent.frames_per_batch
    total = math.ceil(rl.frames / fpb) * fpb
    writer = SummaryWriter(str(run_dir), purge_step=run.frames if resume else None)
    attach_board(writer, cfg, potential, step=run.frames)  # config text; pictures at evaluations

    if run.frames < total:
        batches = agent.collect(env, run.frames, total)
        log = TrainLog(writer, rl.num_envs, run.frames, run.updates, log_every=rl.log_every,
                       every_batch=agent.flush_every_batch)
        bar = progress_bar(total=total, initial=run.frames, disable=not rl.progress,
                           unit="frame", desc=rl.run_name, dynamic_ncols=True)
        try:
            for batch in batches:                                      # collect
                before = run.frames
                run.frames += batch.numel()
                run.episodes += int(batch.get(("next", "done")).sum())
                losses, n_updates = agent.update(batch, run.frames)    # update
                run.updates += n_updates
                log.add(batch, losses)
                bar.update(batch.numel())
                if log.due(run.frames, run.updates, total):            # log
                    scalars = log.flush(run.frames, run.updates)
                    _log_mechanisms(writer, agent, rl, run.frames)
                    if "train/episode_return" in scalars:
                        bar.set_postfix(ret=f"{scalars['train/episode_return']:.2f}")
                if crossed(before, run.frames, rl.eval_every):         # evaluate
                    metrics = _evaluate(cfg, run, agent, eval_env, writer, total, dt_env)
                    bar.set_postfix(success=f"{metrics['success_rate']:.2f}")
                if crossed(before, run.frames, rl.checkpoint_every):   # checkpoint
                    _checkpoint(cfg, run, agent, total)
                if run.frames >= total:
                    break
        finally:
            bar.close()
            batches.close()

    # the end: a last evaluation (unless one was made at this frame count), checkpoint, records
    if not run.evals or run.evals[-1]["frames"] != run.frames:
        _evaluate(cfg, run, agent, eval_env, writer, total, dt_env)
    elif run.final_eval is None:  # resumed after the last evaluation: its record holds the metrics
        run.final_eval = {k: run.evals[-1][k] for k in run.evals[-1]
                          if k not in ("frames", "sim_seconds", "episodes", "wall_time")}
    _checkpoint(cfg, run, agent, total)
    meta = _record_meta(cfg, run, total, dt_env)
    write_run_record(run_dir, run.evals, meta)
    writer.flush()
    writer.close()
    return TrainResult(run_dir=run_dir, frames=run.frames, updates=run.updates,
                       final_eval=run.final_eval, evals=run.evals, episodes=run.episodes,
                       wall_time=meta["wall_time"],
                       sim_seconds=float("nan") if meta["sim_seconds"] is None
                       else meta["sim_seconds"])
