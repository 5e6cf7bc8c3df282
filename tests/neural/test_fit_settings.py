"""FitSettings validation and its place in the strict config."""

import pytest

from ndclf.config import ConfigError, config_from_dict
from ndclf.neural.settings import FitSettings


def test_defaults_validate():
    s = FitSettings().validate()
    assert s.hidden == [64, 64] and s.combine == "sum"


@pytest.mark.parametrize("field, value, words", [
    ("activation", "relu", ["activation", "'tanh'", "'softplus'"]),
    ("combine", "mean", ["combine", "'sum'", "'max'"]),
    ("hidden", [64, 0], ["hidden", ">= 1"]),
    ("hidden", [], ["hidden"]),
    ("learning_rate", 0.0, ["learning_rate", "(0.0"]),
    ("grad_weight", -1.0, ["grad_weight", "[0.0"]),
    ("value_quantile", 1.5, ["value_quantile", "1.0]"]),
    ("batch_size", 0, ["batch_size", ">= 1"]),
    ("max_time", -3.0, ["max_time"]),
    ("kink_weighting", 1, ["kink_weighting", "true or false"]),
])
def test_bad_values_name_the_field_and_allowed_values(field, value, words):
    with pytest.raises(ValueError) as err:
        FitSettings(**{field: value}).validate()
    for w in words:
        assert w in str(err.value)


def test_replace_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown fit setting"):
        FitSettings().replace(hiden=[3])
    assert FitSettings().replace(max_epochs=3).max_epochs == 3


def _cfg(fit):
    return {"experiment": "t", "system": "dubins", "fit": fit}


def test_config_rejects_bad_fit_sections():
    with pytest.raises(ConfigError, match=r"fit.*activation must be one of"):
        config_from_dict(_cfg({"activation": "relu"}))
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'hiden'"):
        config_from_dict(_cfg({"hiden": [8]}))
    with pytest.raises(ConfigError, match=r"fit\.hidden"):
        config_from_dict(_cfg({"hidden": "wide"}))
    cfg = config_from_dict(_cfg({"hidden": [16, 16], "combine": "max"}))
    assert isinstance(cfg.fit, FitSettings) and cfg.fit.hidden == [16, 16]
