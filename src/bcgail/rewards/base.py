"""The reward-model seam of the loop, and the environment's own reward."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class Pairs:
    """Flat (state, action) pairs.

    ``obs`` are normalised with the agent's current filter (what GAIL's discriminator
    sees); ``raw_obs`` are the states as the environment gave them, for reward models that
    keep a fixed transform of their own (RED). ``next_obs`` (normalised like ``obs``) and
    ``terminated`` are the state each pair led to and whether the episode ended there by
    termination; the loop fills them only for reward models that set ``needs_next_obs``.
    """

    obs: np.ndarray
    actions: np.ndarray
    raw_obs: np.ndarray | None = None
    next_obs: np.ndarray | None = None
    terminated: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.obs.shape[0])


class RewardModel(Protocol):
    """Turns a rollout's (s, a) pairs into rewards, learning from expert pairs if it needs to.

    ``update`` is called once per iteration, before ``reward``; ``iteration`` lets a model
    follow its own schedule (GAIL's warm-up epochs). Rewards are raw; the loop applies
    return-std normalisation afterwards.
    """

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Learn from this iteration's policy pairs; return metrics."""
        ...

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """One reward per pair (``env_rewards`` flat, aligned with ``policy``)."""
        ...

    def state_dict(self) -> dict:
        """Learned state, for checkpoints."""
        ...

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output."""
        ...


class EnvReward:
    """The environment's reward, unchanged (PPO experts, the REINFORCE baseline)."""

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Nothing to learn."""
        return {}

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """Return the environment's rewards."""
        return env_rewards.astype(np.float32)

    def state_dict(self) -> dict:
        """No state."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """No state."""
