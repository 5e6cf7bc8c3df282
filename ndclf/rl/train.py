"""One RL run: build the (shaped) env and the agent from a config, train, evaluate, log, checkpoint.

``train(cfg)`` takes an experiment config (``ndclf.config.ExperimentConfig``: it reads
``experiment``, ``system``, ``checkpoint_path``, ``grid_dir`` and ``rl``) and:

1. resolves W for ``rl.shaping`` (neural DCLF from ``<checkpoint_path>``, grid DCLF from the
   subsystem grids, or the full-dimensional CLVF ``<grid_dir>/full.pt``) — missing files raise
   :class:`ShapingSourceError` before any work starts;
2. seeds torch, numpy and Python, builds ``make_env(system, num_envs, rl.env, seed=rl.seed)``
   wrapped in :class:`~ndclf.rl.shaping.DCLFShaping`, and a separate unshaped eval env with
   ``eval_episodes`` copies reseeded identically at every evaluation;
3. collects with TorchRL's ``Collector`` and trains SAC (uniform replay ``LazyTensorStorage``) or
   PPO; evaluates every ``eval_every`` frames, checkpoints every ``checkpoint_every`` frames,
   writes TensorBoard scalars to ``<log_dir>/<experiment>/<algo>-<shaping>-seed<k>/``.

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

import json
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn

from ndclf.rl.checkpoint import (has_checkpoint, load_checkpoint, replay_state, restore_replay,
                                 save_checkpoint, set_rng_state)
from ndclf.rl.evaluation import evaluate
from ndclf.rl.records import resume_state, step_seconds, write_run_record
from ndclf.rl.settings import RLSettings

Tensor = torch.Tensor
EnvFactory = Callable[[int, int], "object"]  # (num_envs, seed) -> EnvBase
REPLAY_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"),
               ("next", "terminated"))
EVAL_SEED_OFFSET = 1_000_003


class ShapingSourceError(FileNotFoundError):
    """The W that ``rl.shaping`` asks for is not on disk (names the missing file and the fix)."""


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
            (over resumes); sim_seconds: ``frames × dt`` of the env, s (NaN if dt is unknown).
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
def run_dir_for(cfg) -> Path:
    """``<rl.log_dir>/<experiment>/<algo>-<shaping>-seed<k>``."""
    return Path(cfg.rl.log_dir) / cfg.experiment / cfg.rl.run_name


def shaping_source(cfg) -> Optional[Path]:
    """The file W is read from for ``cfg.rl.shaping`` (None for ``"none"``)."""
    shaping = cfg.rl.shaping
    if shaping == "none":
        return None
    if shaping in ("dclf", "dclf_grid", "dclf_certified"):
        return Path(cfg.checkpoint_path) / "dclf.json"
    if shaping == "clvf":
        return Path(cfg.grid_dir) / "full.pt"
    if shaping == "reach":
        return Path(cfg.checkpoint_path) / "dclf.json"  # names the subsystems and their states
    if shaping == "reach_full":
        return Path(cfg.grid_dir) / "reach_full.pt"
    raise ValueError(f"rl.shaping must be one of 'none', 'dclf', 'dclf_grid', 'clvf', "
                     f"'dclf_certified', 'reach', 'reach_full'; got {shaping!r}")


def _certified_level(cfg) -> float:
    """c of ``rl.shaping: dclf_certified`` from ``<checkpoint_path>/check.json``."""
    path = Path(cfg.checkpoint_path) / "check.json"
    combine = cfg.rl.combine or json.loads(shaping_source(cfg).read_text()).get("combine", "sum")
    try:
        level = json.loads(path.read_text())["results"]["network"][combine]["certified"]["level"]
    except (FileNotFoundError, KeyError, TypeError, json.JSONDecodeError):
        raise ShapingSourceError(f"rl.shaping='dclf_certified' needs the certified level of the "
                                 f"{combine!r} combination in {path}: run `ndclf check CONFIG`, "
                                 f"or set rl.shaping=dclf") from None
    return math.inf if level is None else float(level)


def check_shaping_source(cfg) -> None:
    """Raise :class:`ShapingSourceError` if the files ``rl.shaping`` needs are missing."""
    path = shaping_source(cfg)
    if path is None or path.is_file():
        kind = {"dclf_grid": ("", "run `ndclf solve CONFIG`"),
                "reach": ("reach_", "run `ndclf control CONFIG --solve-reach`")}.get(cfg.rl.shaping)
        if kind is not None:
            meta = json.loads(path.read_text())
            gdir = Path(cfg.grid_dir)
            missing = [str(gdir / f"{kind[0]}{e['name']}.pt") for e in meta.get("subsystems", [])
                       if not (gdir / f"{kind[0]}{e['name']}.pt").is_file()]
            if missing:
                raise ShapingSourceError(
                    f"rl.shaping={cfg.rl.shaping!r} needs the solved subsystem grids; missing: "
                    f"{', '.join(missing)} ({kind[1]})")
        if cfg.rl.shaping == "dclf_certified":
            _certified_level(cfg)
        return
    fix = {"dclf": "run `ndclf fit CONFIG` (after `ndclf solve CONFIG`)",
           "dclf_grid": "run `ndclf solve CONFIG` and `ndclf fit CONFIG`",
           "dclf_certified": "run `ndclf fit CONFIG` and `ndclf check CONFIG`",
           "reach": "run `ndclf fit CONFIG` and `ndclf control CONFIG --solve-reach`",
           "reach_full": "add a `full_grid:` section and run `ndclf control CONFIG --solve-reach`",
           "clvf": "add a `full_grid:` section and run `ndclf solve CONFIG`"}[cfg.rl.shaping]
    raise ShapingSourceError(f"rl.shaping={cfg.rl.shaping!r} needs {path}, which does not "
                             f"exist: {fix}, or set rl.shaping=none")


def load_potential(cfg) -> Optional[Callable[[Tensor], Tensor]]:
    """W for ``cfg.rl.shaping`` (None for ``"none"``), combined by ``rl.combine`` where it
    applies; neural/grid/control layers imported lazily."""
    check_shaping_source(cfg)
    shaping, combine = cfg.rl.shaping, cfg.rl.combine
    if shaping == "none":
        return None
    if shaping == "dclf":
        from ndclf.neural import load_dclf
        return load_dclf(cfg.checkpoint_path, combine=combine)
    if shaping == "dclf_grid":
        from ndclf.neural import load_grid_dclf
        return load_grid_dclf(cfg.checkpoint_path, grid_dir=cfg.grid_dir, combine=combine)
    if shaping == "dclf_certified":
        from ndclf.control import CertifiedW
        from ndclf.neural import load_dclf
        W = load_dclf(cfg.checkpoint_path, combine=combine)
        return CertifiedW(W, _certified_level(cfg))
    if shaping == "reach":
        from ndclf.grid_solver.value_grid import ValueGrid
        from ndclf.neural.dclf import GridDCLF, read_metadata
        meta = read_metadata(cfg.checkpoint_path)
        grids = [ValueGrid.load(Path(cfg.grid_dir) / f"reach_{e['name']}.pt") for e in meta["subsystems"]]
        return GridDCLF(grids, [e["states"] for e in meta["subsystems"]], meta["state_dim"],
                        combine=combine or "max", names=[e["name"] for e in meta["subsystems"]])
    from ndclf.grid_solver.value_grid import ValueGrid
    name = "reach_full.pt" if shaping == "reach_full" else "full.pt"
    return ValueGrid.load(Path(cfg.grid_dir) / name)


def seed_everything(seed: int) -> None:
    """Seed torch, numpy and Python's ``random``."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def default_env_factory(cfg) -> EnvFactory:
    """``(num_envs, seed) -> make_env(cfg.system, num_envs, cfg.rl.env, device, seed)``."""
    def factory(num_envs: int, seed: int):
        from ndclf.rl.envs import make_env
        return make_env(cfg.system, num_envs, settings=dict(cfg.rl.env), device=cfg.rl.device,
                        seed=seed)
    return factory


