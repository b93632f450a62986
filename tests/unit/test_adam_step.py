"""The learner's clip-then-Adam step equals ``clip_grad_norm_`` then ``Adam.step()`` to
the bit, through learning-rate changes and a state reload, and leaves other optimisers to
torch."""

from __future__ import annotations

import copy

import torch
from torch import nn

from bcgail.learners.adam_step import ClippedAdamStep
from bcgail.learners.base import LearnerConfig, make_optimizer


def _net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Embedding(300, 16), nn.Linear(16, 16), nn.Linear(16, 3))


def _set_grads(params: list[nn.Parameter], step: int) -> None:
    g = torch.Generator().manual_seed(step)
    # Every other step's gradient is small enough not to be clipped.
    scale = 10.0 if step % 2 else 1e-3
    for p in params:
        p.grad = scale * torch.randn(p.shape, generator=g)
        p.grad[0] = 0.0  # rows without gradient, as in a lookup table


def test_the_direct_step_is_torchs_to_the_bit() -> None:
    ours, theirs = _net(), _net()
    mine, other = list(ours.parameters()), list(theirs.parameters())
    config = LearnerConfig(lr=1e-2, adam_eps=1e-5, max_grad_norm=0.5)
    opt_a, opt_b = make_optimizer(mine, config), make_optimizer(other, config)
    step = ClippedAdamStep(opt_a, mine, config.max_grad_norm)
    assert step.direct
    for i in range(8):
        for opt in (opt_a, opt_b):
            opt.param_groups[0]["lr"] = 1e-2 * (1 - i / 10)  # the learner's linear decay
        if i == 4:  # a checkpoint's load replaces the state tensors
            opt_a.load_state_dict(copy.deepcopy(opt_a.state_dict()))
        _set_grads(mine, i)
        _set_grads(other, i)
        step()
        nn.utils.clip_grad_norm_(other, config.max_grad_norm)
        opt_b.step()
        for a, b in zip(mine, other, strict=True):
            assert torch.equal(a, b) and torch.equal(a.grad, b.grad)
            for key in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(opt_a.state[a][key], opt_b.state[b][key]), key
    assert not torch.equal(mine[0], _net()[0].weight)  # it did learn


def test_other_optimisers_go_through_torch() -> None:
    net = _net()
    params = list(net.parameters())
    rmsprop = make_optimizer(params, LearnerConfig(optimizer="rmsprop"))
    assert not ClippedAdamStep(rmsprop, params, 0.5).direct
    plain = torch.optim.Adam(params, lr=1e-3)  # not fused
    assert not ClippedAdamStep(plain, params, 0.5).direct
    # A different parameter list than the optimiser's: torch's calls too.
    fused = make_optimizer(params, LearnerConfig())
    assert not ClippedAdamStep(fused, params[:2], 0.5).direct
    before = [p.detach().clone() for p in params]
    _set_grads(params, 1)
    ClippedAdamStep(rmsprop, params, 0.5)()
    assert all(not torch.equal(a, b) for a, b in zip(before, params, strict=True))
