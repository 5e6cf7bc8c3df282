"""docs/tensorboard_png.py: two runs' logged images at one step, pasted left to right unchanged."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from torch.utils.tensorboard import SummaryWriter

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "tensorboard_png.py"


def _script():
    spec = importlib.util.spec_from_file_location("tensorboard_png", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(folder: Path, colours: dict, width: int) -> Path:
    """A run folder with one solid (4, width) image per step and eval/success_rate = step / 10."""
    writer = SummaryWriter(str(folder))
    for step, colour in colours.items():
        image = np.zeros((4, width, 3), dtype=np.uint8) + np.array(colour, dtype=np.uint8)
        writer.add_image("eval/trajectories", image, step, dataformats="HWC")
        writer.add_scalar("eval/success_rate", step / 10, step)
    writer.close()
    return folder


def test_pastes_the_images_of_the_asked_step(tmp_path, capsys):
    left = _run(tmp_path / "a", {1: (10, 20, 30), 2: (200, 0, 0)}, width=6)
    right = _run(tmp_path / "b", {1: (0, 0, 255), 2: (0, 255, 0)}, width=8)
    out = tmp_path / "out.png"
    assert _script().main([str(left), str(right), "--step", "2", "--out", str(out)]) == 0
    pixels = np.asarray(Image.open(out).convert("RGB"))
    assert pixels.shape == (4, 14, 3)
    assert (pixels[:, :6] == (200, 0, 0)).all() and (pixels[:, 6:] == (0, 255, 0)).all()
    assert "eval/success_rate at 2 = 0.2" in capsys.readouterr().out


def test_a_step_without_an_image_is_refused_and_writes_nothing(tmp_path):
    left = _run(tmp_path / "a", {1: (1, 2, 3)}, width=2)
    out = tmp_path / "out.png"
    with pytest.raises(SystemExit, match="no eval/trajectories at step 7; logged steps: \\[1\\]"):
        _script().main([str(left), str(left), "--step", "7", "--out", str(out)])
    assert not out.exists()
