import json

import pytest
import yaml

from ndclf.commands import solve
from ndclf.config import ConfigError
from ndclf.grid_solver import ValueGrid


def main(argv):
    """``ndclf solve ...`` through the command module (the CLI imports every command)."""
    import argparse
    parser = argparse.ArgumentParser()
    solve.add_arguments(parser)
    return solve.main(parser.parse_args(argv[1:]))


def _config(tmp_path, **extra):
    data = {"experiment": "tiny", "system": "dubins", "output_dir": str(tmp_path / "out"),
            "subsystems": [{"name": "x1_theta", "shape": [31, 24]}],
            "solver": {"scheme": "first", "rk_order": 1, "progress": False, "compile": False,
                       "gamma": 0.2}}
    data.update(extra)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_solve_writes_grids_and_report(tmp_path, capsys):
    path = _config(tmp_path, full_grid={"name": "full", "shape": [11, 11, 8], "lo": [-2, -2, -3.1416],
                                        "hi": [2, 2, 3.1416]})
    code = main(["solve", str(path), "--only", "x1_theta"])
    assert code == 0
    grid_file = tmp_path / "out" / "grids" / "x1_theta.pt"
    vg = ValueGrid.load(grid_file)
    assert vg.grid.shape == (31, 24) and vg.grid.periodic == (False, True) and vg.converged
    assert vg.grid.lo[0] == -5.0 and vg.grid.hi[0] == 5.0  # the system's state box
    report = json.loads((tmp_path / "out" / "solve_report.json").read_text())
    (row,) = report["grids"]
    assert row["name"] == "x1_theta" and row["converged"] and 0.5 < row["clf_check_fraction"] <= 1.0
    assert row["residual"] == pytest.approx(vg.residual)
    out = capsys.readouterr().out
    assert "x1_theta" in out and "31x24" in out


def test_solve_rejects_bad_config(tmp_path, capsys):
    path = _config(tmp_path, solver={"gamma": -1.0})
    with pytest.raises(ConfigError, match="gamma"):
        main(["solve", str(path)])
    path = _config(tmp_path)
    with pytest.raises(ConfigError, match="unknown grid"):
        main(["solve", str(path), "--only", "nope"])
