"""PPO's written-out gradient for the lookup actor-critic (bcgail.learners.lookup_ppo)
against the same loss under autograd."""

from __future__ import annotations

import copy

import pytest
import torch

from bcgail.algos.bc import BCTerm
from bcgail.learners import lookup_ppo
from bcgail.learners.base import LearnerConfig, LikelihoodTerm, PolicyBatch
from bcgail.learners.ppo import make_ppo, ppo_losses
from bcgail.nets.lookup import IndexedGrids
from bcgail.nets.policy import ActorCritic
from tests.conftest import assert_same_grads
from tests.unit.test_lookup_encoder import grids

CLIP = 0.2


def rollout_batch(ac: ActorCritic, n: int, seed: int) -> PolicyBatch:
    """A minibatch whose old log-probabilities and values are the current ones moved by
    noise, so that ratios and value changes fall both inside and outside the clip range."""
    g = torch.Generator().manual_seed(seed)
    x = grids(n, 10, seed=seed)
    actions = torch.randint(0, 6, (n,), generator=g).float()
    with torch.no_grad():
        logp, _, v = ac.evaluate(x, actions)
    return PolicyBatch(obs=IndexedGrids.of(x, ac.encode.lookup),  # type: ignore[arg-type]
                       actions=actions,
                       logp=logp + 0.3 * torch.randn(n, generator=g),
                       values=v + 0.3 * torch.randn(n, generator=g),
                       advantages=torch.randn(n, generator=g),
                       returns=v + torch.randn(n, generator=g))


def bc_term(seed: int) -> BCTerm:
    x = grids(400, 10, seed=seed + 100)
    actions = torch.randint(0, 6, (400,), generator=torch.Generator().manual_seed(seed))
    return BCTerm(x.numpy(), actions.numpy(), 0.3, 128, torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("with_bc", [True, False])
def test_the_written_out_gradient_is_autograds(with_bc: bool) -> None:
    torch.manual_seed(0)
    ac = ActorCritic(100, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(10, 10))
    with torch.no_grad():  # a softmax far from uniform: every term of its gradient counts
        ac.actor[-1].weight.mul_(50)
    twin = copy.deepcopy(ac)
    mb = rollout_batch(ac, 512, seed=1)
    pg_weight, value_coef, entropy_coef = 0.7, 0.5, 0.01
    want_bc, got_bc = (bc_term(2), bc_term(2)) if with_bc else (None, None)

    terms = ppo_losses(ac, mb, CLIP)
    loss = (pg_weight * terms["policy"] + value_coef * terms["value"]
            - entropy_coef * terms["entropy"])
    if want_bc is not None:
        loss = loss + want_bc(ac)
    loss.backward()
    got = lookup_ppo.backward(twin, mb, pg_weight, got_bc, clip=CLIP,
                              value_coef=value_coef, entropy_coef=entropy_coef)

    for key in ("policy", "value", "entropy", "approx_kl"):
        torch.testing.assert_close(got[key].float(), terms[key].detach(), rtol=1e-5,
                                   atol=1e-6, msg=lambda m, key=key: f"{key}: {m}")
    assert_same_grads(ac, twin)
    if want_bc is not None and got_bc is not None:
        assert got_bc.metrics()["bc_loss"] == pytest.approx(want_bc.metrics()["bc_loss"],
                                                            rel=1e-5)
        # Both drew their expert minibatch from the same point of their random stream.
        assert torch.equal(got_bc.generator.get_state(), want_bc.generator.get_state())


def test_the_batch_really_reaches_both_sides_of_the_clip_ranges() -> None:
    # Else the test above would not see the clipped branches' gradients.
    torch.manual_seed(0)
    ac = ActorCritic(100, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(10, 10))
    mb = rollout_batch(ac, 512, seed=1)
    with torch.no_grad():
        logp, _, v = ac.evaluate(mb.obs, mb.actions)
    ratio = (logp - mb.logp).exp()
    assert ((ratio < 1 - CLIP) | (ratio > 1 + CLIP)).float().mean() > 0.2
    assert ((v - mb.values).abs() > CLIP).float().mean() > 0.2


def test_ppo_writes_the_gradient_out_for_lookup_nets_only() -> None:
    config, g = LearnerConfig(epochs=1, minibatches=1), torch.Generator().manual_seed(0)
    lookup = ActorCritic(64, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(8, 8))
    assert make_ppo(lookup, config, g).written_out is not None
    mlp = ActorCritic(4, 2, discrete=True)
    assert make_ppo(mlp, config, g).written_out is None
    assert isinstance(bc_term(0), LikelihoodTerm)


def test_an_extra_term_of_another_form_goes_through_autograd() -> None:
    torch.manual_seed(0)
    ac = ActorCritic(100, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(10, 10))
    learner = make_ppo(ac, LearnerConfig(epochs=1, minibatches=2), torch.Generator())
    calls = []

    def extra(policy: ActorCritic) -> torch.Tensor:
        calls.append(1)
        return policy.actor[0].weight.square().sum()

    learner.update(rollout_batch(ac, 256, seed=3), fraction_done=0.0, extra=extra)
    assert len(calls) == 2
