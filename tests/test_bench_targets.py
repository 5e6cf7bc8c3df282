"""Smoke tests of the issue-24 speed benchmarks: they run at tiny sizes and print their ratios
against the anchors measured in the same run (the timings themselves are not tested)."""

import argparse

import torch

torch.set_num_threads(1)


def test_bench_dclf_prints_both_anchor_ratios(capsys):
    from ndclf.bench import dclf

    parser = argparse.ArgumentParser()
    dclf.add_arguments(parser)
    assert dclf.main(parser.parse_args(["--batch", "8", "--calls", "2", "--rounds", "1"])) == 0
    out = capsys.readouterr().out
    assert "plain autograd, 3 tanh MLPs" in out and "plain autograd, 3 softplus MLPs" in out
    assert out.count("(target >= 3: ") == 2 and "matmuls alone" in out


def test_plain_anchor_and_floor_match_the_dclf_shapes():
    from ndclf.bench.dclf import matmul_floor, plain_mlps, softplus_twin
    from ndclf.neural.dclf import DCLF
    from ndclf.neural.model import SubsystemCLVF

    nets = [SubsystemCLVF([-1.0] * k, [1.0] * k, [False] * k, hidden=[8, 8], output_features=3,
                          epsilon=0.1) for k in (4, 2)]
    W = DCLF(nets, [(0, 2, 4, 5), (1, 3)], 6)
    x = torch.randn(5, 6)
    w, g = plain_mlps(W, "tanh", 0)(x)
    assert w.shape == (5,) and g.shape == (5, 6) and float(g.abs().max()) > 0
    matmul_floor(W, 5)()
    twin = softplus_twin(W, 0)
    assert twin.activation == "softplus" and twin.groups == W.groups


def test_bench_shaping_reports_the_overhead_against_the_unshaped_training_env():
    from ndclf.bench.rl import bench_shaping

    args = argparse.Namespace(num_envs=1, checkpoint="checkpoints/dubins", repeats=1)
    calls = []
    sh = bench_shaping(args, update=lambda: calls.append(1))
    assert sh["env_step_shaped"] > 0 and sh["env_step_unshaped"] > 0 and calls
    assert sh["train_step"] == sh["env_step_shaped"] + sh["update"]
    assert 0 <= sh["overhead_fraction"] < 1


def test_product5d_model_and_target_are_the_closed_forms():
    from ndclf.bench.grid import double_integrators, product_target

    system = double_integrators(2, 1)
    x = torch.tensor([[1.0, -0.5, 2.0, 0.25, -1.5], [0.1, 0.2, -0.3, -0.4, 0.5]])
    u = torch.tensor([[0.3, -1.0, 0.7], [1.0, 0.0, -0.2]])
    expect = torch.stack([x[:, 1], u[:, 0], x[:, 3], u[:, 1], u[:, 2]], dim=-1)
    assert torch.allclose(system.dynamics(x, u), expect)
    assert system.control_dim == 3 and system.state_dim == 5
    parts = torch.stack([x[:, :2].norm(dim=-1), x[:, 2:4].norm(dim=-1), x[:, 4].abs()])
    assert torch.equal(product_target(x), parts.amax(0))
    assert torch.equal(product_target(x[:, :4]), parts[:2].amax(0))  # the 4D case is unchanged
