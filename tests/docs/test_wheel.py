"""The package outside the clone: build the wheel, install it into a fresh venv (which reuses
this interpreter's site-packages for torch and the rest, as a plain path: it installs in
seconds), and run the main job with tiny budgets from an empty folder. The built-in name
resolves to the shipped config, the shipped networks and grid are copied into that folder, and
every write lands there: nothing in the installed package changes."""

from __future__ import annotations

import hashlib
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT

TINY = ["rl.frames=400", "rl.eval_every=200", "rl.eval_episodes=2", "rl.sac.init_random_frames=200",
        "rl.checkpoint_every=0", "rl.tb_images=false", "rl.sac.batch_size=32"]


def _run(argv, **kw):
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=kw.pop("timeout", 300),
                          **kw)
    assert proc.returncode == 0, f"{argv} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc


def _tree_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(folder)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    pytest.importorskip("setuptools", reason="building the wheel needs setuptools")
    out = tmp_path_factory.mktemp("wheel")
    # built from a copy of the sources (the package with its data links followed, the project
    # files): a build/ folder left in the clone by an earlier build cannot leak into this wheel
    src = out / "src"
    shutil.copytree(ROOT / "ndclf", src / "ndclf",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          "-w", str(out), str(src)], cwd=out)
    (whl,) = out.glob("ndclf-*.whl")
    return whl


def test_wheel_holds_the_shipped_files(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for config in (ROOT / "configs").glob("*.yaml"):
        assert f"ndclf/data/configs/{config.name}" in names
    for f in (ROOT / "checkpoints").glob("*/*"):
        assert f"ndclf/data/checkpoints/{f.parent.name}/{f.name}" in names, f
    assert "ndclf/data/grids/dubins/reach_full.pt" in names
    size = sum(i.file_size for i in zipfile.ZipFile(wheel).infolist())
    assert size < 8e6, f"the wheel unpacks to {size / 1e6:.1f} MB"


def test_main_job_from_an_empty_folder(wheel, tmp_path):
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    purelib = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]
                   ).stdout.strip()
    # this interpreter's packages as plain paths (no .pth of theirs runs: not the editable ndclf)
    Path(purelib, "zz_reuse.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--force-reinstall",
          str(wheel)])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(OMP_NUM_THREADS="1", PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    installed = Path(_run([str(py), "-c", "import ndclf; print(ndclf.__file__)"], env=env,
                          cwd=tmp_path).stdout.strip()).parent
    assert str(installed).startswith(str(venv)), installed  # the wheel's ndclf, not the clone's
    before = _tree_digest(installed)
    work = tmp_path / "empty"
    work.mkdir()
    argv = [str(venv / "bin" / "ndclf"), "run", "dubins", "--no-progress"]
    proc = _run([*argv, *[a for t in TINY for a in ("--set", t)]], env=env, cwd=work)
    assert "final eval: success_rate=" in proc.stdout
    assert (work / "runs" / "main_job" / "dubins_comparison.png").is_file()
    for label in ("recipe", "baseline"):
        assert list((work / "runs" / "main_job" / label).rglob("evals.csv")), label
    assert (work / "checkpoints" / "dubins" / "dclf.json").is_file()  # copied, then read here
    assert (work / "outputs" / "dubins" / "grids" / "reach_full.pt").is_file()
    assert "solving" not in proc.stderr  # the shipped grid was used, not re-solved
    assert _tree_digest(installed) == before  # nothing written inside the installed package
