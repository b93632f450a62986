"""The convolutional encoder of the grid world: its policy, critic and what it buys."""

from __future__ import annotations

import numpy as np
import torch

from bcgail.envs.keydoor import AGENT, GOAL, KEY, WALL, KeyDoorVectorEnv
from bcgail.nets.agent import Agent
from bcgail.nets.grid import GridConv
from bcgail.nets.mlp import one_hot_numpy
from bcgail.nets.policy import TorchPolicy
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig
from bcgail.rewards.wasserstein import WassersteinCritic
from tests.conftest import assert_snapshot_matches


def conv_agent(size: int) -> Agent:
    env = KeyDoorVectorEnv(1, size)
    return Agent.for_spaces(env.single_observation_space, env.single_action_space,
                            encoder="conv")


def test_conv_snapshot_matches_the_policy_and_survives_save_load(tmp_path) -> None:
    agent = conv_agent(7)
    obs = np.random.default_rng(0).integers(0, 9, size=(11, 49)).astype(np.float32)
    snap, _, logp = assert_snapshot_matches(agent, obs)
    assert isinstance(snap, TorchPolicy)
    # The snapshot is frozen: training the policy afterwards does not move it.
    with torch.no_grad():
        for p in agent.policy.parameters():
            p.add_(1.0)
    _, logp_again = snap.act(obs, np.random.default_rng(1))
    np.testing.assert_array_equal(logp, logp_again)
    path = tmp_path / "policy.pt"
    agent.save(path)
    restored = Agent.load(path)
    assert restored.policy.encoder == "conv" and restored.policy.grid == (7, 7)
    with torch.no_grad():
        a = agent.policy.distribution(torch.from_numpy(obs)).logits
        b = restored.policy.distribution(torch.from_numpy(obs)).logits
    torch.testing.assert_close(a, b)


def test_ids_and_one_hot_inputs_give_the_same_features() -> None:
    # The policy reads ids, the critic the one-hot rows the gradient penalty mixes.
    conv = GridConv((5, 6), 9)
    ids = np.random.default_rng(2).integers(0, 9, size=(4, 30))
    from_ids = conv(torch.from_numpy(ids.astype(np.float32)))
    from_one_hot = conv.from_one_hot(torch.from_numpy(one_hot_numpy(ids, 9)))
    torch.testing.assert_close(from_ids, from_one_hot)
    assert from_ids.shape == (4, conv.out_dim)


def test_conv_critic_separates_expert_from_policy() -> None:
    torch.manual_seed(0)  # the nets' initial weights come from torch's global generator
    rng = np.random.default_rng(3)
    obs = rng.integers(0, 9, size=(512, 36)).astype(np.float32)
    expert = Pairs(obs, np.ones(512, dtype=np.int64), obs)
    policy = Pairs(obs, np.full(512, 4, dtype=np.int64), obs)
    critic = WassersteinCritic(36, 6, True, DiscriminatorConfig(hidden=16, epochs=40,
                                                                warmup_iterations=0),
                               torch.Generator().manual_seed(0), obs_categories=9,
                               grid=(6, 6))
    metrics = critic.update(policy, expert, iteration=3)
    assert np.isfinite(metrics["disc_loss"]) and metrics["critic_gap"] > 0.5
    env = np.zeros(512)
    assert critic.reward(expert, env).mean() > 0 > critic.reward(policy, env).mean()


def test_conv_features_move_with_the_objects() -> None:
    # Why the conv encoder generalises across layouts: the same objects one cell to the
    # right give the same features one cell to the right (away from the border).
    conv = GridConv((10, 10), 9)
    a = np.zeros((10, 10), dtype=np.float32)
    a[3, 3], a[4, 5], a[5, 4], a[3, 5] = AGENT, KEY, GOAL, WALL
    b = np.roll(a, 1, axis=1)  # column 9 is empty in a, so nothing wraps around
    with torch.no_grad():
        fa, fb = (conv(torch.from_numpy(g.reshape(1, -1))).reshape(1, -1, 10, 10)
                  for g in (a, b))
    # Two 3x3 layers see 2 cells each way: compare where that stays inside both grids.
    torch.testing.assert_close(fa[..., 2:8, 2:7], fb[..., 2:8, 3:8])
    assert not torch.allclose(fa[..., 2:8, 2:7], fa[..., 2:8, 3:8])
