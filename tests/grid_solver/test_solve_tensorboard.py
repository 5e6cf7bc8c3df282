"""The solve's TensorBoard log (ndclf.grid_solver.tensorboard): ``solve_clvf``'s residual
callback, and ``ndclf solve``'s event files read back with TensorBoard's EventAccumulator."""

import io
import json

import numpy as np
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from ndclf.figures import IMAGE_SIZE
from ndclf.grid_solver import Grid, solve_clvf
from ndclf.grid_solver.tensorboard import RESIDUAL_TAG, VALUE_TAG
from ndclf.systems import ControlAffineSystem


def integrator():
    return ControlAffineSystem(1, 1, lambda x: x * 0, lambda x: x.new_ones(*x.shape, 1), [-1.0],
                               [1.0], name="integrator")


def test_on_residual_reports_every_check_of_the_march():
    seen = []
    vg = solve_clvf(integrator(), Grid([-3.0], [3.0], [61]), gamma=1.0, scheme="first",
                    rk_order=1, check_interval=7, progress=False, compile=False,
                    on_residual=lambda step, res, t: seen.append((step, res, t)))
    assert vg.converged and seen
    assert [s for s, _, _ in seen] == list(range(7, vg.iterations + 1, 7))
    assert seen[-1][1] == vg.residual < vg.settings["tol"] <= seen[0][1]
    assert seen[-1][2] == vg.extras["marched_time"]


def test_ndclf_solve_logs_the_residual_and_the_value_slice(tmp_path):
    import argparse

    from PIL import Image

    from ndclf.commands import solve

    data = {"experiment": "tiny", "system": "dubins", "output_dir": str(tmp_path / "out"),
            "subsystems": [{"name": "x1_theta", "shape": [31, 24]}],
            "solver": {"scheme": "first", "rk_order": 1, "progress": False, "compile": False,
                       "gamma": 0.2, "check_interval": 5}}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    parser = argparse.ArgumentParser()
    solve.add_arguments(parser)
    assert solve.main(parser.parse_args([str(path), "--only", "x1_theta"])) == 0
    (row,) = json.loads((tmp_path / "out" / "solve_report.json").read_text())["grids"]
    acc = EventAccumulator(str(tmp_path / "out" / "solve_logs" / "x1_theta"),
                           size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    residuals = acc.Scalars(RESIDUAL_TAG)
    assert [e.step for e in residuals] == list(range(5, row["iterations"] + 1, 5))
    assert np.isclose(residuals[-1].value, row["residual"], rtol=1e-6)
    (image,) = acc.Images(VALUE_TAG)
    assert image.step == row["iterations"] and (image.width, image.height) == IMAGE_SIZE
    decoded = Image.open(io.BytesIO(image.encoded_image_string))
    assert decoded.size == IMAGE_SIZE and np.asarray(decoded.convert("RGB")).std() > 10
