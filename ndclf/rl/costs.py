"""Memory estimates of one RL run, before it starts (``ndclf train`` and ``ndclf study``).

A run holds, at once: the SAC replay buffer (``rl.sac.buffer_size`` transitions), the batch of
training envs (``rl.num_envs``) and the batch the collector fills (``frames_per_batch``), and
the evaluation envs (``rl.eval_episodes``, run as one batch, with their trajectories for the
TensorBoard picture). :func:`run_costs` estimates each in bytes from the system's state and
control dimensions (float32, a stated count of values per item, rounded up);
:func:`check_run_costs` refuses a run whose estimate exceeds the memory this machine has
available, naming the setting of the largest part, before anything is written (a run folder
left holding only ``config.yaml``, or an allocation error part-way, otherwise).
"""

from __future__ import annotations

from typing import Optional

from ndclf.rl.run_config import RunConfig
from ndclf.validation import ConfigError

#: bytes of one value (the envs and buffers are float32)
ITEM = 4


def _dims(cfg: RunConfig) -> Optional[tuple[int, int]]:
    """(state dimension n, control dimension m) of the config's system; None for a system the
    registry does not know (a test's own env factory): no estimate then."""
    from ndclf.systems import get_system
    try:
        system = get_system(cfg.system)
    except Exception:  # noqa: BLE001 - SystemSpecError, a user's file failing: not estimated
        return None
    return int(system.state_dim), int(system.control_dim)


def run_costs(cfg: RunConfig) -> dict:
    """``{part: (bytes, setting, how)}`` of one run (module docstring; empty for a system the
    registry does not know): ``replay`` (SAC only;
    ``buffer_size`` × (2 observations of ≤ 2n + 2 values, the action, reward and flags)),
    ``envs`` (``num_envs`` × 16n + 4m + 32 values: states, observations, next step, RK4 stages,
    shaping), ``batch`` (``frames_per_batch`` collected transitions of 8n + 2m + 16 values) and
    ``evaluation`` (``eval_episodes`` envs as ``envs``, plus their trajectories, ``max_steps`` ×
    n values each, for the TensorBoard picture)."""
    rl = cfg.rl
    dims = _dims(cfg)
    if dims is None:
        return {}
    n, m = dims
    obs = 2 * n + 2
    env_values = 16 * n + 4 * m + 32
    out = {}
    if rl.algo == "sac":
        out["replay"] = (rl.sac.buffer_size * (2 * obs + m + 4) * ITEM, "rl.sac.buffer_size",
                         f"{rl.sac.buffer_size:,} transitions")
    fpb = rl.sac.frames_per_batch if rl.algo == "sac" else rl.ppo.frames_per_batch
    out["envs"] = (rl.num_envs * env_values * ITEM, "rl.num_envs", f"{rl.num_envs:,} envs")
    out["batch"] = (fpb * (8 * n + 2 * m + 16) * ITEM, f"rl.{rl.algo}.frames_per_batch",
                    f"{fpb:,} transitions")
    steps = getattr(getattr(cfg, "env_settings", None), "max_steps", None) or 1000
    traj = int(steps) * n if rl.tb_images else 0
    out["evaluation"] = (rl.eval_episodes * (env_values + traj) * ITEM, "rl.eval_episodes",
                         f"{rl.eval_episodes:,} episodes")
    return out


def cost_line(costs: dict) -> str:
    """The estimate as one line: ``replay ~1.2 MB (10,000 transitions), …, total ~2 MB``."""
    from ndclf.resources import bytes_text
    parts = [f"{k} ~{bytes_text(b)} ({how})" for k, (b, _, how) in costs.items()]
    total = sum(b for b, _, _ in costs.values())
    return "memory estimate: " + ", ".join(parts) + f"; total ~{bytes_text(total)}"


def check_run_costs(cfg: RunConfig, available: Optional[int] = None) -> dict:
    """:func:`run_costs`, refused when the total exceeds the memory available on
    ``rl.device`` (``available`` bytes; default :func:`ndclf.resources.available_memory`).
    Returns the costs.

    Raises:
        ConfigError: ``<setting of the largest part>: …`` with every figure.
    """
    from ndclf.resources import available_memory, bytes_text
    costs = run_costs(cfg)
    have = available if available is not None else available_memory(cfg.rl.device)
    total = sum(b for b, _, _ in costs.values())
    if have is not None and total > have:
        part, (b, setting, how) = max(costs.items(), key=lambda kv: kv[1][0])
        raise ConfigError(f"{setting}: the run would need ~{bytes_text(total)}, more than the "
                          f"{bytes_text(have)} this machine has available on {cfg.rl.device}; "
                          f"the largest part is the {part} (~{bytes_text(b)}, {how}); lower "
                          f"{setting}. {cost_line(costs)}")
    return costs
