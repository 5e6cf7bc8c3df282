"""The generated pages (CLI and configuration references, the results pages' study sections)
equal what the code and the committed results give now: a stale page fails."""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys

from conftest import ROOT


def _gen():
    spec = importlib.util.spec_from_file_location("gen_reference", ROOT / "docs" / "gen_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_pages_are_current():
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "gen_reference.py"), "--check"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_cli_page_lists_every_argument():
    from ndclf.cli import build_parser
    gen = _gen()
    page = gen.cli_page()
    parser = build_parser()
    for name, sub in gen._subparsers(parser).items():
        assert f"`ndclf {name}`" in page
        for action in sub._actions:
            for opt in [] if isinstance(action, argparse._HelpAction) else action.option_strings:
                assert f"`{opt}`" in page, (name, opt)


def test_config_page_lists_every_field():
    import dataclasses

    from ndclf.config import _section_types
    gen = _gen()
    page = gen.config_page()
    for cls in _section_types():
        for f in dataclasses.fields(cls):
            assert f"| `{f.name}` |" in page, (cls.__name__, f.name)
    # a field's row holds its default and its docstring line (fit.max_time: the fit's limit)
    from ndclf.neural.settings import FitSettings
    fit = page[page.index("\n## fit\n"):]
    row = next(line for line in fit.splitlines() if line.startswith("| `max_time` |"))
    assert f"`{FitSettings().max_time!r}`" in row and "wall-clock seconds" in row


def test_check_fails_on_a_stale_page(tmp_path, monkeypatch):
    gen = _gen()
    page = tmp_path / "cli.md"
    page.write_text(gen.cli_page().replace("--resume", "--resume-gone"))
    monkeypatch.setattr(gen, "PAGES", dict(gen.PAGES, cli=page))
    monkeypatch.setattr(gen, "ROOT", tmp_path)
    monkeypatch.setattr(gen, "GENERATORS", {"cli": gen.cli_page})
    assert gen.main(["--check"]) == 1
