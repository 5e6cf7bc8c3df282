"""W fingerprints of grid files: content, not bytes, so a re-solve keeps the records that read it.

A grid file stores its solve's wall time, so two solves of the same grid differ in their bytes.
A run's fingerprint hashes what the file holds (values, and metadata without timings); records
written before that hold byte hashes and are still accepted against the same file.
"""

from types import SimpleNamespace

import torch

from ndclf.grid_solver import Grid, ValueGrid, solve_reach_time
from ndclf.rl.fingerprint import (MISSING, file_sha256, fingerprint_changes,
                                  grid_content_sha256, run_fingerprint)
from ndclf.systems import ControlAffineSystem

KEY = "grid_dir/reach_full.pt"


def _cfg(tmp_path):
    """The few fields the fingerprint reads, for a run shaped by ``reach_full``."""
    rl = SimpleNamespace(shaping="reach_full", explore=None)
    return SimpleNamespace(rl=rl, grid_dir=str(tmp_path), checkpoint_path=str(tmp_path / "ck"),
                           system="dubins", system_name="dubins")


def _grid(values, wall_time=1.0, progress=False):
    grid = Grid(lo=[-1.0, -1.0], hi=[1.0, 1.0], shape=list(values.shape))
    return ValueGrid(values, grid, gamma=0.0, wall_time=wall_time,
                     settings={"scheme": "first", "progress": progress},
                     extras={"stages": [{"shape": list(values.shape), "wall_time": wall_time}]})


def _fingerprint(tmp_path):
    return run_fingerprint(_cfg(tmp_path))  # a fresh config object: nothing cached


def test_resaved_grid_with_other_timings_keeps_its_fingerprint(tmp_path):
    values = torch.linspace(0, 1, 35, dtype=torch.float64).reshape(5, 7)
    path = tmp_path / "reach_full.pt"
    _grid(values, wall_time=1.0).save(path)
    first, first_bytes = _fingerprint(tmp_path), file_sha256(path)
    _grid(values.clone(), wall_time=7.5, progress=True).save(path)
    second = _fingerprint(tmp_path)
    assert file_sha256(path) != first_bytes  # the bytes hold the wall time
    assert second["W"][KEY] == first["W"][KEY] == grid_content_sha256(path)
    assert second["W_bytes"] == {KEY: file_sha256(path)}
    assert fingerprint_changes(first, second) == []


def test_changed_values_or_settings_are_a_content_change(tmp_path):
    values = torch.zeros(5, 7, dtype=torch.float64)
    path = tmp_path / "reach_full.pt"
    _grid(values).save(path)
    before = _fingerprint(tmp_path)
    bumped = values.clone()
    bumped[2, 3] = 1e-3  # one node, a real change (an ulp-sized one is equal within
    # tolerance: tests/rl/test_fingerprint_tolerance.py)
    _grid(bumped).save(path)
    assert fingerprint_changes(before, _fingerprint(tmp_path)) == [
        f"W {KEY}: content changed"]
    vg = _grid(values)
    vg.settings = {"scheme": "weno5", "progress": False}  # same values, another scheme
    vg.save(path)
    assert fingerprint_changes(before, _fingerprint(tmp_path)) == [
        f"W {KEY}: content changed"]
    _grid(values.float()).save(path)  # same numbers in another dtype
    assert fingerprint_changes(before, _fingerprint(tmp_path)) == [
        f"W {KEY}: content changed"]


def test_a_record_holding_the_byte_hash_matches_only_that_file(tmp_path):
    values = torch.ones(5, 7, dtype=torch.float64)
    path = tmp_path / "reach_full.pt"
    _grid(values).save(path)
    now = _fingerprint(tmp_path)
    legacy = {**now, "W": {KEY: file_sha256(path)}}
    legacy.pop("W_bytes")
    assert legacy["W"][KEY] != now["W"][KEY]
    assert fingerprint_changes(legacy, now) == []  # written before content hashes: accepted
    _grid(2 * values).save(path)
    assert fingerprint_changes(legacy, _fingerprint(tmp_path)) == [f"W {KEY}: content changed"]


def test_missing_and_foreign_files(tmp_path):
    assert grid_content_sha256(tmp_path / "nothing.pt") == MISSING
    assert "W_bytes" not in run_fingerprint(SimpleNamespace(
        rl=SimpleNamespace(shaping="none", explore=None), grid_dir=str(tmp_path),
        checkpoint_path=str(tmp_path), system="dubins", system_name="dubins"))
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.ones(3)}, other)  # not a grid file: hashed by its bytes
    assert grid_content_sha256(other) == file_sha256(other)


def test_two_solves_of_the_same_grid_have_one_fingerprint(tmp_path):
    """The premise: on one machine the solver is deterministic, so a re-solve is recognised."""
    system = ControlAffineSystem(
        state_dim=2, control_dim=2, drift=lambda x: torch.zeros_like(x),
        control_matrix=lambda x: torch.eye(2, dtype=x.dtype).expand(*x.shape[:-1], 2, 2),
        control_lo=[-1.0, -1.0], control_hi=[1.0, 1.0], name="integrator2")
    hashes = []
    for _ in range(2):
        vg = solve_reach_time(system, Grid(lo=[-1.0, -1.0], hi=[1.0, 1.0], shape=[21, 21]),
                              target=lambda x: x.abs().amax(-1) - 0.2, scheme="first",
                              dtype="float64", progress=False, compile=False)
        vg.save(tmp_path / "reach_full.pt")
        hashes.append((_fingerprint(tmp_path)["W"][KEY], file_sha256(tmp_path / "reach_full.pt")))
    assert hashes[0][0] == hashes[1][0]
    assert hashes[0][1] != hashes[1][1]  # their wall times differ, so their bytes do
