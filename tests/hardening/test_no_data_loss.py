"""Nothing a user ran before is lost by running a command again with other flags (issue 39,
data loss): ``ndclf check`` merges the entries of an earlier ``check.json`` made with the same
settings and refuses, before any work, to replace one made with other settings."""

import json
import shutil

from hardening_helpers import ROOT, tiny_config


def _check(*argv) -> int:
    from ndclf.cli import main
    return main(["check", *map(str, argv)])


def test_check_refuses_to_replace_a_report_of_other_settings(tmp_path, capsys):
    ck = tmp_path / "ck"
    shutil.copytree(ROOT / "checkpoints" / "dubins", ck)  # 20000 samples, network and grid
    before = (ck / "check.json").read_text()
    cfg = tiny_config(tmp_path)
    assert _check(cfg, "--samples", "200", "--no-grids") == 2
    err = capsys.readouterr().err
    assert "made with other settings" in err and "samples 20000 -> 200" in err
    assert "grid/sum" in err and "--overwrite" in err
    assert (ck / "check.json").read_text() == before
    assert _check(cfg, "--samples", "200", "--no-grids", "--overwrite") == 0
    assert json.loads((ck / "check.json").read_text())["samples"] == 200


def test_check_keeps_the_entries_it_does_not_recompute(tmp_path, capsys):
    ck = tmp_path / "ck"
    shutil.copytree(ROOT / "checkpoints" / "dubins", ck)
    (ck / "check.json").unlink()
    cfg = tiny_config(tmp_path)
    assert _check(cfg, "--samples", "200", "--no-grids") == 0
    report = json.loads((ck / "check.json").read_text())
    assert list(report["results"]) == ["network"]
    report["results"]["grid"] = {"sum": {"fraction": 0.5}}  # as if the grids were checked too
    (ck / "check.json").write_text(json.dumps(report))
    assert _check(cfg, "--samples", "200", "--no-grids") == 0
    again = json.loads((ck / "check.json").read_text())
    assert again["results"]["grid"] == {"sum": {"fraction": 0.5}}
    assert again["results"]["network"] == report["results"]["network"]
    assert "kept the grid entries" in capsys.readouterr().err
