"""A state discriminator as a shaping potential (critic potential), and the next states
the rollout keeps for it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bcgail.envs.keydoor.env import KeyDoorVectorEnv
from bcgail.learners.rollout import RolloutCollector
from bcgail.nets.agent import Agent
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig
from bcgail.rewards.potential import PotentialShaping
from tests.unit.test_wasserstein import grid_pairs


def trained_potential(gamma: float) -> PotentialShaping:
    torch.manual_seed(0)
    model = PotentialShaping(16, 6, True, DiscriminatorConfig(hidden=16, epochs=30,
                                                              warmup_iterations=0),
                             torch.Generator().manual_seed(0), gamma=gamma, coef=0.5,
                             obs_categories=9)
    expert, policy = grid_pairs(512, 0, action=1), grid_pairs(512, 1, action=1)
    expert.obs[:, 0] = 5  # the expert's states all show a goal in the first cell
    policy.obs[:, 0] = 0
    model.update(policy, expert, iteration=5)
    return model


def test_shaping_pays_for_moving_towards_expert_states_not_for_staying() -> None:
    model = trained_potential(gamma=1.0)
    policy, expert = grid_pairs(64, 1, action=1), grid_pairs(64, 1, action=1)
    policy.obs[:, 0], expert.obs[:, 0] = 0, 5
    phi_p = model.potential(policy.obs, policy.actions)
    phi_e = model.potential(expert.obs, expert.actions)
    assert np.all(phi_p <= 0) and np.all(phi_e <= 0) and phi_e.mean() > phi_p.mean() + 0.2
    no_end = np.zeros(64, bool)
    forward = Pairs(policy.obs, policy.actions, next_obs=expert.obs, terminated=no_end)
    back = Pairs(expert.obs, policy.actions, next_obs=policy.obs, terminated=no_end)
    stay = Pairs(policy.obs, policy.actions, next_obs=policy.obs, terminated=no_end)
    env = np.zeros(64)
    np.testing.assert_allclose(model.reward(forward, env), 0.5 * (phi_e - phi_p), rtol=1e-5)
    # A round trip earns nothing, and neither does staying put (gamma 1).
    np.testing.assert_allclose(model.reward(forward, env) + model.reward(back, env), 0.0,
                               atol=1e-6)
    np.testing.assert_allclose(model.reward(stay, env), 0.0, atol=1e-7)
    # A terminal next state has potential 0, the most any state has: ending pays.
    ended = Pairs(expert.obs, policy.actions, next_obs=policy.obs,
                  terminated=np.ones(64, bool))
    np.testing.assert_allclose(model.reward(ended, env + 1.0), 1.0 - 0.5 * phi_e, rtol=1e-5)
    assert np.all(model.reward(ended, env) >= 0)


def test_shaping_discounts_the_next_potential_and_needs_next_states() -> None:
    model = trained_potential(gamma=0.9)
    pairs = grid_pairs(32, 3, action=2)
    phi = model.potential(pairs.obs, pairs.actions)
    stay = Pairs(pairs.obs, pairs.actions, next_obs=pairs.obs,
                 terminated=np.zeros(32, bool))
    np.testing.assert_allclose(model.reward(stay, np.zeros(32)), 0.5 * (0.9 - 1.0) * phi,
                               rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="needs the pairs' next states"):
        model.reward(pairs, np.zeros(32))


def test_the_collector_keeps_each_steps_next_observation_not_the_reset_one() -> None:
    envs = KeyDoorVectorEnv(4, 6, max_steps=5)  # episodes end inside the rollout
    agent = Agent.for_spaces(envs.single_observation_space, envs.single_action_space)
    collector = RolloutCollector(envs, agent.normalizer, 12, np.random.default_rng(0),
                                 seed=0, keep_next_obs=True)
    r = collector.collect(agent.policy.snapshot())
    assert r.next_raw_obs is not None and r.next_raw_obs.shape == r.raw_obs.shape
    ended = r.terminated | r.truncated
    assert ended.sum() >= 8
    # Within an episode s' is the next row's s; where one ends it is not (a reset).
    inside = ~ended[:-1]
    np.testing.assert_array_equal(r.next_raw_obs[:-1][inside], r.raw_obs[1:][inside])
    t, i = np.argwhere(ended[:-1])[0]
    assert not np.array_equal(r.next_raw_obs[t, i], r.raw_obs[t + 1, i])
    plain = RolloutCollector(envs, agent.normalizer, 12, np.random.default_rng(0), seed=0)
    assert plain.collect(agent.policy.snapshot()).next_raw_obs is None
