"""The rollout snapshot (NumPy for MLPs, torch for convolutions) computes exactly what the
torch policy does, for every layout of the nets: separate or shared trunk, Box or Discrete
actions, flat observations or grids of ids (one-hot MLP or convolution)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from bcgail.envs.keydoor.env import KeyDoorVectorEnv
from bcgail.nets.agent import Agent
from bcgail.nets.mlp import mlp, numpy_forward, numpy_layers
from bcgail.nets.policy import NumpyPolicy, TorchPolicy
from tests.conftest import assert_snapshot_matches

BOX_OBS = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
SPACES = {
    "box": (BOX_OBS, gym.spaces.Box(-1.0, 1.0, (2,), np.float32)),
    "discrete": (BOX_OBS, gym.spaces.Discrete(3)),
    "grid": (KeyDoorVectorEnv(1, 6).single_observation_space,
             KeyDoorVectorEnv(1, 6).single_action_space),
}


def scrambled(agent: Agent, seed: int) -> Agent:
    """``agent`` with every parameter redrawn at unit scale: the initial output layers
    (gain 0.01) make every policy nearly uniform, which would hide a wrong layer."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in agent.policy.parameters():
            p.copy_(0.5 * torch.randn(p.shape, generator=g))
    return agent


def observations(space: gym.Space, rows: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if isinstance(space, gym.spaces.Box) and np.issubdtype(space.dtype, np.integer):
        ids = rng.integers(0, int(space.high.max()) + 1, size=(rows, *space.shape))
        return ids.reshape(rows, -1).astype(np.float32)
    return rng.normal(size=(rows, *space.shape)).astype(np.float32)


@pytest.mark.parametrize("shared", [False, True], ids=["separate", "shared"])
@pytest.mark.parametrize("spaces, encoder", [("box", "mlp"), ("discrete", "mlp"),
                                             ("grid", "mlp"), ("grid", "conv")])
def test_snapshot_matches_the_torch_policy(spaces: str, encoder: str, shared: bool) -> None:
    obs_space, act_space = SPACES[spaces]
    agent = scrambled(Agent.for_spaces(obs_space, act_space, shared=shared, encoder=encoder),
                      seed=0)
    obs = observations(obs_space, 512, seed=1)
    snap, actions, _ = assert_snapshot_matches(agent, obs)
    assert isinstance(snap, TorchPolicy if encoder == "conv" else NumpyPolicy)
    if isinstance(act_space, gym.spaces.Discrete):
        # Sampling covered every action, so every logit was compared.
        assert set(actions.tolist()) == set(range(act_space.n))


@pytest.mark.parametrize("activation", [nn.Tanh, nn.ReLU])
def test_numpy_forward_uses_the_activation_the_mlp_was_built_with(
        activation: type[nn.Module]) -> None:
    torch.manual_seed(0)  # mlp() draws its initial weights from torch's global generator
    net = mlp([4, 8, 8, 3], activation)
    x = np.random.default_rng(0).normal(size=(10, 4)).astype(np.float32)
    with torch.no_grad():
        expected = net(torch.from_numpy(x)).numpy()
    layers = numpy_layers(net)
    assert len(layers) == 3
    np.testing.assert_allclose(numpy_forward(layers, x), expected, rtol=1e-5, atol=1e-6)


def test_numpy_layers_refuses_a_module_it_cannot_evaluate() -> None:
    with pytest.raises(ValueError, match="LayerNorm"):
        numpy_layers(nn.Sequential(nn.Linear(3, 3), nn.LayerNorm(3)))


@pytest.mark.parametrize("encoder", ["ego-mlp", "conv"])
def test_a_reused_snapshot_reads_the_new_weights_as_a_fresh_copy_does(encoder: str) -> None:
    obs_space, act_space = SPACES["grid"]
    agent = scrambled(Agent.for_spaces(obs_space, act_space, encoder=encoder), seed=0)
    old = agent.policy.snapshot()
    scrambled(agent, seed=3)  # the learner has moved the weights
    reused, fresh = agent.policy.snapshot(reuse=old), agent.policy.snapshot()
    # Refreshed in place where the snapshot is a plain copy of the nets; a paired
    # convolution holds the encoders' weights joined, so it is copied anew.
    assert (reused is old) == (encoder == "ego-mlp")
    obs = observations(obs_space, 256, seed=1)
    for snap in (reused, fresh):
        assert isinstance(snap, TorchPolicy)
    a = reused.act_value(obs, np.random.default_rng(0))
    b = fresh.act_value(obs, np.random.default_rng(0))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # The snapshot is a copy: training on does not move it.
    scrambled(agent, seed=4)
    np.testing.assert_array_equal(reused.act_value(obs, np.random.default_rng(0))[2], a[2])
