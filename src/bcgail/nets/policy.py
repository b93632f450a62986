"""The actor-critic: a Gaussian (Box) or categorical (Discrete) policy and a value net.

Default is two separate 64-64 tanh MLPs, as in the authors' code; ``shared=True`` gives
the shared trunk with two heads that the paper's text describes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Normal

from bcgail.nets.mlp import OneHot, mlp, numpy_forward, numpy_layers, one_hot_numpy

LOG_2PI = math.log(2 * math.pi)


def obs_categories(observation_space: gym.Space) -> int | None:
    """Number of object ids when observations are a grid of small non-negative integers
    (the nets one-hot them instead of normalising), else None."""
    if (isinstance(observation_space, gym.spaces.Box)
            and np.issubdtype(observation_space.dtype, np.integer)
            and np.all(observation_space.low == 0)):
        return int(np.max(observation_space.high)) + 1
    return None


def space_dims(observation_space: gym.Space, action_space: gym.Space) -> tuple[int, int, bool]:
    """Flat observation size, action size (or number of actions) and whether it is discrete."""
    obs_dim = int(np.prod(observation_space.shape))
    if isinstance(action_space, gym.spaces.Discrete):
        return obs_dim, int(action_space.n), True
    if isinstance(action_space, gym.spaces.Box) and len(action_space.shape) == 1:
        return obs_dim, int(action_space.shape[0]), False
    raise ValueError(f"unsupported action space {action_space}; use Box (1-D) or Discrete")


class ActorCritic(nn.Module):
    """Policy and value function over flat, already-normalised observations.

    Args:
        obs_dim: flat observation size.
        act_dim: action size (Box) or number of actions (Discrete).
        discrete: categorical head instead of a Gaussian one.
        hidden: hidden layer sizes.
        shared: one trunk for both heads instead of two separate nets.
        categories: observations are ``obs_dim`` integer ids in ``[0, categories)``,
            one-hot encoded before the first layer.
    """

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool = False,
                 hidden: tuple[int, ...] = (64, 64), shared: bool = False,
                 categories: int | None = None) -> None:
        super().__init__()
        self.obs_dim, self.act_dim, self.discrete, self.shared = obs_dim, act_dim, discrete, shared
        self.categories = categories
        self.encode: nn.Module = OneHot(categories) if categories else nn.Identity()
        sizes = [obs_dim * (categories or 1), *hidden]
        if shared:
            trunk = nn.Sequential(*mlp(sizes), nn.Tanh())
            self.actor = nn.Sequential(trunk, mlp([hidden[-1], act_dim], out_gain=0.01))
            self.critic = nn.Sequential(trunk, mlp([hidden[-1], 1], out_gain=1.0))
        else:
            self.actor = mlp([*sizes, act_dim], out_gain=0.01)
            self.critic = mlp([*sizes, 1], out_gain=1.0)
        if not discrete:
            self.log_std = nn.Parameter(torch.zeros(act_dim))

    def distribution(self, obs: torch.Tensor) -> Normal | Categorical:
        """The action distribution at ``obs``."""
        out = self.actor(self.encode(obs))
        # No argument validation: it costs time on every minibatch, and non-finite values
        # are caught once per iteration by the loop, which stops the run cleanly.
        if self.discrete:
            return Categorical(logits=out, validate_args=False)
        return Normal(out, self.log_std.exp().expand_as(out), validate_args=False)

    def log_prob_entropy(self, obs: torch.Tensor, actions: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor]:
        """Log-probability of ``actions`` and the entropy, one value per row."""
        dist = self.distribution(obs)
        if self.discrete:
            return dist.log_prob(actions.long().reshape(-1)), dist.entropy()
        return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State value, one per row."""
        return self.critic(self.encode(obs)).squeeze(-1)

    def snapshot(self) -> NumpyPolicy:
        """A NumPy copy of the current weights for fast rollouts."""
        log_std = None if self.discrete else self.log_std.detach().numpy().astype(np.float32)
        return NumpyPolicy(numpy_layers(self.actor), numpy_layers(self.critic),
                           log_std, self.discrete, self.categories)


@dataclass
class NumpyPolicy:
    """Frozen NumPy copy of an :class:`ActorCritic`, evaluated once per env step."""

    actor_layers: list
    critic_layers: list
    log_std: np.ndarray | None
    discrete: bool
    categories: int | None = None

    def _encode(self, obs: np.ndarray) -> np.ndarray:
        return one_hot_numpy(obs, self.categories) if self.categories else obs

    def act(self, obs: np.ndarray, rng: np.random.Generator, deterministic: bool = False
            ) -> tuple[np.ndarray, np.ndarray]:
        """Sample actions for a batch of normalised observations; return (action, logp)."""
        out = numpy_forward(self.actor_layers, self._encode(obs))
        if self.discrete:
            logits = out - out.max(axis=-1, keepdims=True)
            logp_all = logits - np.log(np.exp(logits).sum(axis=-1, keepdims=True))
            if deterministic:
                action = logp_all.argmax(axis=-1)
            else:
                # Gumbel-max: one vectorised draw instead of a per-row choice.
                action = (logp_all + rng.gumbel(size=logp_all.shape)).argmax(axis=-1)
            logp = np.take_along_axis(logp_all, action[:, None], axis=-1)[:, 0]
            return action, logp.astype(np.float32)
        assert self.log_std is not None
        if deterministic:
            return out, np.zeros(out.shape[0], dtype=np.float32)
        noise = rng.standard_normal(out.shape, dtype=np.float32)
        action = out + np.exp(self.log_std) * noise
        logp = -0.5 * (noise**2).sum(-1) - self.log_std.sum() - 0.5 * out.shape[-1] * LOG_2PI
        return action, logp.astype(np.float32)

    def value(self, obs: np.ndarray) -> np.ndarray:
        """State values for a batch of normalised observations."""
        return numpy_forward(self.critic_layers, self._encode(obs))[..., 0]
