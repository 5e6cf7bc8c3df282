"""The prepared run (``ndclf.rl.run``): one path from a config to training, each check once.

``ndclf train`` and a study's worker both prepare, lock, record and train; per run, W is loaded
once and the env factory is called twice (the training env, built by the checks and then
trained in, and the evaluation env), never more.
"""

from pathlib import Path

import pytest

import ndclf.rl.envs as envs_module
import ndclf.rl.run as run_module
from ndclf.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[2]
TINY = ["rl.frames=80", "rl.eval_every=80", "rl.eval_episodes=2", "rl.num_envs=2",
        "rl.sac.frames_per_batch=40", "rl.sac.init_random_frames=40", "rl.sac.batch_size=16",
        "rl.sac.hidden=[16,16]", "rl.env.max_steps=20", "rl.progress=false"]


@pytest.fixture
def counted(monkeypatch):
    """Counts of ``make_env`` and ``load_potential`` calls."""
    counts = {"make_env": 0, "load_potential": 0}
    make_env, load_potential = envs_module.make_env, run_module.load_potential

    def counting_make_env(*args, **kwargs):
        counts["make_env"] += 1
        return make_env(*args, **kwargs)

    def counting_load(cfg):
        counts["load_potential"] += 1
        return load_potential(cfg)

    monkeypatch.setattr(envs_module, "make_env", counting_make_env)
    monkeypatch.setattr(run_module, "load_potential", counting_load)
    return counts


def _cfg(tmp_path, *extra):
    return load_config(ROOT / "configs" / "dubins.yaml",
                       [*TINY, f"rl.log_dir={tmp_path / 'runs'}", "rl.shaping=dclf", *extra])


def test_ndclf_train_loads_W_once_and_builds_the_train_env_once(tmp_path, counted):
    from ndclf.commands.train import run_training
    assert run_training(_cfg(tmp_path)) == 0
    assert counted == {"make_env": 2, "load_potential": 1}  # train env + eval env; W once


def test_the_prepared_env_is_the_one_trained_in(tmp_path, counted):
    from ndclf.rl.train import train
    prepared = run_module.prepare(_cfg(tmp_path))
    built = prepared._env
    taken = []
    original = prepared.take_train_env

    def spy():
        env = original()
        taken.append(env)
        return env

    prepared.take_train_env = spy
    with prepared.locked():
        prepared.record()
        result = train(prepared)
    assert taken == [built] and result.frames == 80
    assert counted["make_env"] == 2 and counted["load_potential"] == 1
    assert (prepared.run_dir / "config.yaml").is_file()


def test_prepare_writes_nothing_and_names_the_field(tmp_path, counted):
    with pytest.raises(ConfigError, match=r"rl\.sac\.frames_per_batch \(40\) must be a multiple"):
        run_module.prepare(_cfg(tmp_path, "rl.num_envs=3"))
    prepared = run_module.prepare(_cfg(tmp_path))
    assert not prepared.run_dir.exists()  # checks only; record() writes config.yaml
    from ndclf.rl.train import train
    with pytest.raises(TypeError, match="takes a PreparedRun"):
        train(prepared.cfg)  # a config is prepared first: train(prepare(cfg))


def test_a_study_run_goes_through_the_same_path(tmp_path, counted):
    from ndclf.study.runner import RunSpec, run_one
    cfg_path = ROOT / "configs" / "dubins.yaml"
    overrides = (*TINY, f"rl.log_dir={tmp_path / 'runs'}", "rl.shaping=dclf", "rl.seed=0")
    record = run_one(RunSpec(str(cfg_path), overrides, "v", 0, str(ROOT), 0.0))
    assert record["result"]["finished"]
    assert counted == {"make_env": 2, "load_potential": 1}


def test_a_W_of_another_system_or_dimension_is_named_by_both_callers():
    from types import SimpleNamespace

    import ndclf.commands.control as control
    from ndclf.rl.potentials import potential_mismatch
    from ndclf.systems import get_system

    dubins = get_system("dubins")
    fits = SimpleNamespace(metadata={"system": "dubins"}, state_dim=3)
    other = SimpleNamespace(metadata={"system": "drone"}, state_dim=3)
    wide = SimpleNamespace(metadata={}, state_dim=10)
    assert potential_mismatch(fits, dubins) is None
    assert "made for system 'drone'" in potential_mismatch(other, dubins)
    assert "10-dimensional" in potential_mismatch(wide, dubins)
    cfg = SimpleNamespace(checkpoint_path="ck")
    for W, match in [(other, "W was made for system 'drone'"), (wide, "W takes 10-dimensional")]:
        def load_variant(cfg, variant, W=W):
            return W, 0.2, "sum"
        original, control.load_variant = control.load_variant, load_variant
        try:
            with pytest.raises(ValueError, match=rf"--W dclf \(ck\): {match}"):
                control.load_checked(cfg, dubins, "dclf")
        finally:
            control.load_variant = original
