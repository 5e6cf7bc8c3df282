"""examples/diagnosis/grid_check.py: a re-solved grid compared with the digest a committed record
holds (issue 38, item 4): the same file has the same hash; one moved by an ulp at every node has
another hash but is within tolerance (block statistics 1e-7 of the scale apart); a solve
setting that changed is named and fails the check; a missing file fails it."""

import importlib.util
import json
from pathlib import Path

import torch

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.rl.fingerprint import grid_digest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "grid_check", ROOT / "examples" / "diagnosis" / "grid_check.py")
check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check)

KEY = "grid_dir/reach_x.pt"


def _save(values, path, name="toy/x"):
    grid = Grid(lo=[-1.0, -1.0], hi=[1.0, 1.0], shape=list(values.shape))
    ValueGrid(values, grid, gamma=0.0, wall_time=1.0, settings={"horizon": 6.0},
              system_name=name).save(path)


def test_grid_check_hash_tolerance_settings_and_missing(tmp_path, capsys):
    values = 6.0 * torch.rand(21, 23, generator=torch.Generator().manual_seed(1))
    path = tmp_path / "reach_x.pt"
    _save(values, path)
    record = {"fingerprint": {"grids": {KEY: grid_digest(path)}}}
    rec = tmp_path / "seed0.json"
    rec.write_text(json.dumps(record))

    row = check.compare(record, tmp_path)[KEY]
    assert row["same_hash"] and row["within_tolerance"] and row["max_block_diff_rel"] == 0.0

    _save(torch.nextafter(values, torch.full_like(values, 10.0)), path)  # +1 ulp everywhere
    row = check.compare(record, tmp_path)[KEY]
    assert not row["same_hash"] and row["within_tolerance"]
    assert 0.0 < row["max_block_diff_rel"] < 1e-6 and row["settings_differ"] == []
    assert check.main([str(rec), "--grid-dir", str(tmp_path),
                       "--json", str(tmp_path / "out.json")]) == 0
    written = json.loads((tmp_path / "out.json").read_text())
    assert written["kind"] == "grid_check" and written["provenance"]["cpu"]["machine"]

    _save(values, path, name="toy/renamed")  # equal values, another label in the settings
    row = check.compare(record, tmp_path)[KEY]
    assert not row["within_tolerance"] and row["max_block_diff_rel"] == 0.0
    assert row["settings_differ"] == ["system_name: 'toy/x' -> 'toy/renamed'"]
    assert check.main([str(rec), "--grid-dir", str(tmp_path)]) == 1

    path.unlink()
    assert check.compare(record, tmp_path)[KEY]["missing"]
    assert check.main([str(rec), "--grid-dir", str(tmp_path)]) == 1
    capsys.readouterr()
