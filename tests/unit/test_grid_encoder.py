"""The convolutional encoder of the grid world: its policy, critic and what it buys."""

from __future__ import annotations

import numpy as np
import torch

from bcgail.envs.keydoor.env import AGENT, AGENT_WITH_KEY, GOAL, KEY, WALL, KeyDoorVectorEnv
from bcgail.nets.agent import Agent
from bcgail.nets.grid import GridConv, recentre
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


def test_the_egocentric_view_centres_the_agent_and_marks_the_outside() -> None:
    grid = np.zeros((3, 4), dtype=np.float32)
    grid[0, 0], grid[2, 3], grid[1, 2] = AGENT_WITH_KEY, GOAL, WALL
    view = recentre(torch.from_numpy(grid.reshape(1, -1)), (3, 4), 9).reshape(5, 7)
    assert view[2, 3] == AGENT_WITH_KEY  # the centre of the (2H - 1, 2W - 1) view
    assert view[4, 6] == GOAL and view[3, 5] == WALL  # the same offsets from the agent
    assert (view[:2] == 9).all() and (view[:, :3] == 9).all()  # beyond the grid
    # Every cell of the grid is in the view once, wherever the agent stands.
    for cell in range(12):
        g = np.zeros(12, dtype=np.float32)
        g[cell] = AGENT
        v = recentre(torch.from_numpy(g[None]), (3, 4), 9)
        assert int((v != 9).sum()) == 12 and int((v == AGENT).sum()) == 1


def test_egocentric_features_do_not_move_with_the_agent() -> None:
    # Why the egocentric encoder generalises further: the agent and what lies around it,
    # moved together anywhere on the grid, give the same features (away from the border,
    # which shows in the view as "outside").
    torch.manual_seed(0)
    env = KeyDoorVectorEnv(1, 10)
    agent = Agent.for_spaces(env.single_observation_space, env.single_action_space,
                             encoder="ego")
    a = np.zeros((10, 10), dtype=np.float32)
    a[4, 4], a[4, 6], a[6, 5] = AGENT, KEY, GOAL
    b = np.roll(np.roll(a, 1, axis=1), 1, axis=0)
    with torch.no_grad():
        fa, fb = (agent.policy.encode(torch.from_numpy(g.reshape(1, -1))).reshape(8, 19, 19)
                  for g in (a, b))
    # The view is shifted by the move, so the grid's border moves in it: compare the
    # part whose receptive fields lie inside the grid in both.
    torch.testing.assert_close(fa[:, 7:12, 7:12], fb[:, 7:12, 7:12])
    assert fa[:, 7:12, 7:12].abs().sum() > 1.0  # features, not a block of zeros
    logits = agent.policy.distribution(torch.from_numpy(np.stack([a, b]).reshape(2, -1))).logits
    assert not torch.equal(logits[0], logits[1])  # the border is in the view: not identical


def test_ego_snapshot_matches_and_ego_critic_separates_expert_from_policy(tmp_path) -> None:
    env = KeyDoorVectorEnv(64, 6)
    obs, _ = env.reset(seed=0)
    agent = Agent.for_spaces(env.single_observation_space, env.single_action_space,
                             encoder="ego")
    flat = obs.reshape(64, -1).astype(np.float32)
    snap, _, _ = assert_snapshot_matches(agent, flat)
    assert isinstance(snap, TorchPolicy) and snap.paired is not None
    agent.save(tmp_path / "policy.pt")
    assert Agent.load(tmp_path / "policy.pt").policy.encoder == "ego"
    torch.manual_seed(0)
    expert = Pairs(flat, np.ones(64, dtype=np.int64), flat)
    policy = Pairs(flat, np.full(64, 4, dtype=np.int64), flat)
    critic = WassersteinCritic(36, 6, True, DiscriminatorConfig(hidden=16, batch_size=16,
                                                                epochs=40, warmup_iterations=0),
                               torch.Generator().manual_seed(0), obs_categories=9,
                               grid=(6, 6), egocentric=True)
    assert critic.net.state_dim == 11 * 11 * 10  # the view's cells, one more id
    assert critic.update(policy, expert, iteration=3)["critic_gap"] > 0.5
