"""Shared fixtures of the documentation tests: the site, built once per session."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def mkdocs_build(config: Path, site_dir: Path) -> subprocess.CompletedProcess:
    """``mkdocs build --strict`` of ``config`` into ``site_dir`` (returns the finished process).
    Not with ``-q``: it drops the warnings that ``--strict`` counts, and the build passes."""
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "-f", str(config), "-d", str(site_dir)],
                          cwd=config.parent, capture_output=True, text=True, env=env, timeout=300)


@pytest.fixture(scope="session")
def built_site(tmp_path_factory) -> Path:
    """The site as `mkdocs build --strict` writes it (skipped, saying why, without mkdocs)."""
    pytest.importorskip("mkdocs", reason="the docs extra is not installed: pip install -e '.[docs]'")
    pytest.importorskip("material", reason="mkdocs-material is not installed (the docs extra)")
    pytest.importorskip("mkdocstrings", reason="mkdocstrings is not installed (the docs extra)")
    site = tmp_path_factory.mktemp("site")
    proc = mkdocs_build(ROOT / "mkdocs.yml", site)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    return site


def copy_docs(tmp: Path) -> Path:
    """A copy of the docs sources (mkdocs.yml, docs/, results/*.png) in ``tmp``; returns
    the copy's mkdocs.yml."""
    shutil.copy(ROOT / "mkdocs.yml", tmp / "mkdocs.yml")
    shutil.copytree(ROOT / "docs", tmp / "docs",
                    ignore=shutil.ignore_patterns("screenshots", "__pycache__"))
    for png in (ROOT / "results").glob("*/*.png"):
        (tmp / "results" / png.parent.name).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, tmp / "results" / png.parent.name / png.name)
    return tmp / "mkdocs.yml"
