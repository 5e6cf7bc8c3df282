"""DCLF.value_and_grad (first layer folded over full states, hand-written backward) against
autograd, and DCLF.forward against the op sequence the shaping rewards were recorded with.

* float64, random weights and inputs: values and gradients equal autograd through ``forward`` to
  rounding, for every activation, combination, depth, with and without angle slots and floors;
* the fitted drone checkpoint in float32: values within 1e-6 and gradients within 2e-6
  (relative) of autograd through ``forward``;
* the derived tensors follow ``.double()`` and ``load_state_dict``;
* ``forward`` is bit for bit the original sequence of ops (shaped rewards depend on it).
"""

import math
from pathlib import Path

import pytest
import torch

from ndclf.neural.dclf import DCLF, combine_values, load_dclf
from ndclf.neural.model import SubsystemCLVF, apply_features
from ndclf.systems import get_system

ROOT = Path(__file__).resolve().parents[2]
# drone-like layout (4, 4, 2 states) on a 10D state that leaves state 8 unread; with angles,
# state 9 is periodic and read by two groups (as Dubins' θ is)
GROUPS = [(0, 3, 6, 9), (1, 4, 7, 9), (2, 5)]


def make_dclf(activation="tanh", angles=False, hidden=(16, 16), combine="sum", seed=0,
              floor=True):
    g = torch.Generator().manual_seed(seed)
    nets = []
    for s, grp in enumerate(GROUPS):
        k = len(grp)
        per = [angles and grp[j] == 9 for j in range(k)]
        lo = [-math.pi if p else -2.0 - j for j, p in enumerate(per)]
        hi = [math.pi if p else 3.0 + j for j, p in enumerate(per)]
        anchor = [0.3 * (s + 1)] + [0.0] * (k - 1)
        nets.append(SubsystemCLVF(lo, hi, per, anchor=anchor, scale=2.0 + s,
                                  epsilon=0.05 * (s + 1) if floor else 0.0,
                                  hidden=list(hidden), output_features=4, activation=activation,
                                  generator=g))
    return DCLF(nets, GROUPS, 10, combine=combine)


def autograd(W, x):
    xr = x.clone().requires_grad_(True)
    w = W(xr)
    (g,) = torch.autograd.grad(w.sum(), xr)
    return w.detach(), g


