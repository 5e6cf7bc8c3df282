"""System definitions: one path from a system to its env, settings and hooks (Lunar Lander too)."""

from dataclasses import dataclass

import pytest
import torch

from ndclf.systems import SystemDefinition, get_definition, get_system
from ndclf.systems.dubins import DubinsEnvSettings


@dataclass
class _Settings:
    max_steps: int = 5

    def validate(self):
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")


@pytest.mark.parametrize("kwargs, match", [
    ({"task": lambda s: None, "env_factory": lambda **kw: None, "env_settings": _Settings},
     "give task or env_factory, not both"),
    ({"env_factory": lambda **kw: None}, "env_settings is required"),
    ({"env_factory": "no_colon", "env_settings": _Settings}, "'package.module:function' path"),
    ({"control_to_action": 3}, "control_to_action must be callable"),
    ({"reach_targets": "drone"}, "reach_targets must be callable"),
    ({"env_dt": 0.0}, "env_dt must be a number of seconds > 0"),
])
def test_definition_fields_are_checked(kwargs, match):
    with pytest.raises(TypeError, match=match):
        SystemDefinition(get_system("dubins"), **kwargs)


def test_lunar_lander_is_a_definition_like_the_others():
    import importlib
    ll = importlib.import_module("ndclf.systems.lunar_lander")  # the module, not the factory
    d = get_definition("lunar_lander")
    assert d.has_env and d.task is None and d.env_settings is ll.LunarLanderEnvSettings
    assert d.env_factory == "ndclf.rl.lunar_lander_env:make_lunar_lander_env"
    assert d.env_dt == ll.DT and d.control_to_action is ll.control_to_action
    targets = d.reach_targets(d.settings({"pad_half_width": 1.0}))
    assert sorted(targets) == ["x_vx_theta_omega", "y_vy_theta_omega"]
    assert targets["x_vx_theta_omega"]["half_widths"][0] == 0.5
    with pytest.raises(ValueError, match=r"rl\.env\.max_steps: max_steps must be an integer >= 1"):
        d.settings({"max_steps": 0})
    # the built-in tasks' actions are affine in the control box; Lunar Lander's are Gymnasium's
    u = torch.tensor([[0.2, -0.7]], dtype=torch.float64)
    assert torch.equal(d.action_of_control()(u), ll.control_to_action(u))
    dub = get_definition("dubins")
    assert dub.control_to_action is None and dub.env_dt is None
    assert torch.allclose(dub.action_of_control()(torch.tensor([[torch.pi / 8]])),
                          torch.tensor([[0.5]]))


def test_make_env_builds_an_env_factory_system_with_validated_settings(tmp_path):
    from ndclf.rl.envs import make_env
    from ndclf.rl.records import step_seconds

    (tmp_path / "fac.py").write_text(
        "from dataclasses import dataclass\n"
        "from ndclf.systems import SystemDefinition, get_system\n"
        "@dataclass\n"
        "class S:\n"
        "    max_steps: int = 5\n"
        "    def validate(self):\n"
        "        if self.max_steps < 1: raise ValueError('max_steps must be >= 1')\n"
        "CALLS = []\n"
        "def factory(**kw):\n"
        "    CALLS.append(kw)\n"
        "    return 'an env'\n"
        "def make_system():\n"
        "    return SystemDefinition(get_system('dubins'), env_settings=S, env_factory=factory,\n"
        "                            env_dt=0.25)\n")
    spec = f"{tmp_path / 'fac.py'}:make_system"
    assert make_env(spec, 3, {"max_steps": 7}, seed=1) == "an env"
    import sys
    module = next(m for k, m in sys.modules.items() if k.startswith("ndclf_user_system_fac"))
    (call,) = module.CALLS
    assert call["num_envs"] == 3 and call["seed"] == 1 and call["compile"] is False
    assert type(call["settings"]).__name__ == "S" and call["settings"].max_steps == 7
    with pytest.raises(ValueError, match="max_steps"):
        make_env(spec, 1, {"max_steps": 0})
    assert step_seconds(spec) == 0.25  # the definition's env_dt
    assert step_seconds("lunar_lander") == pytest.approx(0.02)


def test_the_config_resolves_rl_env_once_into_the_typed_settings(tmp_path):
    from ndclf.config import ConfigError, load_config, to_dict
    from ndclf.rl.fingerprint import run_fingerprint
    from ndclf.rl.run import default_env_factory
    from ndclf.systems.lunar_lander import LunarLanderEnvSettings

    root = __import__("pathlib").Path(__file__).resolve().parents[2] / "configs"
    cfg = load_config(root / "dubins.yaml", ["rl.env.max_steps=1e2", "rl.env.start_distance=[1, 2]"])
    assert cfg.env_settings == DubinsEnvSettings(max_steps=100, start_distance=(1.0, 2.0))
    assert to_dict(cfg)["rl"]["env"] == {"max_steps": 100, "start_distance": [1, 2]}  # as typed
    assert run_fingerprint(cfg)["env"]["max_steps"] == 100
    env = default_env_factory(cfg)(2, 0)  # the env is built from that very object
    assert env.task.settings is cfg.env_settings
    ll = load_config(root / "lunar_lander.yaml", ["rl.env.pad_half_width=1.5"])
    assert ll.env_settings == LunarLanderEnvSettings(pad_half_width=1.5)
    with pytest.raises(ConfigError, match=r"rl\.env: unknown key\(s\) 'dt'; allowed keys: "
                                          r"max_steps, success_speed"):
        load_config(root / "lunar_lander.yaml", ["rl.env.dt=0.01"])
