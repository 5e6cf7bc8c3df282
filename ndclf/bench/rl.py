"""``ndclf bench rl``: SAC update throughput against Stable-Baselines3, the shaping overhead, and
PPO's training throughput on Lunar Lander against a pinned commit of this repository.

Measured in one process, one thread, at the Dubins SAC config (obs 4, action 1, 2×256 MLPs,
batch 256, replay 1e4, uniform sampling):

* ``ndclf``: one update = sample a batch from TorchRL's ``ReplayBuffer`` + :class:`SACAgent`
  update (critics, actor, α, soft targets);
* ``torchrl``: the same sampling + ``torchrl.objectives.SACLoss`` + Adam + ``SoftUpdate``;
* ``sb3`` (anchor; optional, ``pip install --no-deps stable-baselines3``):
  ``SAC.train(gradient_steps=N)`` with the same sizes.

Shaping overhead (:func:`bench_shaping`): per training frame (``num_envs`` env copies, one update
per frame), what a step of the shaped training env costs over a step of the unshaped one (both
as ``build_train_env`` makes them, stepped like the collector does), against the whole training
step (shaped env step + update). W is the fitted DCLF of ``--checkpoint`` when present, else a
stand-in of the same shape (two 2→64→64→1 networks).

PPO on Lunar Lander (:func:`bench_ppo`): env steps per second of a short training run of
``configs/lunar_lander.yaml`` at ``rl.algo=ppo`` (shaped by its fitted DCLF, the study's PPO
settings: 2048 frames per batch, 10 epochs of minibatches of 128), collection and updates
together, read from the run's own ``perf/fps`` (frames over the wall time between TensorBoard
flushes, one per batch; the evaluation after the loop is not counted). The anchor is the same run
in a tree of ``--ppo-anchor`` (default ``e59c414``, the code before the lean rollout of issue
41; ``git archive`` into a temporary folder), each run in its own process, anchor and this tree in
turn ``--ppo-rounds`` times; the ratio is the median of each round's ratio. Both runs have the
same seed, so their evaluations (``evals.csv`` without ``wall_time``) are also compared: with the
rollout unchanged in distribution and order they must be equal bit for bit.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path


def add_arguments(parser) -> None:
    """Arguments of ``ndclf bench rl``."""
    parser.add_argument("--updates", type=int, default=100,
                        help="updates per timing (each variant timed --repeats times, in turn)")
    parser.add_argument("--warmup", type=int, default=20, help="untimed updates first")
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--num-envs", type=int, default=1,
                        help="env copies per training frame batch for the shaping overhead")
    parser.add_argument("--checkpoint", default="checkpoints/dubins",
                        help="DCLF checkpoint folder for the shaping overhead")
    parser.add_argument("--repeats", type=int, default=5, help="best of this many timings")
    parser.add_argument("--only", choices=["all", "sac", "ppo"], default="all",
                        help="sac: the SAC update and shaping figures; ppo: the Lunar Lander PPO "
                             "throughput against --ppo-anchor")
    parser.add_argument("--ppo-anchor", default="e59c414",
                        help="commit (or an existing folder holding an ndclf tree) that anchors "
                             "the PPO figure; 'none' skips it")
    parser.add_argument("--ppo-frames", type=int, default=6144,
                        help="frames per PPO run (a multiple of 2048 is whole batches)")
    parser.add_argument("--ppo-rounds", type=int, default=2,
                        help="anchor and this tree in turn, this many times")
    parser.add_argument("--ppo-config", default="configs/lunar_lander.yaml")


def _best(fn, n: int, repeats: int) -> float:
    """Best seconds per call of ``fn`` over ``repeats`` timings of ``n`` calls."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best


def _replay(obs_dim, act_dim, size=10_000):
    import torch
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, RandomSampler, ReplayBuffer

    def make(batch_size):
        rb = ReplayBuffer(storage=LazyTensorStorage(size), sampler=RandomSampler(),
                          batch_size=batch_size)
        td = TensorDict(observation=torch.randn(size, obs_dim),
                        action=torch.rand(size, act_dim) * 2 - 1, batch_size=[size])
        td["next"] = TensorDict(observation=torch.randn(size, obs_dim),
                                reward=torch.randn(size, 1),
                                terminated=torch.rand(size, 1) < 0.01, batch_size=[size])
        rb.extend(td)
        return rb
    return make


