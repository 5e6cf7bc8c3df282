"""TensorBoard beyond scalars (ndclf.rl.tensorboard): read back with TensorBoard's own
EventAccumulator — the evaluation picture (an image of the stated size), the histograms, the
config text — and the evaluation's recorded states, which must leave its metrics unchanged."""

import io
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from ndclf.figures import IMAGE_SIZE
from ndclf.rl.envs import make_env, make_env_settings
from ndclf.rl.evaluation import evaluate, record_episodes
from ndclf.rl.settings import RLSettings, SACSettings
from ndclf.rl.tensorboard import (CONFIG_TAG, HISTOGRAM_TAGS, TRAJECTORY_TAG, slice_values,
                                  slice_view)
from ndclf.rl.run import prepare
from ndclf.rl.train import train as _train


def train(cfg, **kw):
    """A run of a config: prepared (without the run-folder check), then trained."""
    return _train(prepare(cfg, check_folder=False, **kw))

from ndclf.systems import StateSlice, get_definition


def W(x):
    """A stand-in potential on Dubins states: distance of (x₁, x₂) to the goal."""
    return x[:, :2].norm(dim=-1)


def _cfg(tmp_path, frames=240, **rl_kw):
    rl = RLSettings(algo="sac", shaping="dclf", beta=5.0, gamma=0.9, frames=frames, num_envs=4,
                    eval_every=120, eval_episodes=4, checkpoint_every=0, log_every=10,
                    log_dir=str(tmp_path / "runs"), progress=False, env={"max_steps": 40},
                    sac=SACSettings(hidden=[16], batch_size=16, buffer_size=500,
                                    frames_per_batch=40, init_random_frames=80), **rl_kw)
    return SimpleNamespace(experiment="test", system="dubins", checkpoint_path=tmp_path / "ck",
                           grid_dir=tmp_path / "grids", rl=rl,
                           env_settings=make_env_settings("dubins", rl.env))


def _events(run_dir: Path) -> EventAccumulator:
    acc = EventAccumulator(str(run_dir), size_guidance={"images": 0, "histograms": 0,
                                                        "tensors": 0, "scalars": 0})
    acc.Reload()
    return acc


@pytest.fixture(scope="module")
def shaped_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tb")
    return train(_cfg(tmp), potential=W)


def test_each_evaluation_writes_a_trajectory_image_of_the_stated_size(shaped_run):
    from PIL import Image

    acc = _events(shaped_run.run_dir)
    assert TRAJECTORY_TAG in acc.Tags()["images"]
    images = acc.Images(TRAJECTORY_TAG)
    assert [im.step for im in images] == [e["frames"] for e in shaped_run.evals] == [120, 240]
    for im in images:
        assert (im.width, im.height) == IMAGE_SIZE
        decoded = Image.open(io.BytesIO(im.encoded_image_string))
        assert decoded.format == "PNG" and decoded.size == IMAGE_SIZE
        pixels = np.asarray(decoded.convert("RGB"))
        assert pixels.std() > 10  # a picture, not a blank canvas


def test_histograms_of_the_collected_batches(shaped_run):
    acc = _events(shaped_run.run_dir)
    assert set(HISTOGRAM_TAGS) <= set(acc.Tags()["histograms"])
    for tag in HISTOGRAM_TAGS:
        first = acc.Histograms(tag)[0]
        # the first histogram (the first flush after SAC's 80 random frames) holds every
        # transition collected up to it: one value per frame
        assert first.histogram_value.num == first.step
        assert math.isfinite(first.histogram_value.sum)


def test_config_text(shaped_run):
    acc = _events(shaped_run.run_dir)
    tag = f"{CONFIG_TAG}/text_summary"
    assert tag in acc.Tags()["tensors"]
    assert acc.SummaryMetadata(tag).plugin_data.plugin_name == "text"
    text = acc.Tensors(tag)[0].tensor_proto.string_val[0].decode()
    assert "shaping: dclf" in text and "beta: 5.0" in text


def test_tb_images_false_draws_no_image(tmp_path):
    result = train(_cfg(tmp_path, tb_images=False, frames=120), potential=W)
    tags = _events(result.run_dir).Tags()
    assert tags["images"] == []
    assert set(HISTOGRAM_TAGS) <= set(tags["histograms"])  # histograms stay


def test_recording_leaves_the_metrics_bit_identical():
    policy = lambda obs: torch.tanh(obs[:, :1] - obs[:, 1:2])  # noqa: E731 - any fixed policy
    env = make_env("dubins", num_envs=6, settings={"max_steps": 50})
    plain = evaluate(env, policy, seed=3)
    with record_episodes() as batches:
        recorded = evaluate(env, policy, seed=3)
    assert recorded == plain
    (batch,) = batches
    assert batch.states.shape[1:] == (6, 3) and batch.states.shape[0] == int(batch.lengths.max()) + 1
    assert float(batch.lengths.float().mean()) == plain["episode_length"]
    assert int(batch.success.sum()) / 6 == plain["success_rate"]
    env.set_seed(3)
    assert torch.equal(batch.states[0], env.reset().get("state"))  # the starts
    with record_episodes(enabled=False) as none:
        evaluate(env, policy, seed=3)
    assert none == []


def test_each_system_names_its_slice():
    names = {}
    for system in ("dubins", "drone", "lunar_lander"):
        d = get_definition(system)
        names[system] = tuple(d.system.state_names[i] for i in d.plot_slice.axes)
    assert names == {"dubins": ("x1", "x2"), "drone": ("x", "z"), "lunar_lander": ("x", "y")}
    assert get_definition("dubins").plot_slice.minimize == (2,)  # W drawn as min over θ
    with pytest.raises(ValueError, match="distinct"):
        StateSlice((1, 1))


def test_level_sets_minimize_over_the_named_axes():
    dubins = get_definition("dubins").system
    view = slice_view(dubins, StateSlice((0, 1), minimize=(2,), samples=16))
    assert view.extent == (-5.0, 5.0, -5.0, 5.0) and view.names == ("x1", "x2")
    assert np.isclose(view.minimize[2], -math.pi).any()  # θ = −π is among the samples
    xs, ys, Z = slice_values(lambda x: x[:, 0] ** 2 + x[:, 1] + torch.cos(x[:, 2]), view,
                             resolution=11)
    gx, gy = np.meshgrid(xs, ys)
    np.testing.assert_allclose(Z, gx ** 2 + gy - 1.0, atol=1e-5)  # min over θ of cos θ = −1
