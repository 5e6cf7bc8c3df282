"""The one settings layer (ndclf.validation): the annotation-driven parser and the check family."""

from dataclasses import dataclass
from typing import Literal, Optional, get_args, get_type_hints

import pytest

from ndclf.validation import (ConfigError, check_device, check_pair, check_vector, field_message,
                              from_dict, parse_settings)


@dataclass
class Box:
    """A small settings dataclass: a Literal, an optional tuple, a pair and a validate()."""

    kind: Literal["a", "b"] = "a"
    lo: Optional[tuple[float, ...]] = None
    span: tuple[float, float] = (0.0, 1.0)

    def validate(self):
        check_vector(self, "lo", allow_none=True)
        check_pair(self, "span", 0.0, 10.0)


def test_lists_become_tuples_for_optional_tuple_fields():
    # what a YAML section gives: lists (the GoalTask settings' start_lo/start_hi/cost_weights)
    s = from_dict(Box, {"lo": [1, -2.5], "span": [2, 3]}, "rl.env")
    assert s.lo == (1.0, -2.5) and type(s.lo) is tuple and type(s.lo[0]) is float
    assert s.span == (2.0, 3.0) and type(s.span) is tuple
    assert from_dict(Box, {"lo": None}, "rl.env").lo is None


def test_goal_task_settings_take_yaml_lists():
    from ndclf.systems.task import GoalTaskSettings
    s = from_dict(GoalTaskSettings, {"start_lo": [-1, -0.5], "start_hi": [1.0, 0.5],
                                     "cost_weights": [1, 0.25]}, "rl.env")
    assert (s.start_lo, s.start_hi, s.cost_weights) == ((-1.0, -0.5), (1.0, 0.5), (1.0, 0.25))
    assert all(type(v) is tuple for v in (s.start_lo, s.start_hi, s.cost_weights))
    with pytest.raises(ConfigError, match=r"rl\.env\.start_lo: expected list of float or null, "
                                          r"got \[1\.0, 'x'\]"):
        from_dict(GoalTaskSettings, {"start_lo": [1.0, "x"]}, "rl.env")
    with pytest.raises(ConfigError, match=r"rl\.env\.cost_weights: cost_weights must be >= 0"):
        from_dict(GoalTaskSettings, {"cost_weights": [0, 0]}, "rl.env")


@pytest.mark.parametrize("data, message", [
    ({"kind": "c"}, "env.kind: got 'c'; allowed values: 'a', 'b'"),
    ({"span": [3, 2]}, "env.span: span must satisfy 0.0 <= lo <= hi <= 10.0, got (3.0, 2.0)"),
    ({"span": [1, 2, 3]}, "env.span: expected 2 entries, got 3"),
    ({"lo": []}, "env.lo: lo must be a list of finite numbers (one per state) or null, got ()"),
    ({"size": 1}, "env: unknown key(s) 'size'; allowed keys: kind, lo, span"),
])
def test_errors_name_the_field_and_what_is_allowed(data, message):
    with pytest.raises(ConfigError) as info:
        from_dict(Box, data, "env")
    assert message in str(info.value)


def test_parse_settings_takes_none_an_instance_or_a_mapping():
    assert parse_settings(Box, None, "env") == Box()
    box = Box(kind="b")
    assert parse_settings(Box, box, "env") is box
    assert parse_settings(Box, {"kind": "b"}, "env") == box
    with pytest.raises(ConfigError, match=r"env\.span: span must satisfy"):
        parse_settings(Box, Box(span=(5.0, 1.0)), "env")  # an instance is checked too
    with pytest.raises(ConfigError, match=r"env: expected a Box, a mapping of its fields or None, "
                                          r"got list"):
        parse_settings(Box, [1], "env")


def test_field_message_prefixes_the_section_once():
    names = ["device", "span"]
    assert field_message("rl", ValueError("device: 'gpu0' is not a torch device"), names) == \
        "rl.device: 'gpu0' is not a torch device"
    assert field_message("rl", ValueError("span must be a pair"), names) == \
        "rl.span: span must be a pair"
    assert field_message("rl", ValueError("batch_size (9) must not exceed"), names) == \
        "rl: batch_size (9) must not exceed"


@pytest.mark.parametrize("value, message", [
    ("gpu0", "device: 'gpu0' is not a torch device; allowed: 'cpu', 'cuda'"),
    ("", "device: '' is not a torch device string"),
    (3, "device: 3 is not a torch device string"),
])
def test_check_device_names_the_field_and_the_allowed_devices(value, message):
    @dataclass
    class S:
        device: object

    check_device(S("cpu"), "device")
    with pytest.raises(ValueError) as info:
        check_device(S(value), "device")
    assert message in str(info.value)


def test_one_device_check_for_every_section():
    from ndclf.grid_solver.settings import SolverSettings
    from ndclf.rl.settings import RLSettings
    for cls in (SolverSettings, RLSettings):
        with pytest.raises(ValueError, match=r"^device: 'tpu' is not a torch device"):
            cls(device="tpu").validate()


def test_choice_tuples_are_the_literals_arguments():
    from ndclf.rl import settings as rl
    from ndclf import study_settings as study
    hints = get_type_hints(rl.RLSettings)
    assert rl.ALGOS == get_args(hints["algo"]) == ("sac", "ppo")
    # rl.shaping is checked against the registry of kinds (ndclf.potentials), not a Literal
    from ndclf.potentials import kind_names
    assert hints["shaping"] is str and rl.SHAPINGS == kind_names()
    assert rl.COMBINES == get_args(get_args(hints["combine"])[0])
    assert rl.SHAPING_MODES == get_args(hints["shaping_mode"]) == ("difference", "potential")
    assert rl.SCHEDULES == get_args(get_type_hints(rl.BetaScheduleSettings)["kind"])
    assert rl.GUIDES == get_args(get_type_hints(rl.ExploreSettings)["guide"])
    assert study.METRICS == get_args(get_type_hints(study.CriterionSettings)["metric"])
    assert study.BACKENDS == get_args(get_type_hints(study.StudySettings)["backend"])
