"""The fit's TensorBoard picture (ndclf.neural.fit_images): the decrease map's categories on a
known case, and a short 2D fit whose event file holds ``fit/slice`` at the stated size."""

import io

import numpy as np
import torch
from torch import nn

from ndclf.figures import PANELS_SIZE
from ndclf.grid_solver import Grid, ValueGrid
from ndclf.neural.fit import fit_subsystem
from ndclf.neural.fit_images import FIT_TAG, compare_on
from ndclf.neural.settings import FitSettings

from neural_helpers import closed_form, closed_form_grid, integrator


class Linear(nn.Module):
    """V(x) = x: decreases at rate γ = 1 only where x <= 1 (min_u V'u + V = x − 1)."""

    def forward(self, z):
        return z[:, 0]


def test_decrease_map_names_where_the_network_fails_and_the_grid_holds():
    vg, system = closed_form_grid(), integrator()
    x = torch.tensor([[-2.0], [0.5], [0.9], [1.2], [2.0]])
    c = compare_on(Linear(), vg, system, x, cap=1e9, tol_abs=1e-6)
    # the closed-form grid decreases everywhere; V = x fails for x > 1
    assert c["decrease"].tolist() == [0, 0, 0, 1, 1]
    np.testing.assert_allclose(c["grid"], closed_form(x[:, 0], 1.0, 1.0).numpy(), rtol=1e-3)
    np.testing.assert_allclose(c["diff"], x[:, 0].numpy() - c["grid"], atol=1e-6)
    clipped = compare_on(Linear(), vg, system, x, cap=1.0, tol_abs=1e-6)
    assert clipped["grid"].max() <= 1.0 and clipped["decrease"].tolist()[-1] == 2  # not fitted


def test_a_2d_fit_writes_its_slice_image(tmp_path):
    from PIL import Image
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    grid = Grid([-2.0, -2.0], [2.0, 2.0], [41, 41])
    states = grid.states(dtype=torch.float64)
    values = closed_form(states[..., 0], 1.0, 1.0) + closed_form(states[..., 1], 1.0, 1.0)
    vg = ValueGrid(values, grid, gamma=1.0, system_name="integrator2")
    settings = FitSettings(hidden=[16], train_samples=512, val_samples=256, batch_size=256,
                           max_epochs=1, patience=5, max_time=None, progress=False)
    fit_subsystem(vg, integrator(box=2.0, dims=2), settings, log_dir=tmp_path, name="twod")
    (run,) = {p.parent for p in (tmp_path / "twod").rglob("events.out.tfevents.*")}
    acc = EventAccumulator(str(run), size_guidance={"images": 0})
    acc.Reload()
    assert FIT_TAG in acc.Tags()["images"]
    (image,) = acc.Images(FIT_TAG)
    assert (image.width, image.height) == PANELS_SIZE
    decoded = Image.open(io.BytesIO(image.encoded_image_string))
    assert decoded.size == PANELS_SIZE and np.asarray(decoded.convert("RGB")).std() > 10
    assert "val/rel_l2" in acc.Tags()["scalars"]  # beside the fit's own scalars
