"""The reward fields every task's settings share are checked, naming the field."""

import pytest

from ndclf.systems.drone import DroneEnvSettings
from ndclf.systems.dubins import DubinsEnvSettings
from ndclf.systems.task import GoalTaskSettings


@pytest.mark.parametrize("cls", [DubinsEnvSettings, DroneEnvSettings, GoalTaskSettings])
@pytest.mark.parametrize("field, value", [("cost_scale", 0.0), ("cost_scale", -1.0),
                                          ("success_bonus", -1.0), ("exit_penalty", -5.0)])
def test_bad_reward_field_is_refused_naming_it(cls, field, value):
    with pytest.raises(ValueError, match=field):
        cls(**{field: value}).validate()


@pytest.mark.parametrize("cls", [DubinsEnvSettings, DroneEnvSettings, GoalTaskSettings])
def test_default_and_explicit_reward_fields_pass(cls):
    cls().validate()
    cls(cost_scale=2.0, success_bonus=10.0, exit_penalty=0.0).validate()
