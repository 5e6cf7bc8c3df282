"""The study's TensorBoard HParams folder (ndclf.study.hparams), written by ``summarize`` from
recorded runs and read back with TensorBoard's EventAccumulator and hparams metadata parsers.
The records are constructed (no training), so this runs in about a second."""

from pathlib import Path

import pytest
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.plugins.hparams import metadata

from ndclf.config import load_config, to_dict
from ndclf.study import results as res
from ndclf.study.hparams import hparams_dir
from ndclf.study.runner import plan_study, summarize

REPO = Path(__file__).resolve().parents[2]
VARIANTS = ("none-g0.99", "dclf-g0.9")


def _config(root: Path) -> Path:
    data = {
        "experiment": "tiny", "system": "dubins",
        "checkpoint_dir": str(REPO / "checkpoints" / "dubins"),
        "output_dir": str(root / "outputs"),
        "rl": {"algo": "sac", "shaping": "dclf", "beta": 5.0, "frames": 300, "num_envs": 4,
               "log_dir": str(root / "runs"), "env": {"max_steps": 40},
               "sac": {"init_random_frames": 100}},  # below rl.frames: the runs learn
        "study": {"seeds": 2, "bootstrap_reps": 50, "results_dir": str(root / "res" / "dubins"),
                  "criterion": {"metric": "success_rate", "threshold": 0.9},
                  "variants": [
                      {"name": VARIANTS[0], "overrides": {"rl.shaping": "none",
                                                          "rl.gamma": 0.99}},
                      {"name": VARIANTS[1], "overrides": {"rl.shaping": "dclf", "rl.gamma": 0.9,
                                                          "rl.sac.actor_lr": 1e-3},
                       "baseline": VARIANTS[0]}]}}
    path = root / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


#: success rates at 100, 200, 300 frames per (variant, seed)
SUCCESS = {(VARIANTS[0], 0): [0.0, 0.5, 0.95], (VARIANTS[0], 1): [0.0, 0.1, 0.2],
           (VARIANTS[1], 0): [0.9, 1.0, 1.0], (VARIANTS[1], 1): [0.5, 0.95, 0.85]}


def _record(spec) -> dict:
    cfg = load_config(spec.config_path, list(spec.overrides))
    evals = [{"frames": f, "sim_seconds": f * 0.01, "episodes": f // 50, "wall_time": 1.0,
              "success_rate": s, "mean_return": -10 + 10 * s}
             for f, s in zip((100, 200, 300), SUCCESS[(spec.variant, spec.seed)])]
    return {"variant": spec.variant, "seed": spec.seed, "system": "dubins",
            "config": to_dict(cfg),
            "result": {"finished": True, "total_frames": 300, "dt": 0.01, "wall_time": 3.0,
                       "evals": evals, "final_eval": evals[-1]}}


@pytest.fixture()
def summarized(tmp_path):
    path = _config(tmp_path)
    plan = plan_study(str(path), preflight_runs=False)
    for spec in plan.pending:
        res.write_run(plan.results_dir, _record(spec))
    plan = plan_study(str(path), preflight_runs=False)
    assert not plan.pending and len(plan.finished) == 4
    summarize(plan, plots=False)
    return plan


def _accumulator(folder: Path) -> EventAccumulator:
    acc = EventAccumulator(str(folder), size_guidance={"tensors": 0, "scalars": 0})
    acc.Reload()
    return acc


def _content(acc, tag):
    """The hparams plugin's content of ``tag`` (how TensorBoard's HParams plugin reads it)."""
    return acc.PluginTagToContent(metadata.PLUGIN_NAME)[tag]


def test_summary_writes_one_hparams_session_per_run(summarized):
    folder = hparams_dir(summarized)
    assert folder == Path(summarized.log_root) / "hparams" / "tiny"
    top = _accumulator(folder)
    assert list(top.PluginTagToContent(metadata.PLUGIN_NAME)) == [metadata.EXPERIMENT_TAG]
    exp = metadata.parse_experiment_plugin_data(_content(top, metadata.EXPERIMENT_TAG))
    names = [h.name for h in exp.hparam_infos]
    assert {"variant", "seed", "algo", "shaping", "combine", "gamma", "beta",
            "rl.sac.actor_lr"} <= set(names)
    variant_info = exp.hparam_infos[names.index("variant")]
    assert sorted(v.string_value for v in variant_info.domain_discrete.values) == sorted(VARIANTS)
    assert [m.name.tag for m in exp.metric_infos] == [
        "study/steps_to_criterion", "study/met_criterion", "study/final_success_rate",
        "study/final_return"]

    sessions = sorted(p.relative_to(folder).as_posix() for p in folder.glob("*/seed*"))
    assert sessions == sorted(f"{v}/seed{s}" for v in VARIANTS for s in (0, 1))
    steps, hp = {}, {}
    for run in sessions:
        acc = _accumulator(folder / run)
        tags = acc.PluginTagToContent(metadata.PLUGIN_NAME)
        assert {metadata.SESSION_START_INFO_TAG, metadata.SESSION_END_INFO_TAG} <= set(tags)
        assert set(acc.Tags()["scalars"]) == {m.name.tag for m in exp.metric_infos}
        start = metadata.parse_session_start_info_plugin_data(
            _content(acc, metadata.SESSION_START_INFO_TAG))
        hp[run] = {k: v.string_value or v.number_value for k, v in start.hparams.items()}
        steps[run] = (acc.Scalars("study/steps_to_criterion")[0].value,
                      acc.Scalars("study/met_criterion")[0].value,
                      acc.Scalars("study/final_success_rate")[0].value)
    # the budget (300) for the run that never met 0.9; 0.95 rounds to float32 in the event file
    assert steps == {f"{VARIANTS[0]}/seed0": (300, 1, pytest.approx(0.95)),
                     f"{VARIANTS[0]}/seed1": (300, 0, pytest.approx(0.2)),
                     f"{VARIANTS[1]}/seed0": (100, 1, 1.0),
                     f"{VARIANTS[1]}/seed1": (200, 1, pytest.approx(0.85))}
    assert hp[f"{VARIANTS[1]}/seed1"]["variant"] == VARIANTS[1]
    assert hp[f"{VARIANTS[1]}/seed1"]["seed"] == 1 and hp[f"{VARIANTS[1]}/seed1"]["beta"] == 5.0
    assert hp[f"{VARIANTS[0]}/seed0"]["shaping"] == "none"
    assert hp[f"{VARIANTS[0]}/seed0"]["beta"] == 0  # unshaped: no shaping term
    assert hp[f"{VARIANTS[0]}/seed0"]["rl.sac.actor_lr"] == "none"  # not overridden there


def test_a_second_summary_replaces_the_folder(summarized):
    folder = hparams_dir(summarized)
    summarize(summarized, plots=False)
    assert len(list(folder.glob("events.out.tfevents.*"))) == 1
    assert len(list((folder / VARIANTS[0] / "seed0").glob("events.out.tfevents.*"))) == 1
    assert sorted(p.name for p in folder.parent.iterdir()) == ["tiny"]  # no leftovers
