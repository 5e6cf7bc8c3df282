"""``ndclf bench rl --only ppo``: the anchor commit's run reads the config as that commit has it
(the config gained fields since, ``reach.sampled`` among them, that the anchor's validation
refuses), while an anchor folder or a config outside the repository is used as given."""

import subprocess
from pathlib import Path

import pytest

from ndclf.bench.rl import _anchor_config

ROOT = Path(__file__).resolve().parents[1]
# the commit before configs/lunar_lander.yaml gained reach.sampled (issue 37, Lunar Lander gate)
BEFORE = "a5df4a2"


def _has_commit(rev: str) -> bool:
    return subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{rev}^{{commit}}"],
                          capture_output=True).returncode == 0


@pytest.mark.skipif(not _has_commit(BEFORE), reason="not a git checkout holding that commit")
def test_the_anchor_commit_reads_its_own_config(tmp_path):
    config = str(ROOT / "configs" / "lunar_lander.yaml")
    got = _anchor_config(BEFORE, ROOT, config, tmp_path)
    assert got != config and Path(got).is_relative_to(tmp_path)
    then = subprocess.run(["git", "-C", str(ROOT), "show", f"{BEFORE}:configs/lunar_lander.yaml"],
                          capture_output=True, text=True, check=True).stdout
    assert Path(got).read_text() == then
    assert "sampled" not in then and "sampled" in Path(config).read_text()


def test_an_anchor_folder_or_an_outside_config_is_used_as_given(tmp_path):
    outside = tmp_path / "mine.yaml"
    outside.write_text("experiment: x\n")
    assert _anchor_config("e59c414", ROOT, str(outside), tmp_path) == str(outside)
    inside = str(ROOT / "configs" / "lunar_lander.yaml")
    assert _anchor_config(str(tmp_path), ROOT, inside, tmp_path) == inside
