import pytest

from ndclf.grid_solver import SolverSettings


def test_defaults_validate_and_round_trip():
    s = SolverSettings().validate()
    assert SolverSettings(**s.to_dict()) == s
    assert s.replace(scheme="first").scheme == "first"


@pytest.mark.parametrize("field,value,needle", [
    ("gamma", -0.5, "gamma"), ("scheme", "weno7", "scheme"), ("rk_order", 4, "rk_order"),
    ("cfl", 0.0, "cfl"), ("cfl", 1.5, "cfl"), ("tol", 0.0, "tol"), ("max_iterations", 0, "max_iterations"),
    ("max_time", -1.0, "max_time"), ("divergence_threshold", -2.0, "divergence_threshold"),
    ("divergence_factor", 1.0, "divergence_factor"), ("pin_radius", -1.0, "pin_radius"),
    ("dissipation", "none", "dissipation"), ("dtype", "float16", "dtype"), ("device", "", "device"),
    ("compile", "yes", "compile"), ("target_weights", [0.0, 0.0], "target_weights"),
    ("target_weights", [1.0, -1.0], "target_weights"), ("check_interval", 0, "check_interval"),
    ("warm_start", "coarse", "warm_start"), ("warm_levels", 0, "warm_levels"),
    ("time_step", "adaptive", "time_step"), ("stall_fallback", 1, "stall_fallback"),
    ("stall_window", 0, "stall_window"), ("boundary", "quadratic", "boundary"),
    ("edge_order", "weno3", "edge_order"), ("dtype", "auto32", "dtype"),
])
def test_bad_values_name_the_field(field, value, needle):
    with pytest.raises(ValueError, match=needle):
        SolverSettings(**{field: value}).validate()


def test_bad_choice_lists_allowed_values():
    with pytest.raises(ValueError, match="'first'.*'weno5'"):
        SolverSettings(scheme="upwind").validate()
    with pytest.raises(ValueError, match="warm_start must be one of 'auto', 'none', 'order'"):
        SolverSettings(warm_start="yes").validate()


def test_replace_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown solver setting"):
        SolverSettings().replace(sheme="first")


def test_config_section_uses_settings():
    from ndclf.config import ConfigError, from_dict
    s = from_dict(SolverSettings, {"gamma": 0.5, "scheme": "eno2", "rk_order": 2}, "solver")
    assert (s.gamma, s.scheme, s.rk_order) == (0.5, "eno2", 2)
    with pytest.raises(ConfigError, match="solver.*gamma"):
        from_dict(SolverSettings, {"gamma": -1.0}, "solver")
