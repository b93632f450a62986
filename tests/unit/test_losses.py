"""PPO, BC and discriminator losses on tiny tensors, against hand computations."""

import math

import numpy as np
import pytest
import torch

from bcgail.algos.bc import bc_loss
from bcgail.learners.base import PolicyBatch
from bcgail.learners.ppo import ppo_losses
from bcgail.nets.policy import ActorCritic
from bcgail.rewards.gail import discriminator_loss, gradient_penalty


def zero_mean_policy(obs_dim: int, act_dim: int, discrete: bool = False) -> ActorCritic:
    torch.manual_seed(0)
    policy = ActorCritic(obs_dim, act_dim, discrete)
    with torch.no_grad():
        policy.actor[-1].weight.zero_()
        policy.actor[-1].bias.zero_()
    return policy


def test_bc_loss_gaussian_is_negative_log_likelihood() -> None:
    policy = zero_mean_policy(2, 2)
    obs = torch.randn(3, 2)
    actions = torch.tensor([[0.0, 1.0], [2.0, 0.0], [1.0, 1.0]])
    # mean 0, std 1: -log p(a) = sum_i 0.5 a_i^2 + 0.5 log(2 pi)
    expected = np.mean([0.5 + math.log(2 * math.pi), 2.0 + math.log(2 * math.pi),
                        1.0 + math.log(2 * math.pi)])
    assert bc_loss(policy, obs, actions).item() == pytest.approx(expected, rel=1e-6)


def test_bc_loss_categorical_is_cross_entropy() -> None:
    policy = zero_mean_policy(3, 4, discrete=True)
    loss = bc_loss(policy, torch.randn(5, 3), torch.tensor([0, 1, 2, 3, 0]))
    assert loss.item() == pytest.approx(math.log(4), rel=1e-6)


def test_ppo_losses_clip_both_ways() -> None:
    policy = zero_mean_policy(1, 1)
    obs = torch.zeros(3, 1)
    actions = torch.zeros(3, 1)
    with torch.no_grad():
        logp_now, _ = policy.log_prob_entropy(obs, actions)
        v_now = policy.value(obs)
    ratios = torch.tensor([1.5, 0.5, 1.5])
    batch = PolicyBatch(obs=obs, actions=actions, logp=logp_now - ratios.log(),
                        values=v_now - 0.5, advantages=torch.tensor([1.0, 1.0, -1.0]),
                        returns=v_now)
    terms = ppo_losses(policy, batch, clip=0.2)
    # min(r A, clip(r) A): 1.2 (clipped), 0.5 (unclipped is smaller), -1.5 (unclipped)
    assert terms["policy"].item() == pytest.approx(-(1.2 + 0.5 - 1.5) / 3, abs=1e-6)
    # unclipped error 0, clipped value v_old + 0.2 is 0.3 off: 0.5 * 0.09
    assert terms["value"].item() == pytest.approx(0.045, abs=1e-6)
    assert terms["entropy"].item() == pytest.approx(0.5 * math.log(2 * math.pi * math.e))


def test_gradient_penalty_of_a_linear_critic() -> None:
    net = torch.nn.Linear(2, 1)
    with torch.no_grad():
        net.weight.copy_(torch.tensor([[3.0, 4.0]]))
    penalty = gradient_penalty(net, torch.randn(16, 2), torch.randn(16, 2))
    assert penalty.item() == pytest.approx((5.0 - 1.0) ** 2)


def test_gradient_penalty_is_zero_for_unit_gradient_and_differentiable() -> None:
    net = torch.nn.Linear(2, 1)
    with torch.no_grad():
        net.weight.copy_(torch.tensor([[0.6, 0.8]]))
    penalty = gradient_penalty(net, torch.randn(8, 2), torch.randn(8, 2))
    assert penalty.item() == pytest.approx(0.0, abs=1e-10)
    net.weight.data.mul_(2)
    penalty = gradient_penalty(net, torch.randn(8, 2), torch.randn(8, 2))
    penalty.backward()
    assert net.weight.grad is not None and net.weight.grad.abs().sum() > 0


def test_discriminator_loss_is_finite_bce() -> None:
    zero = torch.zeros(4)
    assert float(discriminator_loss(zero, zero)) == pytest.approx(2 * math.log(2))
    huge = torch.full((4,), 1e4)
    # a confident, wrong discriminator: finite (softplus), ~1e4 per term
    loss = discriminator_loss(-huge, huge)
    assert math.isfinite(float(loss)) and float(loss) == pytest.approx(2e4)


def test_vanilla_policy_gradient_loss_by_hand() -> None:
    from bcgail.learners.policy_gradient import pg_losses

    policy = zero_mean_policy(1, 1)
    obs = torch.zeros(2, 1)
    actions = torch.tensor([[0.0], [1.0]])
    v = policy.value(obs).detach()
    batch = PolicyBatch(obs=obs, actions=actions, logp=torch.zeros(2), values=v,
                        advantages=torch.tensor([2.0, -1.0]), returns=v + 1.0)
    terms = pg_losses(policy, batch)
    # log N(0 | 0, 1) = -0.5 log 2pi ; log N(1 | 0, 1) = -0.5 - 0.5 log 2pi
    l0, l1 = -0.5 * math.log(2 * math.pi), -0.5 - 0.5 * math.log(2 * math.pi)
    assert terms["policy"].item() == pytest.approx(-(2.0 * l0 - 1.0 * l1) / 2, rel=1e-6)
    assert terms["value"].item() == pytest.approx(0.5, rel=1e-6)
