"""The observation filter of the loop freezes at ``freeze_obs_norm_at``: its statistics stop
moving, it is marked frozen, and the expert pairs through it are built once from then on
(so that GAIL's discriminator keeps its encoded copy instead of rebuilding it)."""

from __future__ import annotations

import numpy as np
import torch

from bcgail.envs import make_vec_env
from bcgail.learners.base import LearnerConfig
from bcgail.learners.loop import LoopSettings, OnPolicyLoop
from bcgail.learners.ppo import make_ppo
from bcgail.nets.agent import Agent
from bcgail.rewards.base import EnvReward, Pairs


class RecordingReward(EnvReward):
    """The environment's reward, keeping the expert pairs each update was handed."""

    def __init__(self) -> None:
        self.seen: list[Pairs | None] = []

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        self.seen.append(expert)
        return {}


def test_the_filter_is_marked_frozen_and_the_expert_pairs_are_built_once() -> None:
    envs = make_vec_env("Pendulum-v1", 2, seed=0)
    agent = Agent.for_spaces(envs.single_observation_space, envs.single_action_space)
    generator = torch.Generator().manual_seed(0)
    learner = make_ppo(agent.policy, LearnerConfig(epochs=1, minibatches=2), generator)
    expert = (np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32),
              np.zeros((50, 1), np.float32))
    reward = RecordingReward()
    settings = LoopSettings(iterations=5, n_steps=32, gamma=0.99, gae_lambda=0.95,
                            normalize_reward=False, freeze_obs_norm_at=2)
    loop = OnPolicyLoop(envs, agent, learner, reward, None, expert, settings,
                        np.random.default_rng(0), generator)
    means, frozen = [], []
    for _ in range(5):
        loop.step()
        means.append(agent.normalizer.rms.mean.copy())
        frozen.append(agent.normalizer.frozen)
    envs.close()
    # Iterations 0 and 1 update the filter; from iteration 2 on it neither moves ...
    assert not np.array_equal(means[0], means[1])
    assert all(np.array_equal(means[1], m) for m in means[2:])
    assert agent.normalizer.rms.count == 1e-4 + 2 * 2 * 32  # two rollouts of 2 x 32 states
    # ... so the loop hands the reward model one and the same expert pairs from then on ...
    assert reward.seen[2] is reward.seen[3] is reward.seen[4]
    assert loop._expert_pairs() is loop._expert_pairs() is reward.seen[4]
    assert reward.seen[0] is not reward.seen[1]  # while the filter moved, they were rebuilt
    # ... because the filter says so: it is frozen once its last update is done.
    assert frozen == [False, True, True, True, True]
