"""Built-in names resolve from any folder (ndclf.config: resolve_config, seed_artifacts): the current folder's config wins, then
the package's own; the shipped networks and grids are copied into the current folder where
missing, and nothing is copied over a file that is there."""

from __future__ import annotations

from pathlib import Path

import pytest

from ndclf import config as shipped
from ndclf.config import ConfigError, load_config


def test_builtin_name_resolves_from_an_empty_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for name in ("dubins", "dubins.yaml", "configs/dubins.yaml"):
        assert shipped.resolve_config(name) == shipped.SHIPPED_CONFIGS / "dubins.yaml"
    cfg = load_config("dubins")
    assert cfg.experiment == "dubins"
    ckpt = tmp_path / "checkpoints" / "dubins"
    assert (ckpt / "dclf.json").read_bytes() == (shipped.SHIPPED_CHECKPOINTS / "dubins" / "dclf.json"
                                                 ).read_bytes()
    for grid in (shipped.SHIPPED_GRIDS / "dubins").glob("*.pt"):
        assert (tmp_path / "outputs" / "dubins" / "grids" / grid.name).is_file()
    assert "copied the shipped fitted networks" in capsys.readouterr().err
    # a second load copies nothing (and never overwrites what is here)
    (ckpt / "report.md").write_text("mine")
    load_config("dubins")
    assert (ckpt / "report.md").read_text() == "mine"
    assert "copied" not in capsys.readouterr().err


def test_a_local_config_wins_and_is_not_seeded(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "configs").mkdir()
    local = tmp_path / "configs" / "dubins.yaml"
    local.write_text((shipped.SHIPPED_CONFIGS / "dubins.yaml").read_text().replace(
        "experiment: dubins", "experiment: mine"))
    assert shipped.resolve_config("dubins") == Path("configs/dubins.yaml")
    assert load_config("dubins").experiment == "mine"
    assert not (tmp_path / "checkpoints").exists()  # not the package's config: nothing copied


def test_unknown_name_lists_the_builtin_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"'nosuch' does not exist \(built-in names: .*dubins"):
        load_config("nosuch")
    assert shipped.resolve_config("some/dir/dubins.yaml") == Path("some/dir/dubins.yaml")