def _frames_per_batch(rl: RLSettings) -> int:
    fpb = rl.sac.frames_per_batch if rl.algo == "sac" else rl.ppo.frames_per_batch
    if fpb % rl.num_envs:
        section = f"rl.{rl.algo}.frames_per_batch"
        raise ValueError(f"{section} ({fpb}) must be a multiple of rl.num_envs ({rl.num_envs})")
    return fpb


def preflight(cfg, env_factory: Optional[EnvFactory] = None, check_source: bool = True) -> None:
    """Every check that can fail before work starts (raises ValueError naming the field, or
    :class:`ShapingSourceError`): RL settings, batch sizes against ``num_envs``, the files W is
    read from (if ``check_source``), and the env settings (by building the training env)."""
    cfg.rl.validate()
    _frames_per_batch(cfg.rl)
    if check_source:
        check_shaping_source(cfg)
    (env_factory or default_env_factory(cfg))(cfg.rl.num_envs, cfg.rl.seed)


class _ExplorePolicy(nn.Module):
    """observation → stochastic action of an agent (for the collector)."""

    def __init__(self, agent):
        super().__init__()
        self.agent = agent

    def forward(self, obs: Tensor) -> Tensor:
        return self.agent.act(obs, deterministic=False)


class _Stats:
    """Running sums of per-step statistics between TensorBoard flushes (tensors: no host sync)."""

    def __init__(self, num_envs: int):
        self.running_return = torch.zeros(num_envs)
        self.running_length = torch.zeros(num_envs)
        self.reset()

    def reset(self):
        self.sums: dict[str, Tensor] = {}
        self.count = 0
        self.episode_returns: list[Tensor] = []
        self.episode_lengths: list[Tensor] = []

    def _add(self, key, value):
        self.sums[key] = self.sums[key] + value if key in self.sums else value

    def add_batch(self, batch: TensorDictBase) -> None:
        nxt = batch.get("next")
        env_r = nxt.get("env_reward") if "env_reward" in nxt.keys() else nxt.get("reward")
        self._add("train/env_reward", env_r.sum())
        if "shaping" in nxt.keys():
            dw = nxt.get("delta_W")
            self._add("shaping/term", nxt.get("shaping").sum())
            self._add("shaping/W", nxt.get("W").sum())
            self._add("shaping/delta_W", dw.sum())
            self._add("shaping/delta_W_sq", dw.square().sum())
            self._add("shaping/frac_delta_W_negative", (dw < 0).float().sum())
        self.count += env_r.numel()
        # episode returns of the env reward: batch is (num_envs, T)
        r = env_r.reshape(self.running_return.shape[0], -1)
        done = nxt.get("done").reshape(r.shape)
        for t in range(r.shape[1]):
            self.running_return += r[:, t]
            self.running_length += 1
            d = done[:, t]
            if d.any():
                self.episode_returns.append(self.running_return[d].clone())
                self.episode_lengths.append(self.running_length[d].clone())
                self.running_return[d] = 0.0
                self.running_length[d] = 0.0

    def scalars(self) -> dict[str, float]:
        out = {}
        if self.count:
            for k, v in self.sums.items():
                if k != "shaping/delta_W_sq":
                    out[k] = float(v) / self.count
            if "shaping/delta_W_sq" in self.sums:
                var = float(self.sums["shaping/delta_W_sq"]) / self.count - out["shaping/delta_W"] ** 2
                out["shaping/delta_W_std"] = math.sqrt(max(var, 0.0))
        if self.episode_returns:
            out["train/episode_return"] = float(torch.cat(self.episode_returns).mean())
            out["train/episode_length"] = float(torch.cat(self.episode_lengths).mean())
        return out


