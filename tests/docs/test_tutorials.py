"""Every tutorial runs as written, in an empty folder: its code blocks, in page order. A block
``python title="F"`` / ``yaml title="F"`` is written to the file F; an untitled ``python`` block
runs as a script; a ``bash`` block runs line by line (``ndclf`` is this checkout's CLI). A failing
block fails the test, naming the page, the block and its output."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```\s*$", re.S | re.M)


def blocks(page: Path) -> list[tuple[str, str | None, str]]:
    """``(language, title or None, code)`` of every fenced block of ``page``."""
    out = []
    for lang, attrs, code in FENCE.findall(page.read_text()):
        title = re.search(r'title="([^"]+)"', attrs)
        out.append((lang, title.group(1) if title else None, code))
    return out


def test_every_tutorial_has_runnable_blocks():
    assert {p.stem for p in TUTORIALS} >= {"own-system", "libraries", "study"}
    for page in TUTORIALS:
        assert any(lang in ("bash", "python") and title is None for lang, title, _ in blocks(page)), page


@pytest.mark.parametrize("page", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_runs(page, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    shell_prelude = f'ndclf() {{ "{sys.executable}" -m ndclf.cli "$@"; }}\nset -e\n'
    for i, (lang, title, code) in enumerate(blocks(page)):
        if title is not None:
            (tmp_path / title).write_text(code)
            continue
        if lang == "python":
            script = tmp_path / f"_block{i}.py"
            script.write_text(code)
            argv = [sys.executable, str(script)]
        elif lang == "bash":
            argv = ["bash", "-c", shell_prelude + code]
        else:
            continue
        proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, (f"{page.name}, block {i} ({lang}) failed:\n{code}\n"
                                      f"--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n"
                                      f"{proc.stderr[-3000:]}")