def make_ndclf(args, obs_dim=4, act_dim=1):
    """A function doing one ndclf SAC update (with replay sampling), warmed up."""
    from ndclf.rl.sac import SACAgent
    from ndclf.rl.settings import SACSettings

    rb = _replay(obs_dim, act_dim)(args.batch_size)
    agent = SACAgent(obs_dim, act_dim, SACSettings(hidden=list(args.hidden),
                                                   batch_size=args.batch_size), 0.99)

    def step():
        s = rb.sample()
        agent.update({"observation": s["observation"], "action": s["action"],
                      "reward": s["next", "reward"], "next_observation": s["next", "observation"],
                      "terminated": s["next", "terminated"]})
    for _ in range(args.warmup):
        step()
    return step


def make_torchrl(args, obs_dim=4, act_dim=1):
    """A function doing one update of TorchRL's SACLoss + Adam + SoftUpdate, warmed up."""
    import torch
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
    from torchrl.objectives import SACLoss, SoftUpdate

    from ndclf.rl.networks import TanhGaussianActor, mlp

    class Q(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = mlp(obs_dim + act_dim, args.hidden, 1)

        def forward(self, o, a):
            return self.net(torch.cat([o, a], -1))

    actor = ProbabilisticActor(
        TensorDictModule(TanhGaussianActor(obs_dim, act_dim, args.hidden),
                         in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=TanhNormal)
    loss = SACLoss(actor, ValueOperator(Q(), in_keys=["observation", "action"]),
                   num_qvalue_nets=2, loss_function="l2", target_entropy=-float(act_dim))
    loss.make_value_estimator(gamma=0.99)
    updater = SoftUpdate(loss, tau=0.005)
    opt = torch.optim.Adam(loss.parameters(), lr=3e-4)
    rb = _replay(obs_dim, act_dim)(args.batch_size)

    def step():
        out = loss(rb.sample())
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        opt.zero_grad()
        total.backward()
        opt.step()
        updater.step()
    for _ in range(args.warmup):
        step()
    return step


def make_sb3(args, obs_dim=4, act_dim=1):
    """A function doing one SB3 SAC gradient step, warmed up; None when SB3 is not installed."""
    try:
        import gymnasium as gym
        import numpy as np
        from stable_baselines3 import SAC
        from stable_baselines3.common.logger import configure
    except ImportError:
        return None

    class Dummy(gym.Env):
        observation_space = gym.spaces.Box(-10, 10, (obs_dim,), dtype=np.float32)
        action_space = gym.spaces.Box(-1, 1, (act_dim,), dtype=np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(obs_dim, np.float32), {}

        def step(self, a):
            return np.zeros(obs_dim, np.float32), 0.0, False, False, {}

    model = SAC("MlpPolicy", Dummy(), buffer_size=10_000, batch_size=args.batch_size,
                learning_starts=0, policy_kwargs={"net_arch": list(args.hidden)}, device="cpu",
                seed=0)
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    for _ in range(2000):
        o = rng.standard_normal((1, obs_dim)).astype(np.float32)
        model.replay_buffer.add(o, o + 0.01, rng.uniform(-1, 1, (1, act_dim)).astype(np.float32),
                                np.array([rng.standard_normal()]), np.array([False]), [{}])
    model.train(gradient_steps=args.warmup, batch_size=args.batch_size)
    return lambda: model.train(gradient_steps=1, batch_size=args.batch_size)


def interleaved_best(fns: dict, n: int, repeats: int) -> dict:
    """Best seconds per call of each function, timing them in turn ``repeats`` times (A B C A B
    C …) so that a load change on a shared machine hits every variant alike."""
    best = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            best[k] = min(best[k], _best(fn, n, 1))
    return best


def bench_shaping(args, update) -> dict:
    """Per-frame cost of the shaping against the whole training step (seconds).

    The envs are those :func:`ndclf.rl.loop.build_train_env` builds for training (Dubins,
    ``--num-envs`` copies, ``RewardSum`` on the env reward), unshaped and shaped by W, stepped
    as the collector steps them (``step_and_maybe_reset`` under ``torch.no_grad``, seeded random
    actions, so episodes end and reset as in training). The shaping overhead is what the shaped
    env's step costs over the unshaped one's; the training step at n envs is one shaped env step
    plus n SAC updates (one per frame, the default ``updates_per_batch``). Also reported: the bare
    env (no transforms; the reference of earlier versions of this benchmark) and the transform's
    ``_step`` alone on a hand-built transition.

    ``update``: a function doing one SAC update (:func:`make_ndclf`); it is timed in the same
    rounds as the env steps, in turn with them (10 updates per timing, 100 env steps). The
    fractions are medians over rounds of each round's own ratio, so that a change of load on a
    shared machine between rounds cancels; the best figures of all rounds are reported too.
    """
    import torch
    from tensordict import TensorDict

    from ndclf.rl.envs import make_env
    from ndclf.rl.loop import build_train_env
    from ndclf.rl.settings import RLSettings
    from ndclf.rl.shaping import DCLFShaping

    source = "stand-in (2 × 2→64→64→1)"
    W = None
    if (Path(args.checkpoint) / "dclf.json").is_file():
        try:
            from ndclf.neural import load_dclf
            W = load_dclf(args.checkpoint)
            source = f"fitted DCLF {args.checkpoint}"
        except Exception as exc:  # noqa: BLE001 - a broken checkpoint falls back to the stand-in
            source += f" (could not load {args.checkpoint}: {exc})"
    if W is None:
        from ndclf.rl.networks import mlp
        nets = [mlp(2, [64, 64], 1) for _ in range(2)]

        def W(x):
            return nets[0](x[:, [0, 2]]).squeeze(-1) + nets[1](x[:, [1, 2]]).squeeze(-1)

    n = args.num_envs
    rl = RLSettings(num_envs=n, seed=0)

    def factory(num_envs, seed):
        return make_env("dubins", num_envs, seed=seed)

    def stepper(env):
        state = {"td": env.reset(), "i": 0}
        gen = torch.Generator().manual_seed(0)
        actions = [torch.rand(n, 1, generator=gen) * 2 - 1 for _ in range(101)]

        @torch.no_grad()  # as the collector's rollout
        def step():
            td = state["td"]
            td.set("action", actions[state["i"] % 101])
            state["i"] += 1
            state["td"] = env.step_and_maybe_reset(td)[1]
        return step
    # many short timings: their best is the least disturbed by other jobs on the cores
    reps, repeats = 100, 3 * args.repeats
    x = torch.randn(n, 3)
    false = torch.zeros(n, 1, dtype=torch.bool)
    root = TensorDict(state=x, W=torch.zeros(n, 1), batch_size=[n])
    nxt = TensorDict(state=x, reward=torch.zeros(n, 1), terminated=false, success=false,
                     failure=false, batch_size=[n])
    transform = DCLFShaping(W)

    @torch.no_grad()
    def transform_step():
        transform._step(root, nxt)
    fns = {"bare": stepper(factory(n, 0)), "unshaped": stepper(build_train_env(factory, rl)),
           "shaped": stepper(build_train_env(factory, rl, potential=W)),
           "transform": transform_step, "update": update}
    calls = {name: 10 if name == "update" else reps for name in fns}
    rounds = {name: [] for name in fns}
    for _ in range(repeats):  # in turn, A B C … A B C …
        for name, fn in fns.items():
            rounds[name].append(_best(fn, calls[name], 1))
    best = {name: min(times) for name, times in rounds.items()}

    def fraction(extra: str, base: str) -> float:
        """Median over rounds of (extra − base env step) / (shaped step + n updates), each
        round's figures timed back to back (robust to the load changing between rounds)."""
        return statistics.median(max(e - b, 0.0) / (s + n * u) for e, b, s, u in zip(
            rounds[extra], rounds[base], rounds["shaped"], rounds["update"]))
    step_total = best["shaped"] + n * best["update"]
    return {"source": source, "env_step_bare": best["bare"],
            "env_step_unshaped": best["unshaped"], "env_step_shaped": best["shaped"],
            "transform_step": best["transform"], "update": best["update"],
            "train_step": step_total,
            "overhead_fraction": fraction("shaped", "unshaped"),
            "over_bare_fraction": fraction("shaped", "bare"),
            "transform_fraction": statistics.median(t / (s + n * u) for t, s, u in zip(
                rounds["transform"], rounds["shaped"], rounds["update"])),
            "best_overhead_fraction": max(best["shaped"] - best["unshaped"], 0.0) / step_total}


#: run in a fresh process with PYTHONPATH = the tree measured; argv: config, frames, log dir
_PPO_RUN = r"""
import json, sys
import torch
from ndclf.config import load_config
from ndclf.rl.run import prepare
from ndclf.rl.train import train
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
torch.set_num_threads(1)
config, frames, log_dir = sys.argv[1], int(sys.argv[2]), sys.argv[3]
cfg = load_config(config, ["rl.algo=ppo", "rl.seed=0", f"rl.frames={frames}", "rl.eval_every=0",
                           "rl.eval_episodes=1", "rl.checkpoint_every=0", "rl.progress=false",
                           "rl.tb_images=false", f"rl.log_dir={log_dir}"])
result = train(prepare(cfg, check_folder=False))
acc = EventAccumulator(str(result.run_dir), size_guidance={"scalars": 0})
acc.Reload()
events = acc.Scalars("perf/fps")
steps = [e.step for e in events]
seconds = sum((b - a) / e.value for a, b, e in zip([0] + steps[:-1], steps, events))
rows = [{k: v for k, v in r.items() if k != "wall_time"} for r in result.evals]
import ndclf
print("BENCH " + json.dumps({"frames": steps[-1], "seconds": seconds, "evals": rows,
                             "package": ndclf.__file__}))
"""


def _anchor_tree(anchor: str, root: Path, tmp: Path) -> Path:
    """A folder holding the anchor's ``ndclf`` package: ``anchor`` itself when it is a folder,
    else ``git archive <anchor>`` of the repository at ``root`` unpacked into ``tmp``."""
    import subprocess
    import tarfile
    if Path(anchor).is_dir():
        return Path(anchor)
    archive = tmp / "anchor.tar"
    subprocess.run(["git", "-C", str(root), "archive", "-o", str(archive), anchor, "ndclf"],
                   check=True, capture_output=True)
    with tarfile.open(archive) as tar:
        tar.extractall(tmp / "anchor", filter="data")
    return tmp / "anchor"


def _anchor_config(anchor: str, root: Path, config: str, tmp: Path) -> str:
    """The config file the anchor's run reads: for an anchor commit and a config inside this
    repository, that file as the anchor commit has it (a config that gained fields since, e.g.
    ``reach.sampled``, would be refused by the anchor's validation), written into ``tmp``; else
    ``config`` itself (an anchor folder, a config outside the repository or not in the commit)."""
    import subprocess
    path = Path(config).resolve()
    if Path(anchor).is_dir() or not path.is_relative_to(root):
        return config
    done = subprocess.run(["git", "-C", str(root), "show",
                           f"{anchor}:{path.relative_to(root).as_posix()}"],
                          capture_output=True, text=True)
    if done.returncode:
        return config
    out = tmp / "anchor_config" / path.name
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(done.stdout)
    return str(out)


def _ppo_run(tree: Path, config: str, frames: int, log_dir: Path) -> dict:
    """One PPO training run of the code in ``tree`` in its own process: ``{"frames",
    "seconds", "evals"}``."""
    import json
    import subprocess
    import sys
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    # -P: the working folder (this tree, where the config's relative paths point) is not put
    # before PYTHONPATH, so the anchor's process imports the anchor's package
    done = subprocess.run([sys.executable, "-P", "-c", _PPO_RUN, config, str(frames),
                           str(log_dir)], capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"PPO run of {tree} failed:\n{done.stderr[-2000:]}")
    line = [x for x in done.stdout.splitlines() if x.startswith("BENCH ")][-1]
    run = json.loads(line[len("BENCH "):])
    if not Path(run["package"]).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"the run meant for {tree} imported {run['package']}")
    return run


def bench_ppo(args) -> dict:
    """Lunar Lander PPO env steps/s of this tree and of ``args.ppo_anchor``, in turn (module
    docstring): ``{"anchor_steps_per_s": [...], "steps_per_s": [...], "ratio" (median of the
    rounds' ratios), "identical" (evaluations equal in every round)}``."""
    import tempfile
    root = Path(__file__).resolve().parents[2]
    config = str(Path(args.ppo_config).resolve())
    with tempfile.TemporaryDirectory(prefix="ndclf-bench-ppo-") as tmp:
        tmp = Path(tmp)
        trees = {"anchor": _anchor_tree(args.ppo_anchor, root, tmp), "new": root}
        configs = {"anchor": _anchor_config(args.ppo_anchor, root, config, tmp), "new": config}
        out = {"anchor": [], "new": []}
        identical = True
        for r in range(args.ppo_rounds):
            runs = {name: _ppo_run(tree, configs[name], args.ppo_frames, tmp / f"{name}{r}")
                    for name, tree in trees.items()}
            for name, run in runs.items():
                out[name].append(run["frames"] / run["seconds"])
            identical &= runs["anchor"]["evals"] == runs["new"]["evals"]
    ratios = [n / a for n, a in zip(out["new"], out["anchor"])]
    return {"anchor_steps_per_s": out["anchor"], "steps_per_s": out["new"],
            "ratio": statistics.median(ratios), "identical": identical,
            "frames": args.ppo_frames}


def _print_ppo(args) -> None:
    ppo = bench_ppo(args)
    fmt = ", ".join
    print(f"PPO on Lunar Lander ({args.ppo_config}, rl.algo=ppo, {ppo['frames']} frames per run, "
          f"collection + updates, 1 thread, each run its own process, in turn):")
    print(f"  anchor {args.ppo_anchor}: {fmt(f'{v:.0f}' for v in ppo['anchor_steps_per_s'])} "
          f"env steps/s")
    print(f"  this tree     : {fmt(f'{v:.0f}' for v in ppo['steps_per_s'])} env steps/s")
    print(f"  this tree / anchor = {ppo['ratio']:.2f}x (median over rounds; target >= 1.5x: "
          f"{'met' if ppo['ratio'] >= 1.5 else 'NOT met'}); evaluations bit-identical: "
          f"{'yes' if ppo['identical'] else 'NO'}")


def main(args) -> int:
    """Entry point of ``ndclf bench rl``: prints the figures and ratios."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if args.only == "ppo":
        _print_ppo(args)
        return 0
    print(f"SAC update throughput, Dubins config: obs 4, action 1, hidden {args.hidden}, "
          f"batch {args.batch_size}, 1 thread")
    fns = {"ndclf": make_ndclf(args), "torchrl": make_torchrl(args)}
    sb3 = make_sb3(args)
    torch.set_num_threads(1)  # SB3 may change it
    if sb3 is not None:
        fns["sb3"] = sb3
    best = interleaved_best(fns, args.updates, args.repeats)
    t_ours, t_trl, t_sb3 = best["ndclf"], best["torchrl"], best.get("sb3")
    print(f"  ndclf fused SAC     : {1 / t_ours:8.1f} updates/s  ({t_ours * 1e3:.2f} ms)")
    print(f"  torchrl SACLoss     : {1 / t_trl:8.1f} updates/s  ({t_trl * 1e3:.2f} ms)  "
          f"ndclf/torchrl = {t_trl / t_ours:.2f}x")
    if t_sb3 is None:
        print("  stable-baselines3   : not installed (pip install --no-deps stable-baselines3)")
    else:
        ratio = t_sb3 / t_ours
        print(f"  stable-baselines3   : {1 / t_sb3:8.1f} updates/s  ({t_sb3 * 1e3:.2f} ms)  "
              f"ndclf/SB3 = {ratio:.2f}x  (target >= 1.5x: {'met' if ratio >= 1.5 else 'NOT met'})")
    sh = bench_shaping(args, fns["ndclf"])
    print(f"Shaping overhead, W = {sh['source']}, {args.num_envs} env(s); training step = one "
          f"shaped env step (collector's step_and_maybe_reset) + {args.num_envs} SAC update(s) "
          f"(batch {args.batch_size}, replay sampling included):")
    print(f"  env step: bare {sh['env_step_bare'] * 1e6:.0f} us, unshaped training env (RewardSum) "
          f"{sh['env_step_unshaped'] * 1e6:.0f} us, shaped {sh['env_step_shaped'] * 1e6:.0f} us; "
          f"transform alone {sh['transform_step'] * 1e6:.0f} us; SAC update (timed in turn "
          f"with these) {sh['update'] * 1e3:.2f} ms; training step {sh['train_step'] * 1e3:.2f} ms")
    print(f"  overhead = {100 * sh['overhead_fraction']:.2f}% of the training step (shaped - "
          f"unshaped env step, median over rounds; target <= 2%: "
          f"{'met' if sh['overhead_fraction'] <= 0.02 else 'NOT met'}); from the best figures "
          f"{100 * sh['best_overhead_fraction']:.2f}%; shaped - bare env "
          f"{100 * sh['over_bare_fraction']:.2f}%; transform alone "
          f"{100 * sh['transform_fraction']:.2f}%")
    if args.only == "all" and args.ppo_anchor != "none":
        _print_ppo(args)
    return 0
