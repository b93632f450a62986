"""The Wasserstein critic and the one-hot nets of the grid world."""

from __future__ import annotations

import numpy as np
import torch

from bcgail.envs.keydoor.env import KeyDoorVectorEnv
from bcgail.nets.agent import Agent
from bcgail.nets.policy import ActorCritic, obs_categories
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig
from bcgail.rewards.wasserstein import WassersteinCritic
from tests.conftest import assert_snapshot_matches


def grid_pairs(n: int, seed: int, action: int) -> Pairs:
    rng = np.random.default_rng(seed)
    obs = rng.integers(0, 9, size=(n, 16)).astype(np.float32)
    return Pairs(obs, np.full(n, action, dtype=np.int64), obs)


def test_critic_loss_sign_and_centred_reward() -> None:
    torch.manual_seed(0)  # the net's initial weights come from torch's global generator
    critic = WassersteinCritic(16, 6, True, DiscriminatorConfig(hidden=16, epochs=30,
                                                                warmup_iterations=0),
                               torch.Generator().manual_seed(0), coef=0.5, obs_categories=9)
    # The loss falls as the critic rises on expert pairs.
    assert critic.loss(torch.tensor([2.0]), torch.tensor([-1.0])).item() == -3.0
    expert, policy = grid_pairs(512, 0, action=1), grid_pairs(512, 1, action=4)
    metrics = critic.update(policy, expert, iteration=5)
    assert metrics["critic_gap"] > 0.5  # separable by the action: the critic tells them apart
    env = np.zeros(512)
    r_e, r_p = critic.reward(expert, env), critic.reward(policy, env)
    assert r_e.mean() > 0 > r_p.mean()  # signed, centred between the two means
    np.testing.assert_allclose(r_e.mean() - r_p.mean(), 0.5 * metrics["critic_gap"], rtol=1e-4)
    # The environment's reward is added, unscaled.
    np.testing.assert_allclose(critic.reward(policy, env + 1.0), r_p + 1.0, rtol=1e-6)


def test_one_hot_policy_numpy_snapshot_matches_torch() -> None:
    space = KeyDoorVectorEnv(1, 6).single_observation_space
    assert obs_categories(space) == 9
    agent = Agent.for_spaces(space, KeyDoorVectorEnv(1, 6).single_action_space)
    assert not agent.normalizer.enabled  # ids are one-hot encoded, never normalised
    obs = np.random.default_rng(0).integers(0, 9, size=(7, 36)).astype(np.float32)
    assert_snapshot_matches(agent, obs)
    # And the agent survives a save / load round trip with its encoder.
    restored = Agent.from_state_dict(agent.state_dict())
    assert restored.policy.categories == 9 and not restored.normalizer.enabled


def test_one_hot_input_is_what_the_first_layer_sees() -> None:
    policy = ActorCritic(4, 3, discrete=True, categories=5)
    assert policy.actor[0].in_features == 20
    x = torch.tensor([[0.0, 4.0, 2.0, 1.0]])
    encoded = policy.encode(x)
    assert encoded.shape == (1, 20) and encoded.sum() == 4
    assert encoded[0, 0] == 1 and encoded[0, 5 + 4] == 1 and encoded[0, 10 + 2] == 1


def test_summary_reports_without_moving_the_centre() -> None:
    torch.manual_seed(0)  # the net's initial weights come from torch's global generator
    critic = WassersteinCritic(16, 6, True, DiscriminatorConfig(hidden=16, epochs=5,
                                                                warmup_iterations=0),
                               torch.Generator().manual_seed(0), obs_categories=9)
    expert, policy = grid_pairs(256, 0, action=1), grid_pairs(256, 1, action=4)
    metrics = critic.update(policy, expert, iteration=5)
    before = critic.reward(policy, np.zeros(256))
    # A summary on other pairs (all expert rows twice) reports, and changes nothing.
    x_e = critic._inputs(expert)
    other = critic.summary(x_e, x_e)
    assert other["critic_gap"] == 0.0 and metrics["critic_gap"] != 0.0
    np.testing.assert_array_equal(critic.reward(policy, np.zeros(256)), before)


def test_a_state_only_critic_cannot_tell_pairs_apart_by_their_action() -> None:
    # Expert and policy pairs share their states and differ only in the action: a critic
    # that reads the action separates them, one of the state alone scores both sides the
    # same (for the MLP critic and the grid convolution alike).
    expert, policy = grid_pairs(512, 0, action=1), grid_pairs(512, 0, action=4)
    for grid in (None, (4, 4)):
        gaps = {}
        for state_only in (False, True):
            torch.manual_seed(0)
            critic = WassersteinCritic(16, 6, True, DiscriminatorConfig(hidden=16, epochs=30,
                                                                        warmup_iterations=0),
                                       torch.Generator().manual_seed(0), coef=0.5,
                                       obs_categories=9, grid=grid, state_only=state_only)
            gaps[state_only] = critic.update(policy, expert, iteration=5)["critic_gap"]
        assert gaps[False] > 0.5 and gaps[True] == 0.0, (grid, gaps)
        torch.testing.assert_close(critic.logits(expert), critic.logits(policy), rtol=0, atol=0)
