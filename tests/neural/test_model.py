"""The subsystem network: nonnegative, exactly zero at its anchor, angle features periodic."""

import math

import pytest
import torch

from ndclf.neural.model import SubsystemCLVF, apply_features, feature_plan


@pytest.mark.parametrize("activation", ["tanh", "softplus"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_untrained_nonnegative_and_zero_at_anchor(activation, seed):
    g = torch.Generator().manual_seed(seed)
    anchor = [0.5, math.pi / 2, -1.0]
    net = SubsystemCLVF([-2, -math.pi, -3], [2, math.pi, 1], [False, True, False], anchor=anchor,
                        scale=7.0, epsilon=0.05, activation=activation, generator=g)
    z = torch.rand(4096, 3, generator=g) * torch.tensor([8.0, 12.0, 8.0]) - 4.0  # also off the box
    v = net(z).detach()
    assert v.shape == (4096,)
    assert float(v.min()) >= 0.0
    assert float(v.max()) > 0.0
    assert float(net(torch.tensor([anchor])).detach()[0]) == 0.0


def test_angle_features_are_periodic():
    net = SubsystemCLVF([-5, -math.pi], [5, math.pi], [False, True], scale=3.0,
                        generator=torch.Generator().manual_seed(0))
    z = torch.rand(256, 2) * 4 - 2
    shifted = z + torch.tensor([0.0, 2 * math.pi])
    torch.testing.assert_close(net(z), net(shifted), atol=1e-5, rtol=1e-5)


def test_features_and_derivatives_match_autograd():
    plan = feature_plan([-2.0, 0.0], [4.0, 2 * math.pi], [False, True])
    assert plan["state"] == [0, 1, 1] and plan["floor"] == [1.0, 0.0, 0.0]
    kind = torch.tensor(plan["kind"])
    a, b = torch.tensor(plan["a"], dtype=torch.float64), torch.tensor(plan["b"], dtype=torch.float64)
    z = torch.rand(64, 3, dtype=torch.float64, requires_grad=True)
    f, df = apply_features(z, kind, a, b)
    # non-angle slot maps the box onto [-1, 1]
    lin = apply_features(torch.tensor([[-2.0, 0, 0], [4.0, 0, 0]], dtype=torch.float64), kind, a, b)[0]
    torch.testing.assert_close(lin[:, 0], torch.tensor([-1.0, 1.0], dtype=torch.float64))
    (auto,) = torch.autograd.grad(f.sum(), z)  # each slot reads its own column
    torch.testing.assert_close(df, auto)


def test_cone_shape_matches_abs_near_anchor():
    # V = scale·(sqrt(ε x̂² + δ²) − δ) with φ ≡ constant is a rounded cone |x|·sqrt(ε)·scale
    net = SubsystemCLVF([-1.0], [1.0], [False], scale=2.0, epsilon=0.25, delta=1e-6,
                        hidden=[4], output_features=2)
    for layer in net.layers:
        torch.nn.init.zeros_(layer.weight)
    x = torch.tensor([[-0.5], [0.2], [0.8]])
    torch.testing.assert_close(net(x), 2.0 * 0.5 * x.abs()[:, 0], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("kwargs, word", [
    ({"scale": 0.0}, "scale"), ({"epsilon": -1.0}, "epsilon"), ({"delta": 0.0}, "delta"),
    ({"activation": "relu"}, "activation"), ({"anchor": [0.0, 0.0]}, "anchor"),
])
def test_bad_arguments(kwargs, word):
    with pytest.raises(ValueError, match=word):
        SubsystemCLVF([-1.0], [1.0], [False], **kwargs)


def test_architecture_round_trip():
    net = SubsystemCLVF([-1.0, -math.pi], [1.0, math.pi], [False, True], anchor=[0.0, 1.0],
                        scale=4.0, hidden=[8, 8], epsilon=0.1)
    other = SubsystemCLVF.from_architecture(net.architecture())
    other.load_state_dict(net.state_dict())
    z = torch.randn(32, 2)
    torch.testing.assert_close(net(z), other(z))
