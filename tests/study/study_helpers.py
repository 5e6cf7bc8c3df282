"""Helpers of the study tests: a tiny Dubins config and records built from planned runs, so that
planning, reports and selection are tested without training."""

from pathlib import Path

import yaml

from ndclf.config import load_config, to_dict

REPO = Path(__file__).resolve().parents[2]


def tiny_config(root: Path, study: dict) -> Path:
    """``root/tiny.yaml``: unshaped SAC on Dubins, 100 frames, run folders and results below
    ``root``, with the ``study:`` section ``study`` (its ``results_dir`` set to
    ``root/res/dubins``)."""
    data = {
        "experiment": "tiny", "system": "dubins",
        "checkpoint_dir": str(REPO / "checkpoints" / "dubins"),
        "output_dir": str(root / "outputs"),
        "rl": {"algo": "sac", "shaping": "none", "frames": 100, "log_dir": str(root / "runs"),
               "sac": {"init_random_frames": 50}},  # below rl.frames: a run that learns
        "study": {"results_dir": str(root / "res" / "dubins"), **study}}
    path = root / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def fake_record(spec, success) -> dict:
    """A finished record of the planned run ``spec`` (its resolved config), evaluated at 50 and
    100 frames with success rate ``success(frames)`` (a number: the same at both)."""
    rate = success if callable(success) else (lambda f: success)
    cfg = load_config(spec.config_path, list(spec.overrides))
    evals = [{"frames": f, "sim_seconds": f * 0.01, "episodes": f // 20, "wall_time": 1.0,
              "success_rate": float(rate(f)), "mean_return": -1.0, "final_distance": 0.5,
              "episode_length": 20.0} for f in (50, 100)]
    return {"variant": spec.variant, "seed": spec.seed, "system": "dubins",
            "config": to_dict(cfg), "resumed": False,
            "result": {"finished": True, "total_frames": 100, "dt": 0.01, "wall_time": 2.0,
                       "frames": 100, "episodes": 5, "final_eval": evals[-1], "evals": evals}}