def _evaluate_agent(agent, eval_env, rl: RLSettings) -> dict[str, float]:
    """``rl.eval_episodes`` deterministic episodes, as few batched evaluations as the env allows."""
    per = eval_env.batch_size.numel() or 1
    rounds = math.ceil(rl.eval_episodes / per)
    results = [evaluate(eval_env, lambda o: agent.act(o, deterministic=True),
                        seed=rl.seed + EVAL_SEED_OFFSET + i) for i in range(rounds)]
    return {k: float(np.mean([r[k] for r in results])) for k in results[0]}


# ---------------------------------------------------------------------------- the run
def train(cfg, *, resume: bool = False, env_factory: Optional[EnvFactory] = None,
          potential: Optional[Callable[[Tensor], Tensor]] = None) -> TrainResult:
    """Train one run from an experiment config (see module docstring).

    Args:
        cfg: an ``ExperimentConfig`` (only ``experiment``, ``system``, ``checkpoint_path``,
            ``grid_dir`` and ``rl`` are read).
        resume: continue from ``<run_dir>/checkpoint.pt`` (FileNotFoundError if missing).
        env_factory: ``(num_envs, seed) -> EnvBase`` (default: ``ndclf.rl.envs.make_env`` of
            ``cfg.system``); tests use small envs.
        potential: W to shape with (default: loaded for ``cfg.rl.shaping``).
    Returns:
        a :class:`TrainResult`.
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm
    from torchrl.collectors import Collector
    from torchrl.envs import TransformedEnv

    from ndclf.rl.shaping import DCLFShaping

    rl: RLSettings = cfg.rl
    preflight(cfg, env_factory, check_source=potential is None)
    fpb = _frames_per_batch(rl)
    run_dir = run_dir_for(cfg)
    if resume and not has_checkpoint(run_dir):
        raise FileNotFoundError(f"--resume: no checkpoint at {run_dir / 'checkpoint.pt'}")
    if potential is None and rl.shaping != "none":
        potential = load_potential(cfg)
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)
    seed_everything(rl.seed)
    env_factory = env_factory or default_env_factory(cfg)

    env = env_factory(rl.num_envs, rl.seed)
    if potential is not None:
        env = TransformedEnv(env, DCLFShaping(potential, beta=rl.beta, mode=rl.shaping_mode,
                                              gamma=rl.gamma, clip=rl.clip,
                                              terminal_W=rl.terminal_W))
    try:
        eval_env = env_factory(rl.eval_episodes, rl.seed + EVAL_SEED_OFFSET)
    except ValueError:  # envs with one copy only (Lunar Lander): episodes run one by one
        eval_env = env_factory(1, rl.seed + EVAL_SEED_OFFSET)
    obs_dim = env.observation_spec["observation"].shape[-1]
    action_dim = env.action_spec.shape[-1]

    if rl.algo == "sac":
        from torchrl.data import LazyTensorStorage, RandomSampler, ReplayBuffer

        from ndclf.rl.sac import SACAgent
        agent = SACAgent(obs_dim, action_dim, rl.sac, rl.gamma)
        buffer = ReplayBuffer(storage=LazyTensorStorage(rl.sac.buffer_size),
                              sampler=RandomSampler(), batch_size=rl.sac.batch_size)
        updates_per_batch = fpb if rl.sac.updates_per_batch is None else rl.sac.updates_per_batch
    else:
        from ndclf.rl.ppo import PPOAgent
        agent = PPOAgent(obs_dim, action_dim, rl.ppo, rl.gamma)
        buffer = None

    frames, updates = 0, 0
    episodes, wall_before, t_start = 0, 0.0, time.perf_counter()
    dt_env = step_seconds(cfg.system, env)
    evals: list[dict] = []
    if resume:
        state = load_checkpoint(run_dir)
        agent.load_training_state(state["agent"])
        frames, updates = int(state["frames"]), int(state["updates"])
        if buffer is not None:
            restore_replay(buffer, state.get("replay"))
        set_rng_state(state["rng"])
        evals, episodes, wall_before = resume_state(run_dir, frames)
        # fresh episodes after a resume: reseed the env from the run seed and the frame count
        env.set_seed(rl.seed + frames)

    total = math.ceil(rl.frames / fpb) * fpb
    remaining = total - frames
    writer = SummaryWriter(str(run_dir), purge_step=frames if resume else None)
    final_eval: Optional[dict] = None

    def record_meta() -> dict:
        return {"run": rl.run_name, "experiment": cfg.experiment, "system": cfg.system,
                "frames": frames, "total_frames": total, "finished": frames >= total,
                "updates": updates, "episodes": episodes,
                "wall_time": wall_before + time.perf_counter() - t_start,
                "sim_seconds": frames * dt_env, "dt": dt_env, "final_eval": final_eval}

    def log_eval(at_frames: int) -> dict:
        metrics = _evaluate_agent(agent, eval_env, rl)
        for k, v in metrics.items():
            writer.add_scalar(f"eval/{k}", v, at_frames)
        evals.append({"frames": at_frames, "sim_seconds": at_frames * dt_env,
                      "episodes": episodes,
                      "wall_time": wall_before + time.perf_counter() - t_start, **metrics})
        write_run_record(run_dir, evals, {**record_meta(), "final_eval": metrics})
        return metrics

    def checkpoint() -> None:
        replay = None if buffer is None else replay_state(buffer)
        save_checkpoint(run_dir, agent_state=agent.training_state(), frames=frames,
                        updates=updates, replay=replay,
                        extra={"run": rl.run_name, "experiment": cfg.experiment,
                               "total_frames": total, "episodes": episodes,
                               "wall_time": wall_before + time.perf_counter() - t_start})

    if remaining > 0:
        if rl.algo == "sac":
            policy = TensorDictModule(_ExplorePolicy(agent), in_keys=["observation"],
                                      out_keys=["action"])
            init_random = max(0, rl.sac.init_random_frames - frames)
        else:
            policy, init_random = agent.policy, 0
        collector = Collector(env, policy, frames_per_batch=fpb, total_frames=remaining,
                              init_random_frames=init_random or None, device=rl.device,
                              trust_policy=True, auto_register_policy_transforms=False)
        stats = _Stats(rl.num_envs)
        loss_sums: dict[str, Tensor] = {}
        loss_count = 0
        last_log_t, last_log_frames, last_log_updates = time.perf_counter(), frames, updates
        bar = tqdm(total=total, initial=frames, disable=not rl.progress, unit="frame",
                   desc=rl.run_name, dynamic_ncols=True)
        try:
            for batch in collector:
                n_new = batch.numel()
                prev_frames, frames = frames, frames + n_new
                stats.add_batch(batch)
                episodes += int(batch.get(("next", "done")).sum())
                if rl.algo == "sac":
                    buffer.extend(batch.reshape(-1).select(*REPLAY_KEYS))
                    if frames >= rl.sac.init_random_frames:
                        for _ in range(updates_per_batch):
                            out = agent.update(buffer.sample())  # REPLAY_KEYS, TorchRL layout
                            for k, v in out.items():
                                loss_sums[k] = loss_sums[k] + v if k in loss_sums else v
                            loss_count += 1
                        updates += updates_per_batch
                else:
                    out = agent.update(batch)
                    k_up = int(out.pop("num_updates"))
                    for k, v in out.items():
                        loss_sums[k] = loss_sums[k] + v if k in loss_sums else v
                    loss_count += 1
                    updates += k_up
                bar.update(n_new)

                if updates - last_log_updates >= rl.log_every or frames >= total \
                        or rl.algo == "ppo":
                    now = time.perf_counter()
                    dt = max(now - last_log_t, 1e-9)
                    scalars = stats.scalars()
                    names = {"loss_qvalue": "loss/qvalue", "loss_actor": "loss/actor",
                             "loss_alpha": "loss/alpha", "alpha": "train/alpha",
                             "entropy": "train/entropy", "loss_objective": "loss/objective",
                             "loss_critic": "loss/critic", "loss_entropy": "loss/entropy",
                             "kl_approx": "train/kl_approx"}
                    for k, v in loss_sums.items():
                        scalars[names.get(k, f"loss/{k}")] = float(v) / max(loss_count, 1)
                    scalars["perf/fps"] = (frames - last_log_frames) / dt
                    scalars["perf/updates_per_s"] = (updates - last_log_updates) / dt
                    for k, v in scalars.items():
                        writer.add_scalar(k, v, frames)
                    if "train/episode_return" in scalars:
                        bar.set_postfix(ret=f"{scalars['train/episode_return']:.2f}")
                    stats.reset()
                    loss_sums, loss_count = {}, 0
                    last_log_t, last_log_frames, last_log_updates = now, frames, updates

                if rl.eval_every and frames // rl.eval_every > prev_frames // rl.eval_every:
                    final_eval = log_eval(frames)
                    bar.set_postfix(success=f"{final_eval['success_rate']:.2f}")
                if rl.checkpoint_every and \
                        frames // rl.checkpoint_every > prev_frames // rl.checkpoint_every:
                    checkpoint()
                if frames >= total:
                    break
        finally:
            bar.close()
            collector.shutdown()
    if not evals or evals[-1]["frames"] != frames:
        final_eval = log_eval(frames)
    elif final_eval is None:  # resumed after the last evaluation: its record holds the metrics
        final_eval = {k: evals[-1][k] for k in evals[-1] if k not in
                      ("frames", "sim_seconds", "episodes", "wall_time")}
    checkpoint()
    write_run_record(run_dir, evals, record_meta())
    writer.flush()
    writer.close()
    meta = record_meta()
    return TrainResult(run_dir=run_dir, frames=frames, updates=updates, final_eval=final_eval,
                       evals=evals, episodes=episodes, wall_time=meta["wall_time"],
                       sim_seconds=meta["sim_seconds"])
