"""The documentation site builds strictly, and a page linking to a missing file or anchor fails
the build (mkdocs.yml's `validation:` turns both into warnings, `--strict` into errors)."""

from __future__ import annotations

import re

import pytest

from conftest import ROOT, copy_docs, mkdocs_build


def test_strict_build_has_every_section(built_site):
    for page in ("index.html", "getting-started.html", "robustness.html", "architecture.html",
                 "reference/cli.html", "reference/config.html", "reference/api.html",
                 "results/index.html", "results/dubins/index.html", "results/dubins/study.html",
                 "results/drone/study.html", "results/lunar_lander/study.html",
                 "howto/run-folder.html", "concepts/index.html", "tutorials/own-system.html"):
        assert (built_site / page).is_file(), page
    api = (built_site / "reference" / "api.html").read_text()
    assert "make_shaped_env" in api and "solve_clvf" in api  # mkdocstrings rendered the API
    # every figure a results page shows is in the site (the hook adds results/<system>/*.png)
    for page in (built_site / "results").rglob("*.html"):
        for src in re.findall(r'<img[^>]+src="([^"]+)"', page.read_text()):
            if not src.startswith(("http:", "https:", "data:")):
                assert (page.parent / src).resolve().is_file(), f"{page}: {src}"


@pytest.mark.parametrize("link", ["[gone](no-such-page.md)", "[gone](robustness.md#no-such-anchor)"])
def test_broken_link_fails_the_build(tmp_path, link):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    config = copy_docs(tmp_path)
    page = tmp_path / "docs" / "getting-started.md"
    page.write_text(page.read_text() + f"\n\n{link}\n")
    proc = mkdocs_build(config, tmp_path / "site")
    assert proc.returncode != 0
    assert "no-such" in proc.stdout + proc.stderr


def test_readme_links_resolve():
    """The README's relative links point at files of the repository."""
    text = (ROOT / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if not target.startswith(("http:", "https:", "mailto:")):
            assert (ROOT / target).exists(), f"README links to a missing file: {target}"
