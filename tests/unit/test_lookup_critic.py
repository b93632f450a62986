"""The lookup critic's written-out gradient (bcgail.nets.lookup_critic) against autograd's
double backward of the same loss, and GAIL's update taking it."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from bcgail.nets import lookup_critic
from bcgail.nets.lookup import EgoLookupPairNet, IndexedGrids
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator, discriminator_loss
from bcgail.rewards.log_d import LogDReward
from tests.conftest import assert_same_grads
from tests.unit.test_lookup_encoder import grids


def pair_rows(net: EgoLookupPairNet, n: int, seed: int) -> IndexedGrids:
    x = grids(n, 10, seed=seed)
    actions = torch.nn.functional.one_hot(
        torch.randint(0, 6, (n,), generator=torch.Generator().manual_seed(seed)), 6).float()
    return IndexedGrids.of(torch.cat([x, actions], 1), net.lookup)


@pytest.mark.parametrize("scale", [1.0, 8.0])
def test_the_written_out_critic_gradient_is_autograds(scale: float) -> None:
    # scale 8: a critic far from its start, whose penalty norms are far from 1 and whose
    # tanh units saturate, so that every term of the second derivative counts.
    torch.manual_seed(0)
    net = EgoLookupPairNet((10, 10), 9, 6, 32)
    with torch.no_grad():
        for p in net.rest.parameters():
            p.mul_(scale)
        net.lookup.bias.normal_()
    twin = copy.deepcopy(net)
    e, p = pair_rows(net, 256, 1), pair_rows(net, 256, 2)
    u = torch.rand(256, 1, generator=torch.Generator().manual_seed(3))

    d_e, d_p, penalty = net.logits_and_penalty(e, p, u)
    want = discriminator_loss(d_e, d_p) + 10.0 * penalty
    want.backward()
    got = lookup_critic.bce_penalty_backward(twin, e, p, u, 10.0)

    torch.testing.assert_close(got, want.detach(), rtol=1e-5, atol=1e-6)
    assert_same_grads(net, twin)


def critic(cls: type, seed: int = 0) -> GAILDiscriminator:
    return cls(100, 6, True, DiscriminatorConfig(hidden=32, batch_size=128,
                                                 warmup_iterations=0, epochs=2),
               torch.Generator().manual_seed(seed), obs_categories=9, grid=(10, 10),
               action_head=True, lookup=True)


def grid_pairs(n: int, seed: int) -> Pairs:
    x = grids(n, 10, seed=seed).numpy()
    actions = np.random.default_rng(seed).integers(0, 6, n)
    return Pairs(x, actions, x)


def test_gail_and_log_d_critics_take_the_written_out_step_and_learn_as_autograd() -> None:
    assert critic(GAILDiscriminator)._written_out() and critic(LogDReward)._written_out()

    class OwnLoss(LogDReward):
        def loss(self, logits_expert, logits_policy):  # type: ignore[no-untyped-def]
            return logits_policy.mean() - logits_expert.mean()

    # A critic with a loss of its own goes through autograd.
    assert not critic(OwnLoss)._written_out()
    torch.manual_seed(0)
    fast = critic(LogDReward)
    slow = copy.deepcopy(fast)
    slow._written_out = lambda: False  # type: ignore[method-assign]
    policy, expert = grid_pairs(512, 1), grid_pairs(512, 2)
    for model in (fast, slow):
        row = model.update(policy, expert, 0)
        assert row["disc_loss"] > 0
    # Four Adam steps from the same start and the same draws: the same critic to float32
    # rounding (Adam's first steps move each weight by about lr whatever the gradient's
    # size, so weights whose gradient is near 0 may differ by up to that).
    for a, b in zip(fast.net.parameters(), slow.net.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=2e-3)
    torch.testing.assert_close(fast.logits(policy), slow.logits(policy), rtol=1e-3,
                               atol=1e-3)
    assert torch.equal(fast.generator.get_state(), slow.generator.get_state())
