"""The built-in kinds of W as their registry entries state them: each reads only its own files,
the ``ndclf control`` names map to the kinds (old names as aliases), one reader of the
certified level."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from ndclf import potentials
from ndclf.config import config_from_dict

SUBSYSTEMS = [{"name": "x1_theta", "shape": [5, 6]}, {"name": "x2_theta", "shape": [5, 6]}]


def _cfg(tmp_path: Path, **over):
    data = {"experiment": "k", "system": "dubins", "subsystems": SUBSYSTEMS,
            "output_dir": str(tmp_path / "out"), "checkpoint_dir": str(tmp_path / "ck"),
            "reach": {"subsystems": True}, "rl": {"shaping": "reach"}, **over}
    return config_from_dict(data)


def _save_reach_grids(cfg):
    """Constant reach-time grids T_x1 = 1, T_x2 = 2 on the subsystems' boxes."""
    from ndclf.commands.solve import grid_for
    from ndclf.grid_solver import ValueGrid
    from ndclf.systems import get_system

    system = get_system(cfg.system)
    cfg.grid_dir.mkdir(parents=True)
    for value, spec in zip((1.0, 2.0), cfg.subsystems):
        sub = system.subsystem(spec.name)
        grid = grid_for(sub, spec)
        ValueGrid(torch.full(tuple(grid.shape), value, dtype=torch.float64), grid).save(
            cfg.grid_dir / f"reach_{spec.name}.pt")


def test_reach_reads_only_its_reach_grids(tmp_path):
    """``rl.shaping: reach`` needs no fitted networks (no ``dclf.json``): the subsystems and
    their states come from the config and the system."""
    cfg = _cfg(tmp_path)
    assert not (cfg.checkpoint_path / "dclf.json").exists()
    with pytest.raises(potentials.ShapingSourceError, match=r"missing: .*reach_x1_theta\.pt"):
        potentials.check_shaping_source(cfg)
    _save_reach_grids(cfg)
    W = potentials.load_potential(cfg)
    assert W.combine == "max" and W.groups == [(0, 2), (1, 2)] and W.state_dim == 3
    assert torch.allclose(W(torch.zeros(4, 3)), torch.full((4,), 2.0))  # maxᵢ Tᵢ
    assert set(potentials.w_files(cfg, "reach")) == {"grid_dir/reach_x1_theta.pt",
                                                       "grid_dir/reach_x2_theta.pt"}
    # the QP's decay rate without networks: the solver's γ of the subsystem grids
    assert potentials.kind_of("reach").decay_rate(cfg, W) == cfg.solver.gamma


def test_every_kind_names_its_files_and_the_dclf_kinds_read_dclf_json(tmp_path):
    cfg = _cfg(tmp_path, full_grid={"name": "full", "shape": [5, 5, 6]})
    cfg.checkpoint_path.mkdir(parents=True)
    (cfg.checkpoint_path / "dclf.json").write_text(json.dumps(
        {"subsystems": [{"name": "x1_theta", "file": "x1_theta.pt"},
                        {"name": "x2_theta", "file": "x2_theta.pt"}]}))
    files = {k: set(potentials.w_files(cfg, k)) for k in potentials.kind_names()}
    assert files["none"] == set()
    assert files["dclf"] == {"checkpoint_dir/dclf.json", "checkpoint_dir/x1_theta.pt",
                             "checkpoint_dir/x2_theta.pt"}
    assert files["dclf_certified"] == files["dclf"] | {"checkpoint_dir/check.json"}
    assert files["dclf_grid"] == {"checkpoint_dir/dclf.json", "grid_dir/x1_theta.pt",
                                  "grid_dir/x2_theta.pt"}
    assert files["clvf"] == {"grid_dir/full.pt"}
    assert files["reach_full"] == {"grid_dir/reach_full.pt"}
    # the grids `ndclf solve` writes for each kind, as this config asks for them
    stems = {k: [j.stem for j in potentials.kind_of(k).grids(cfg)]
             for k in potentials.kind_names()}
    assert stems["dclf_grid"] == ["x1_theta", "x2_theta"] and stems["clvf"] == ["full"]
    assert stems["reach"] == ["reach_x1_theta", "reach_x2_theta"]
    assert stems["reach_full"] == [] and stems["none"] == []  # reach.full is off


@pytest.mark.parametrize("name, rl_combine, expected", [
    ("sum", None, ("dclf", "sum")), ("max", None, ("dclf", "max")),
    ("grid_sum", None, ("dclf_grid", "sum")), ("grid_max", "sum", ("dclf_grid", "max")),
    ("full", "max", ("clvf", None)), ("reach", None, ("reach", "max")),
    ("reach", "sum", ("reach", "sum")), ("reach_full", None, ("reach_full", None)),
    ("dclf", "max", ("dclf", "max")), ("dclf-smoothmax", None, ("dclf", "smoothmax")),
    ("clvf", None, ("clvf", None))])
def test_control_names_are_the_kinds_with_the_old_names_as_aliases(name, rl_combine, expected):
    assert potentials.control_variant(name, rl_combine) == expected


def test_control_defaults_and_refusals():
    assert potentials.control_variants() == ("dclf-sum", "dclf-max", "dclf_grid-sum",
                                             "dclf_grid-max", "clvf", "reach", "reach_full",
                                             "reach_sampled", "reach_sampled_full")
    for bad in ("nope", "clvf-max", "dclf_certified", "none", "dclf-mean"):
        with pytest.raises(ValueError, match="unknown variant"):
            potentials.control_variant(bad)
    assert potentials.canonical_variant("grid_sum") == "dclf_grid-sum"


def test_one_reader_of_the_certified_level(tmp_path):
    cfg = _cfg(tmp_path)
    assert potentials.certified_level(cfg, "network", "sum") is None  # no check.json
    cfg.checkpoint_path.mkdir(parents=True)
    (cfg.checkpoint_path / "check.json").write_text(json.dumps({"results": {
        "network": {"sum": {"certified": {"level": 2.5}}, "max": {"certified": {"level": None}}},
        "grid": {"sum": {"certified": {}}}}}))
    assert potentials.certified_level(cfg, "network", "sum") == 2.5
    assert potentials.certified_level(cfg, "network", "max") == math.inf
    assert potentials.certified_level(cfg, "grid", "sum") is None
    (cfg.checkpoint_path / "check.json").write_text("{not json")
    assert potentials.certified_level(cfg, "network", "sum") is None


def test_a_kind_asking_the_reach_solver_for_another_stem_is_refused(tmp_path):
    from ndclf.commands.solve import kind_jobs
    from ndclf.systems import get_system

    cfg = _cfg(tmp_path)
    potentials.register(potentials.PotentialKind(
        "odd", load=lambda cfg, combine: None,
        grids=lambda cfg: [potentials.GridJob("odd_grid", "reach", "x1_theta")]))
    try:
        with pytest.raises(ValueError, match=r"'odd_grid': the 'reach' solver writes"):
            kind_jobs(cfg, get_system("dubins"))
    finally:
        potentials.unregister("odd")
    stems = [stem for stem, _ in kind_jobs(cfg, get_system("dubins"))]
    assert stems == ["x1_theta", "x2_theta", "reach_x1_theta", "reach_x2_theta"]
