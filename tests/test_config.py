"""The strict config loader: types, unknown keys, overrides, validation messages."""

from dataclasses import dataclass, field
from typing import Literal, Optional

import pytest

from ndclf.config import ConfigError, apply_overrides, from_dict, to_dict


@dataclass
class Inner:
    lr: float = 3e-4
    layers: list[int] = field(default_factory=lambda: [256, 256])

    def validate(self):
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")


@dataclass
class Outer:
    name: str
    algo: Literal["sac", "ppo"] = "sac"
    steps: int = 10
    beta: Optional[float] = None
    flag: bool = False
    inner: Inner = field(default_factory=Inner)


def test_defaults_and_nested():
    cfg = from_dict(Outer, {"name": "a", "inner": {"lr": 1}})
    assert cfg.inner.lr == 1.0 and isinstance(cfg.inner.lr, float)
    assert cfg.inner.layers == [256, 256] and cfg.algo == "sac" and cfg.beta is None
    assert to_dict(cfg) == {"name": "a", "algo": "sac", "steps": 10, "beta": None, "flag": False,
                            "inner": {"lr": 1.0, "layers": [256, 256]}}


@pytest.mark.parametrize("data, message", [
    ({"name": "a", "bogus": 1}, "unknown key(s) 'bogus'"),
    ({"name": "a", "algo": "dqn"}, "config.algo: got 'dqn'; allowed values: 'sac', 'ppo'"),
    ({"name": "a", "steps": "ten"}, "config.steps: expected an integer"),
    ({"name": "a", "steps": 1.5}, "config.steps: expected an integer"),
    ({"name": "a", "flag": 1}, "config.flag: expected true or false"),
    ({"name": "a", "inner": {"layers": [1, "x"]}}, "config.inner.layers[1]: expected an integer"),
    ({"name": "a", "inner": {"lr": -1.0}}, "config.inner.lr: lr must be > 0"),
    ({}, "config.name: required key is missing"),
])
def test_errors_name_the_field(data, message):
    with pytest.raises(ConfigError) as info:
        from_dict(Outer, data)
    assert message in str(info.value)


def test_overrides_parse_yaml_values():
    data = {"name": "a", "inner": {"lr": 1.0}}
    apply_overrides(data, ["inner.lr=0.5", "steps=20", "inner.layers=[8, 8]", "algo=ppo"])
    cfg = from_dict(Outer, data)
    assert (cfg.inner.lr, cfg.steps, cfg.inner.layers, cfg.algo) == (0.5, 20, [8, 8], "ppo")
    with pytest.raises(ConfigError, match="must look like section.key=value"):
        apply_overrides({}, ["steps"])


def test_experiment_config_per_grid_solver_overrides():
    from ndclf.config import load_config

    cfg = load_config("configs/dubins.yaml")
    full = cfg.solver_for(cfg.full_grid)
    # the computed SCIS level (issue 10), within 10% of the turning radius 4/π
    assert abs(full.target_offset / (4 / 3.141592653589793) - 1) < 0.10
    assert cfg.solver_for(cfg.subsystems[0]).target_offset == 0.0  # the subsystems hold |x1| = 0
    assert full.gamma == cfg.solver.gamma
    with pytest.raises(ConfigError, match=r"full_grid.solver: .*unknown solver setting"):
        load_config("configs/dubins.yaml", ["full_grid.solver.bogus=1"])
    with pytest.raises(ConfigError, match=r"subsystems\[0\].name: 'x3' is not a subsystem"):
        load_config("configs/dubins.yaml", ["subsystems=[{name: x3, shape: [5, 5]}]"])
