"""The three models: registry, shapes and batching, closed-form checks of the equations."""

import math

import pytest
import torch

from ndclf.systems import SYSTEM_NAMES, drone, dubins_car, get_system, lunar_lander
from ndclf.systems.drone import GRAVITY, K_T, MAX_TILT_COMMAND
from ndclf.systems.lunar_lander import IDENTIFIED_PARAMS, LunarLanderParams

torch.set_num_threads(1)


def test_registry_names_and_unknown_name():
    assert SYSTEM_NAMES == ("dubins", "lunar_lander", "drone")
    dims = {"dubins": (3, 1), "lunar_lander": (6, 2), "drone": (10, 3)}
    for name in SYSTEM_NAMES:
        system = get_system(name)
        assert system.name == name
        assert (system.state_dim, system.control_dim) == dims[name]
    with pytest.raises(KeyError, match="dubins, lunar_lander, drone"):
        get_system("cartpole")


@pytest.mark.parametrize("name", ["dubins", "lunar_lander", "drone"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_shapes_and_batching(name, dtype):
    system = get_system(name)
    gen = torch.Generator().manual_seed(0)
    x = system.sample_states(24, gen, dtype=dtype).reshape(2, 3, 4, system.state_dim)
    lo, hi = system.control_lo.to(dtype), system.control_hi.to(dtype)
    u = lo + torch.rand(2, 3, 4, system.control_dim, generator=gen, dtype=dtype) * (hi - lo)
    out = system.dynamics(x, u)
    assert out.shape == x.shape and out.dtype == dtype
    assert system.control_matrix(x).shape == (2, 3, 4, system.state_dim, system.control_dim)
    # Batched evaluation equals one state at a time.
    flat_x, flat_u = x.reshape(-1, system.state_dim), u.reshape(-1, system.control_dim)
    single = torch.stack([system.dynamics(flat_x[k], flat_u[k]) for k in range(24)])
    torch.testing.assert_close(out.reshape(24, -1), single)
    assert system.hamiltonian(x, torch.ones_like(x)).shape == (2, 3, 4)
    # The goal lies strictly inside the state box.
    assert system.goal.shape == (system.state_dim,)
    assert system.state_lo is not None and torch.all(system.state_lo < system.goal)
    assert torch.all(system.goal < system.state_hi)


def test_dubins_closed_form():
    car = dubins_car()
    x = torch.tensor([[1.0, 2.0, 0.3], [0.0, 0.0, -2.0]], dtype=torch.float64)
    u = torch.tensor([[0.5], [-0.1]], dtype=torch.float64)
    want = torch.tensor([[math.cos(0.3), math.sin(0.3), 0.5], [math.cos(-2.0), math.sin(-2.0), -0.1]],
                        dtype=torch.float64)
    torch.testing.assert_close(car.dynamics(x, u), want)
    assert car.control_hi.item() == pytest.approx(math.pi / 4)
    with pytest.raises(ValueError, match="speed"):
        dubins_car(speed=0.0)


def test_drone_hover_and_attitude_equilibrium():
    model = drone()
    x = torch.zeros(1, 10, dtype=torch.float64)
    hover = torch.tensor([[0.0, 0.0, GRAVITY / K_T]], dtype=torch.float64)
    torch.testing.assert_close(model.dynamics(x, hover), torch.zeros(1, 10, dtype=torch.float64))
    # Holding a tilt command u: θ = u, ω = p₁u is an attitude equilibrium; v̇x = g tan u.
    u1 = 0.2
    x[0, 6], x[0, 8] = u1, 8.0 * u1
    f = model.dynamics(x, torch.tensor([[u1, 0.0, GRAVITY / K_T]], dtype=torch.float64))
    assert f[0, 6].item() == pytest.approx(0.0, abs=1e-12)
    assert f[0, 8].item() == pytest.approx(0.0, abs=1e-12)
    assert f[0, 3].item() == pytest.approx(GRAVITY * math.tan(u1))


def test_drone_attitude_stays_in_box_from_rest():
    """The documented bound |θ| <= |u|max, |ω| <= 8|u|max from rest, under random bang-bang input."""
    model = drone()
    gen = torch.Generator().manual_seed(4)
    x = torch.zeros(64, 10, dtype=torch.float64)
    dt, worst = 1e-3, torch.zeros(2, dtype=torch.float64)
    for step in range(3000):
        if step % 150 == 0:
            sign = torch.sign(torch.rand(64, 2, generator=gen, dtype=torch.float64) - 0.5)
        u = torch.cat([sign * MAX_TILT_COMMAND, torch.full((64, 1), GRAVITY / K_T,
                                                           dtype=torch.float64)], dim=1)
        x = x + dt * model.dynamics(x, u)
        worst = torch.maximum(worst, torch.stack([x[:, 6:8].abs().max(), x[:, 8:10].abs().max()]))
    assert worst[0] <= MAX_TILT_COMMAND * (1 + 1e-3)
    assert worst[1] <= 8 * MAX_TILT_COMMAND * (1 + 1e-3)
    assert worst[0] > 0.9 * MAX_TILT_COMMAND  # the bound is nearly reached, so the check is tight
    assert model.state_hi[6] > worst[0] and model.state_hi[8] > worst[1]


def test_lunar_lander_hover_and_thrust_direction():
    p = IDENTIFIED_PARAMS
    model = lunar_lander()
    x = torch.zeros(1, 6, dtype=torch.float64)
    hover = torch.tensor([[p.gravity / p.main_accel, 0.0]], dtype=torch.float64)
    f = model.dynamics(x, hover)
    assert f[0, 2].item() == pytest.approx(0.0) and f[0, 3].item() == pytest.approx(0.0, abs=1e-12)
    # Tilted counter-clockwise by θ, full main thrust points along (−sin θ, cos θ).
    theta = 0.3
    x[0, 4] = theta
    f = model.dynamics(x, torch.tensor([[1.0, 0.0]], dtype=torch.float64))
    assert f[0, 2].item() == pytest.approx(-p.main_accel * math.sin(theta))
    assert f[0, 3].item() == pytest.approx(-p.gravity + p.main_accel * math.cos(theta))
    # Side thrust to +x turns the lander clockwise.
    f = model.dynamics(torch.zeros(1, 6, dtype=torch.float64), torch.tensor([[0.0, 1.0]],
                                                                            dtype=torch.float64))
    assert f[0, 2].item() == pytest.approx(p.side_accel) and f[0, 5].item() < 0


def test_lunar_lander_rejects_bad_params():
    bad = LunarLanderParams(main_accel=-1.0, side_accel=1.0, gravity=10.0, main_ang_accel=0.0,
                            side_ang_accel=-1.0, damping=0.0)
    with pytest.raises(ValueError, match="params.main_accel"):
        lunar_lander(bad)


@pytest.mark.parametrize("name", ["dubins", "drone"])
def test_constant_control_matrix_promise_holds(name):
    system = get_system(name)
    assert system.constant_control_matrix
    x = system.sample_states(64, generator=torch.Generator().manual_seed(3))
    G = system.control_matrix(x)
    assert torch.equal(G, G[:1].expand_as(G))
    assert not get_system("lunar_lander").constant_control_matrix  # G depends on θ there
