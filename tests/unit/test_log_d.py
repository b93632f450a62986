"""GAIL's discriminator with the reward log D added to the environment's (critic logd)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from bcgail.algos.registry import resolve
from bcgail.config import TrainConfig
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig
from bcgail.rewards.log_d import LogDReward
from bcgail.pipeline.training import make_reward_model
from tests.unit.test_wasserstein import grid_pairs


def test_reward_is_env_plus_coef_log_d_and_never_above_the_env_reward() -> None:
    torch.manual_seed(0)
    model = LogDReward(16, 6, True, DiscriminatorConfig(hidden=16, epochs=30,
                                                        warmup_iterations=0),
                       torch.Generator().manual_seed(0), coef=0.5, obs_categories=9)
    expert, policy = grid_pairs(512, 0, action=1), grid_pairs(512, 1, action=4)
    metrics = model.update(policy, expert, iteration=5)
    # separable by the action
    assert metrics["disc_acc_expert"] > 0.9 and metrics["disc_acc_policy"] > 0.9
    env = np.zeros(512)
    r_e, r_p = model.reward(expert, env), model.reward(policy, env)
    assert r_e.max() <= 0.0 and r_p.max() <= 0.0  # a charge, never a bonus
    assert r_e.mean() > r_p.mean() + 0.1  # the expert's pairs are charged least
    d = model.logits(policy).numpy().astype(np.float64)
    np.testing.assert_allclose(r_p, 0.5 * np.log(1 / (1 + np.exp(-d))), rtol=1e-5, atol=1e-6)
    # The environment's reward is added, unscaled.
    np.testing.assert_allclose(model.reward(policy, env + 1.0), r_p + 1.0, rtol=1e-6)


def test_the_logd_critic_is_built_from_the_run_settings() -> None:
    config, method = resolve(TrainConfig.for_env("KeyDoorRef-8x8-v0", algo="gail",
                                                 critic="logd", imitation_coef=0.3,
                                                 disc_action_input="none",
                                                 disc_encoder="ego"))
    env = gym.make("KeyDoorRef-8x8-v0")
    model = make_reward_model(config, method, env.observation_space, env.action_space,
                              torch.Generator().manual_seed(0))
    assert isinstance(model, LogDReward) and model.coef == 0.3
    obs = np.stack([env.reset(seed=i)[0] for i in range(4)]).reshape(4, -1)
    pairs = Pairs(obs.astype(np.float32), np.arange(4), obs.astype(np.float32))
    reward = model.reward(pairs, np.ones(4))
    assert reward.shape == (4,) and np.all(reward < 1.0)
