"""docs/howto/run-folder.md names everything a run writes: a tiny shaped SAC run (with a β
schedule and the guide, so that every optional scalar appears) and a tiny PPO run are trained, and
every TensorBoard tag, evals.csv column, result.json key and file of their folders must appear on
the page in backticks. A new tag, column or key without its line on the page fails here."""

from __future__ import annotations

import csv
import json
import re

import pytest

from conftest import ROOT

PAGE = ROOT / "docs" / "howto" / "run-folder.md"
COMMON = ["rl.frames=200", "rl.eval_every=200", "rl.eval_episodes=2", "rl.log_every=1",
          "rl.checkpoint_every=0", "rl.progress=false", "rl.shaping=dclf"]
RUNS = {"sac": ["rl.algo=sac", "rl.sac.init_random_frames=100", "rl.sac.batch_size=16",
                "rl.beta_schedule.kind=linear", "rl.beta_schedule.until=150",
                "rl.explore.guide=greedy", "rl.explore.handover_steps=5",
                "rl.explore.handover_until=150"],
        "ppo": ["rl.algo=ppo", "rl.ppo.frames_per_batch=100", "rl.ppo.minibatch_size=50",
                "rl.ppo.epochs=1"]}


def _tags(run_dir) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    (events,) = run_dir.glob("events.out.tfevents.*")
    acc = EventAccumulator(str(events), size_guidance={"images": 1, "histograms": 1,
                                                       "scalars": 0, "tensors": 1})
    acc.Reload()
    tags = acc.Tags()
    found = set(tags["scalars"]) | set(tags["images"]) | set(tags["histograms"])
    found |= {t.split("/")[0] for t in tags["tensors"]}  # text: `config/text_summary`
    return found


@pytest.mark.parametrize("algo", sorted(RUNS))
def test_page_names_every_tag_column_and_key(algo, tmp_path, monkeypatch):
    from ndclf.commands.train import run_training
    from ndclf.config import load_config
    from ndclf.rl.run import run_dir_for

    monkeypatch.chdir(ROOT)
    cfg = load_config(ROOT / "configs" / "dubins.yaml",
                      [*COMMON, *RUNS[algo], f"rl.log_dir={tmp_path / 'runs'}"])
    assert run_training(cfg) == 0
    run_dir = run_dir_for(cfg)
    page = PAGE.read_text()
    named = set(re.findall(r"`([^`]+)`", page))
    with (run_dir / "evals.csv").open() as fh:
        columns = next(csv.reader(fh))
    record = json.loads((run_dir / "result.json").read_text())
    keys = set(record) | {f"{k}" for k in record["final_eval"]} | set(record["fingerprint"])
    files = {p.name for p in run_dir.iterdir() if not p.name.startswith("events.out")}
    missing = sorted((_tags(run_dir) | set(columns) | keys | files) - named)
    assert not missing, f"docs/howto/run-folder.md does not name: {missing}"