@pytest.mark.parametrize("activation", ["tanh", "softplus"])
@pytest.mark.parametrize("angles", [False, True])
@pytest.mark.parametrize("combine", ["sum", "max", "smoothmax"])
@pytest.mark.parametrize("hidden", [(16, 16), (8,), ()])
def test_equals_autograd_in_float64(activation, angles, combine, hidden):
    W = make_dclf(activation, angles, hidden, combine, seed=3).double()
    x = torch.randn(300, 10, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 3
    w, grad = W.value_and_grad(x)
    wa, ga = autograd(W, x)
    assert w.dtype == grad.dtype == torch.float64 and grad.shape == (300, 10)
    torch.testing.assert_close(w, wa, atol=1e-12, rtol=1e-12)
    torch.testing.assert_close(grad, ga, atol=1e-11 * float(ga.abs().max()), rtol=1e-10)
    assert float(grad.abs().max()) > 0
    read = sorted({i for g in GROUPS for i in g})
    if combine == "sum":  # every state a subsystem reads gets its gradient, the others none
        assert bool((grad[:, read].abs().amax(0) > 0).all())
    assert float(grad[:, [i for i in range(10) if i not in read]].abs().max()) == 0.0


def test_floorless_and_float32_defaults():
    W = make_dclf(floor=False, seed=4)
    x = torch.randn(64, 10, generator=torch.Generator().manual_seed(2))
    w, grad = W.value_and_grad(x)
    assert w.dtype == grad.dtype == torch.float32
    wa, ga = autograd(W.double(), x.double())
    torch.testing.assert_close(grad.double(), ga, atol=1e-5 * float(ga.abs().max()), rtol=1e-4)
    torch.testing.assert_close(w.double(), wa, atol=1e-6, rtol=1e-5)


def test_fitted_drone_float32_within_1e6_of_autograd():
    path = ROOT / "checkpoints" / "drone"
    if not (path / "dclf.json").is_file():
        pytest.skip("no drone checkpoint")
    W = load_dclf(path)
    x = get_system("drone").sample_states(512, torch.Generator().manual_seed(0), torch.float32)
    w, grad = W.value_and_grad(x)
    wf, gf = autograd(W, x)  # float32 autograd through forward (the shaping's values)
    assert float(((w - wf).abs() / wf.abs().clamp_min(1e-3)).max()) <= 1e-6
    assert float((grad - gf).abs().max()) <= 2e-6 * float(gf.abs().max())
    assert float((grad - gf).norm(dim=1).max() / gf.norm(dim=1).min()) <= 1e-5
    # and both against float64 truth
    w64, g64 = autograd(load_dclf(path).double(), x.double())
    assert float((grad.double() - g64).abs().max()) <= 2e-6 * float(g64.abs().max())


def test_derived_tensors_follow_dtype_and_state_dict():
    W = make_dclf(angles=True, seed=5)
    x = torch.randn(32, 10, generator=torch.Generator().manual_seed(3))
    W.value_and_grad(x)  # build the float32 tensors first
    W64 = W.double()
    w, g = W64.value_and_grad(x.double())
    assert w.dtype == g.dtype == torch.float64
    torch.testing.assert_close(g, autograd(W64, x.double())[1], atol=1e-12, rtol=1e-10)
    other = make_dclf(angles=True, seed=6).double()
    W64.load_state_dict(other.state_dict())
    torch.testing.assert_close(W64.value_and_grad(x.double())[1],
                               other.value_and_grad(x.double())[1], atol=1e-12, rtol=1e-10)


def _original_forward(W, x):
    """W(x) by the op sequence DCLF.forward had when the study rows were recorded (stacked
    features with their derivatives, the layers, the values, combine_values)."""
    S, F = W.slot_a.shape[0], W.slot_a.shape[2]
    z = x.to(W.slot_a.dtype).index_select(1, W.slot_index).view(-1, S, F).transpose(0, 1)
    if not W.has_angles:
        f = torch.addcmul(W.slot_b, z, W.slot_a)
    else:
        f = apply_features(z, W.slot_kind, W.slot_a, W.slot_b)[0]
    h = f
    for li in range(W.num_layers):
        pre = torch.baddbmm(getattr(W, f"bias{li}"), h, getattr(W, f"weight{li}"))
        if li == W.num_layers - 1:
            h = pre
        elif W.activation == "tanh":
            h = pre.tanh_()
        else:
            h = torch.nn.functional.softplus(pre)
    q = torch.linalg.vecdot(h, h)
    if W.has_floor:
        e = (f - W.f_star) * W.sqrt_floor
        q = q + torch.linalg.vecdot(e, e)
    root = torch.sqrt(q + W.delta * W.delta)
    values = W.scale * q / (root + W.delta)
    return combine_values(values, W.combine, W.temperature)[0]


@pytest.mark.parametrize("name", ["dubins", "drone"])
@pytest.mark.parametrize("combine", ["sum", "max", "smoothmax"])
def test_forward_is_bit_identical_to_the_recorded_ops(name, combine):
    path = ROOT / "checkpoints" / name
    if not (path / "dclf.json").is_file():
        pytest.skip(f"no {name} checkpoint")
    W = load_dclf(path, combine=combine)
    system = get_system(name)
    for batch in (1, 5, 256):
        x = system.sample_states(batch, torch.Generator().manual_seed(batch), torch.float32)
        with torch.no_grad():
            assert torch.equal(W(x), _original_forward(W, x))


@pytest.mark.parametrize("activation", ["tanh", "softplus"])
@pytest.mark.parametrize("angles", [False, True])
def test_forward_bit_identical_on_random_networks(activation, angles):
    W = make_dclf(activation, angles, seed=7)
    x = torch.randn(50, 10, generator=torch.Generator().manual_seed(4)) * 2
    with torch.no_grad():
        assert torch.equal(W(x), _original_forward(W, x))
