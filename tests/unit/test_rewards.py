"""Reward models on tiny hand-made batches: RED, SAIL, the frozen discriminator."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from bcgail.nets.mlp import flat_params
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator
from bcgail.rewards.red import RED, SAIL, REDConfig


def pairs(n: int, seed: int) -> Pairs:
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 2)).astype(np.float32)
    return Pairs(obs, rng.normal(size=(n, 1)).astype(np.float32), raw_obs=obs * 3 + 1)


def test_red_reward_is_one_where_predictor_equals_target_and_falls_with_error() -> None:
    red = RED(2, 1, False, REDConfig(sigma=10.0, epochs=1), torch.Generator().manual_seed(0))
    expert = pairs(64, 0)
    red.fit(expert)
    red.predictor.load_state_dict(red.target.state_dict())  # a perfect predictor
    batch = pairs(16, 1)
    np.testing.assert_allclose(red.reward(batch, np.zeros(16)), 1.0, rtol=1e-6)
    with torch.no_grad():
        red.predictor[-1].bias += 0.1  # every output off by exactly 0.1
    np.testing.assert_allclose(red.reward(batch, np.zeros(16)), math.exp(-10 * 0.01), rtol=1e-5)
    with torch.no_grad():
        red.predictor[-1].bias += 0.2  # off by 0.3: smaller reward
    assert (red.reward(batch, np.zeros(16)) < math.exp(-10 * 0.01)).all()


def test_red_scores_with_the_transform_it_was_trained_with() -> None:
    red = RED(2, 1, False, REDConfig(epochs=1), torch.Generator().manual_seed(0))
    expert = pairs(64, 0)
    red.update(expert, expert, 0)
    x = red.inputs(expert)[:, :2]
    # The raw expert states standardised by their own statistics: mean 0, std 1.
    np.testing.assert_allclose(x.mean(0).numpy(), 0.0, atol=1e-5)
    np.testing.assert_allclose(x.std(0, unbiased=False).numpy(), 1.0, rtol=1e-4)
    before = red.mean.clone()
    red.update(pairs(64, 5), expert, 1)  # later iterations never refit
    assert torch.equal(red.mean, before)


def test_red_training_lowers_the_expert_error() -> None:
    g = torch.Generator().manual_seed(0)
    red = RED(2, 1, False, REDConfig(epochs=30, sigma=1.0), g)
    expert = pairs(256, 0)
    red.mean, red.std = torch.zeros(2), torch.ones(2)
    before = red.reward(expert, np.zeros(256)).mean()
    red.fit(expert)
    assert red.reward(expert, np.zeros(256)).mean() > before


def test_sail_reward_is_discriminator_probability_times_red() -> None:
    g = torch.Generator().manual_seed(0)
    disc = GAILDiscriminator(2, 1, False, DiscriminatorConfig(), g)
    red = RED(2, 1, False, REDConfig(epochs=1), g)
    sail = SAIL(disc, red)
    expert, batch = pairs(64, 0), pairs(16, 1)
    sail.update(batch, expert, 0)
    d = torch.sigmoid(disc.logits(batch)).numpy()
    np.testing.assert_allclose(sail.reward(batch, np.zeros(16)),
                               d * red.reward(batch, np.zeros(16)), rtol=1e-6)


def test_frozen_discriminator_never_changes() -> None:
    disc = GAILDiscriminator(2, 1, False, DiscriminatorConfig(warmup_epochs=3), torch.Generator(),
                             trainable=False)
    before = flat_params(disc.net).clone()
    metrics = disc.update(pairs(256, 0), pairs(256, 1), iteration=0)
    assert torch.equal(flat_params(disc.net), before)
    assert set(metrics) == {"disc_acc_expert", "disc_acc_policy", "critic_gap"}
    trained = GAILDiscriminator(2, 1, False, DiscriminatorConfig(warmup_epochs=3),
                                torch.Generator())
    before = flat_params(trained.net).clone()
    trained.update(pairs(256, 0), pairs(256, 1), iteration=0)
    assert not torch.equal(flat_params(trained.net), before)


def test_gail_reward_is_softplus_of_the_logit() -> None:
    disc = GAILDiscriminator(2, 1, False, DiscriminatorConfig(), torch.Generator())
    batch = pairs(8, 0)
    d = disc.logits(batch).numpy()
    np.testing.assert_allclose(disc.reward(batch, np.zeros(8)), np.log1p(np.exp(d)), rtol=1e-5)
    assert disc.epochs_at(0) == 100 and disc.epochs_at(9) == 100 and disc.epochs_at(10) == 5


@pytest.mark.parametrize("discrete", [False, True])
def test_discrete_actions_are_one_hot(discrete: bool) -> None:
    disc = GAILDiscriminator(2, 3, discrete, DiscriminatorConfig(), torch.Generator())
    obs = np.array([[0.5, -1.0], [2.0, 0.0], [0.0, 3.0]], np.float32)
    acts = np.array([0, 2, 1]) if discrete else np.array([[0.1, 0.2, 0.3]] * 3, np.float32)
    x = disc._inputs(Pairs(obs, acts))
    # What the net reads: the state, then the action (one column per action if discrete).
    np.testing.assert_array_equal(x[:, :2].numpy(), obs)
    expected = np.eye(3, dtype=np.float32)[[0, 2, 1]] if discrete else acts
    np.testing.assert_array_equal(x[:, 2:].numpy(), expected)
    assert disc.net[0].in_features == 5
    assert disc.logits(Pairs(obs, acts)).shape == (3,)


def test_discriminator_tells_expert_from_policy_pairs() -> None:
    # Expert states around +1, the policy's around -1: after training both accuracies
    # are far above chance (a constant discriminator scores 1 on one side, 0 on the other).
    rng = np.random.default_rng(0)
    expert = Pairs((rng.normal(size=(256, 2)) + 1).astype(np.float32),
                   np.zeros((256, 1), np.float32))
    policy = Pairs((rng.normal(size=(256, 2)) - 1).astype(np.float32),
                   np.zeros((256, 1), np.float32))
    torch.manual_seed(0)  # the net's initial weights come from torch's global generator
    disc = GAILDiscriminator(2, 1, False, DiscriminatorConfig(warmup_epochs=20),
                             torch.Generator().manual_seed(0))
    metrics = disc.update(policy, expert, iteration=0)
    assert metrics["disc_acc_expert"] > 0.8 and metrics["disc_acc_policy"] > 0.8, metrics
    # The gap is the mean logit on the expert's pairs minus that on the policy's, after
    # the iteration's training: positive once the two are told apart.
    gap = float(disc.logits(expert).mean() - disc.logits(policy).mean())
    assert metrics["critic_gap"] == pytest.approx(gap, rel=1e-5) and gap > 1.0
