"""Run folder names: ``<algo>-<shaping>-seed<k>`` for the kind's default combination, the
combination appended otherwise, so two runs differing only in ``rl.combine`` never share a folder.

Mutations tried (each fails a test here): ``run_name`` ignoring ``combine`` (the old name);
appending the combination always (the public ``sac-dclf-seed0`` layout of the default breaks);
treating ``"sum"`` as the default of ``"reach"`` (whose default is ``"max"``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ndclf.config import load_config
from ndclf.potentials import default_combine
from ndclf.rl.settings import COMBINES, SHAPINGS, RLSettings
from ndclf.rl.run import run_dir_for

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("combine", [None, "sum"])
def test_default_combination_keeps_the_public_layout(combine):
    assert RLSettings(algo="sac", shaping="dclf", combine=combine, seed=0).run_name \
        == "sac-dclf-seed0"
    assert RLSettings(algo="ppo", shaping="none", combine=combine, seed=3).run_name \
        == "ppo-none-seed3"


def test_other_combinations_are_named():
    assert RLSettings(algo="sac", shaping="dclf", combine="max", seed=0).run_name \
        == "sac-dclf-max-seed0"
    assert RLSettings(algo="ppo", shaping="dclf_grid", combine="max", seed=2).run_name \
        == "ppo-dclf_grid-max-seed2"
    # "reach" combines by max unless told otherwise: its explicit sum is the different run
    assert RLSettings(algo="sac", shaping="reach", combine=None).run_name == "sac-reach-seed0"
    assert RLSettings(algo="sac", shaping="reach", combine="max").run_name == "sac-reach-seed0"
    assert RLSettings(algo="sac", shaping="reach", combine="sum").run_name \
        == "sac-reach-sum-seed0"


def test_runs_that_differ_in_the_combination_get_different_folders():
    """For every kind, the settings that resolve to different combinations (None resolves to
    the kind's default) have different names; the same combination has the same name."""
    for shaping in SHAPINGS:
        default = default_combine(shaping) or "sum"  # the kind's own (registry), e.g. max for reach
        names = {}
        for combine in (None, *COMBINES):
            names.setdefault(combine or default, set()).add(
                RLSettings(shaping=shaping, combine=combine).run_name)
        assert all(len(v) == 1 for v in names.values()), names
        assert len(set().union(*names.values())) == len(COMBINES), (shaping, names)


def test_run_dir_of_a_config_follows_rl_combine(tmp_path):
    base = ["rl.shaping=dclf", f"rl.log_dir={tmp_path}"]
    a = run_dir_for(load_config(REPO / "configs/dubins.yaml", base + ["rl.combine=sum"]))
    b = run_dir_for(load_config(REPO / "configs/dubins.yaml", base + ["rl.combine=max"]))
    assert a != b and a.parent == b.parent
    assert a.name == "sac-dclf-seed0" and b.name == "sac-dclf-max-seed0"
