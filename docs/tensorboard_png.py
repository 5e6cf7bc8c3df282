"""Render docs/tensorboard.png: two runs' ``eval/trajectories`` images at one step, side by side.

Usage (after ``ndclf run dubins``, from the repository root)::

    python docs/tensorboard_png.py runs/main_job/recipe/dubins/sac-reach_full-seed0 \\
        runs/main_job/baseline/dubins/sac-none-seed0 --step 5000 --out docs/tensorboard.png

Each RUN_DIR is a training run's TensorBoard folder; the image is the one TensorBoard shows under
``eval/trajectories`` at ``--step`` (env frames) for that run, decoded from its event file
unchanged, and the two are pasted left to right. It also prints, per run, the ``eval/success_rate``
logged at that step, for the README's caption.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

from ndclf.files import atomic_write

TAG = "eval/trajectories"


def load_events(run_dir: Path):
    """``run_dir``'s TensorBoard events, every image and scalar kept (read once per run)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    if not any(run_dir.glob("events.out.tfevents.*")):
        raise SystemExit(f"{run_dir}: no TensorBoard event file (run `ndclf run dubins` first)")
    acc = EventAccumulator(str(run_dir), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    return acc


def image_at(acc, run_dir: Path, step: int) -> np.ndarray:
    """The ``eval/trajectories`` image logged at ``step`` (events ``acc`` of ``run_dir``), as
    (H, W, 3) uint8."""
    from PIL import Image

    if TAG not in acc.Tags().get("images", []):
        raise SystemExit(f"{run_dir}: no {TAG} images (was rl.tb_images off?)")
    events = {e.step: e for e in acc.Images(TAG)}
    if step not in events:
        raise SystemExit(f"{run_dir}: no {TAG} at step {step}; logged steps: {sorted(events)}")
    return np.asarray(Image.open(io.BytesIO(events[step].encoded_image_string)).convert("RGB"))


def scalar_at(acc, tag: str, step: int):
    """The scalar ``tag`` logged at ``step`` in the events ``acc`` (None if it was not)."""
    if tag not in acc.Tags().get("scalars", []):
        return None
    return {e.step: e.value for e in acc.Scalars(tag)}.get(step)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs=2, type=Path, help="left and right run folders")
    parser.add_argument("--step", type=int, default=5000, help="env frames of the evaluation")
    parser.add_argument("--out", type=Path, default=Path("docs/tensorboard.png"))
    args = parser.parse_args(argv)
    from PIL import Image

    events = [load_events(run) for run in args.runs]
    images = [image_at(acc, run, args.step) for acc, run in zip(events, args.runs)]
    height = max(im.shape[0] for im in images)
    padded = [np.pad(im, ((0, height - im.shape[0]), (0, 0), (0, 0)), constant_values=255)
              for im in images]
    picture = Image.fromarray(np.concatenate(padded, axis=1))
    atomic_write(args.out, lambda tmp: picture.save(tmp, format="PNG"))
    for acc, run in zip(events, args.runs):
        print(f"{run}: eval/success_rate at {args.step} = {scalar_at(acc, 'eval/success_rate', args.step)}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
