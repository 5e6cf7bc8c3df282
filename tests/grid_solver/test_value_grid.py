import json
import math

import pytest
import torch

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.grid_solver.value_grid import interpolate, node_gradient


def _bilinear_grid():
    grid = Grid([-1.0, 0.0], [1.0, 2.0], [11, 9])
    X = grid.states()
    values = 1.0 + 2.0 * X[..., 0] - 3.0 * X[..., 1] + 0.5 * X[..., 0] * X[..., 1]
    return grid, ValueGrid(values, grid, gamma=1.0)


def test_multilinear_interpolation_is_exact_for_bilinear_functions():
    grid, vg = _bilinear_grid()
    x = torch.rand(200, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    x = x * torch.tensor([2.0, 2.0], dtype=torch.float64) + torch.tensor([-1.0, 0.0], dtype=torch.float64)
    expect = 1.0 + 2.0 * x[:, 0] - 3.0 * x[:, 1] + 0.5 * x[:, 0] * x[:, 1]
    assert torch.allclose(vg(x), expect, atol=1e-12)
    # the gradient of a bilinear function is linear: node gradients are exact, so is their interpolant
    grad = vg.grad(x)
    assert torch.allclose(grad[:, 0], 2.0 + 0.5 * x[:, 1], atol=1e-12)
    assert torch.allclose(grad[:, 1], -3.0 + 0.5 * x[:, 0], atol=1e-12)
    v2, g2 = vg.value_and_grad(x)
    assert torch.equal(v2, vg(x)) and torch.allclose(g2, grad, atol=1e-14)


def _corner_by_corner(fields, grid, x):
    """Reference multilinear interpolant: one cell corner at a time, weights multiplied in axis
    order, corners summed in order (the rounding committed reach-shaped rows were made with)."""
    flat = fields.reshape(fields.shape[0], -1)
    cells = [grid.bracket(i, x[:, i]) for i in range(grid.ndim)]
    strides = [math.prod(grid.shape[i + 1:]) for i in range(grid.ndim)]
    out = torch.zeros(fields.shape[0], x.shape[0], dtype=fields.dtype)
    for corner in range(1 << grid.ndim):
        index, weight = torch.zeros_like(cells[0][0]), torch.ones_like(cells[0][2])
        for i, (i0, i1, t) in enumerate(cells):
            up = (corner >> i) & 1
            index = index + (i1 if up else i0) * strides[i]
            weight = weight * (t if up else 1 - t)
        out += weight * flat[:, index]
    return out


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_4d_interpolation_exact_on_multilinear_and_bit_identical_to_the_corner_loop(dtype):
    grid = Grid([-1.0, 0.0, -math.pi, -2.0], [1.0, 2.0, math.pi, 2.0], [7, 5, 8, 6],
                [False, False, True, False])
    X = grid.states(dtype)

    def f(z):  # linear in each coordinate separately (the periodic axis enters only at nodes)
        return 1.0 + z[..., 0] - 2.0 * z[..., 1] * z[..., 3] + 0.5 * z[..., 0] * z[..., 1] * z[..., 3]
    vg = ValueGrid(f(X) + torch.cos(X[..., 2]), grid)
    gen = torch.Generator().manual_seed(1)
    x = torch.rand(300, 4, dtype=dtype, generator=gen)
    x = x * torch.tensor([2.0, 2.0, 2 * math.pi, 4.0], dtype=dtype) \
        + torch.tensor([-1.0, 0.0, -math.pi, -2.0], dtype=dtype)
    x[:, 2] = grid.axis(2, dtype)[torch.randint(0, 8, (300,), generator=gen)]  # on theta nodes
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    assert torch.allclose(vg(x), f(x) + torch.cos(x[:, 2]), atol=tol)
    fields = torch.stack([vg.values, 2 * vg.values - 1])
    x = torch.rand(300, 4, dtype=dtype, generator=gen) * 6 - 3   # off-box and wrapped states too
    assert torch.equal(interpolate(fields, grid, x), _corner_by_corner(fields, grid, x))


def test_off_grid_states_are_clamped_to_the_box():
    grid, vg = _bilinear_grid()
    outside = torch.tensor([[3.0, 5.0], [-7.0, 1.0]], dtype=torch.float64)
    projected = torch.tensor([[1.0, 2.0], [-1.0, 1.0]], dtype=torch.float64)
    assert torch.equal(vg(outside), vg(projected))
    assert torch.equal(vg.grad(outside), vg.grad(projected))


def test_periodic_axis_wraps():
    grid = Grid([-math.pi], [math.pi], [64], [True])
    vg = ValueGrid(torch.sin(grid.axis(0)) + 2.0, grid)
    x = torch.tensor([[0.3], [2.9], [-3.1]], dtype=torch.float64)
    for k in (-2, 1, 3):
        assert torch.allclose(vg(x + 2 * math.pi * k), vg(x), atol=1e-12)
    # interpolation across the seam (between the last node and the first) is still accurate
    seam = torch.tensor([[math.pi - 0.01]], dtype=torch.float64)
    assert abs(float(vg(seam)) - (math.sin(math.pi - 0.01) + 2.0)) < 2e-3
    assert abs(float(vg.grad(seam)) - math.cos(math.pi - 0.01)) < 5e-3


def test_node_gradient_second_order_on_quadratics():
    grid = Grid([0.0, -1.0], [2.0, 1.0], [9, 7])
    X = grid.states()
    values = X[..., 0] ** 2 + 3 * X[..., 0] * X[..., 1] - X[..., 1] ** 2
    grad = node_gradient(values, grid)  # exact for quadratics, including the one-sided ends
    assert torch.allclose(grad[0], 2 * X[..., 0] + 3 * X[..., 1], atol=1e-12)
    assert torch.allclose(grad[1], 3 * X[..., 0] - 2 * X[..., 1], atol=1e-12)


def test_save_load_round_trip(tmp_path):
    grid, vg = _bilinear_grid()
    vg.converged, vg.residual, vg.iterations, vg.scis_level = True, 1.5e-4, 321, 0.25
    vg.settings = {"scheme": "weno5"}
    vg.system_name = "toy"
    path = tmp_path / "sub" / "toy.pt"
    vg.save(path)
    raw = torch.load(path, weights_only=True)
    assert set(raw) == {"values", "metadata"} and json.loads(raw["metadata"])["iterations"] == 321
    back = ValueGrid.load(path)
    assert torch.equal(back.values, vg.values) and back.grid == vg.grid
    assert back.metadata() == vg.metadata()
    x = torch.tensor([[0.1, 0.7]], dtype=torch.float64)
    assert torch.equal(back(x), vg(x))
    assert not list(path.parent.glob("*.tmp"))  # atomic write leaves no temp file


def test_bad_inputs():
    grid, vg = _bilinear_grid()
    with pytest.raises(ValueError, match="grid shape"):
        ValueGrid(torch.zeros(3, 3), grid)
    with pytest.raises(ValueError, match=r"\(batch, 2\)"):
        vg(torch.zeros(4, 3))
    with pytest.raises(TypeError):
        vg([[0.0, 0.0]])
