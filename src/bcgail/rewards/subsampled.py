"""A reward model that learns from every k-th expert pair (``disc_demo_subsample``).

The authors' GAIL loads its expert data as pytorch-a2c-ppo-acktr-gail does: 4 trajectories,
each cut to every 20th transition from a random offset (``subsample_frequency=20``). From
four 1,000-step trajectories that leaves 200 pairs, so with minibatches of 128 (the last,
partial one dropped) each discriminator epoch is a single minibatch. Ours reads all 4,000
pairs, 31 minibatches an epoch: the same epochs train it about 30 times as often. This
wrapper gives the reward model (GAIL's discriminator, RED) the authors' thinned expert set;
the BC term keeps every pair.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from bcgail.rewards.base import Pairs


def subsample_rows(episode_lengths: np.ndarray, every: int,
                   rng: np.random.Generator) -> np.ndarray:
    """Row indices of every ``every``-th transition of each episode, each episode from its
    own random offset in ``[0, every)`` (an episode shorter than its offset keeps none)."""
    lengths = np.asarray(episode_lengths, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    offsets = rng.integers(0, every, size=len(lengths))
    rows = [start + np.arange(offset, length, every)
            for start, length, offset in zip(starts, lengths, offsets)]
    return np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64)


class SubsampledExpert:
    """Wraps a reward model: it is given only the expert pairs at ``rows``."""

    def __init__(self, model: Any, rows: np.ndarray) -> None:
        if len(rows) == 0:
            raise ValueError("the subsampled expert set is empty")
        self.model, self.rows = model, rows
        self._expert: tuple[Pairs, Pairs] | None = None

    @property
    def needs_next_obs(self) -> bool:
        """Whether the wrapped model needs s' (potential shaping)."""
        return bool(getattr(self.model, "needs_next_obs", False))

    def _subset(self, expert: Pairs | None) -> Pairs | None:
        # The loop hands over the same expert object while the filter is static; so does
        # this, so that the model's own cache of the expert's inputs keeps working.
        if expert is None:
            return None
        if self._expert is None or self._expert[0] is not expert:
            def take(x: np.ndarray | None) -> np.ndarray | None:
                return None if x is None else x[self.rows]

            self._expert = (expert, replace(
                expert, obs=take(expert.obs), actions=take(expert.actions),
                raw_obs=take(expert.raw_obs), next_obs=take(expert.next_obs),
                terminated=take(expert.terminated)))
        return self._expert[1]

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """The wrapped model's update, on the kept expert pairs."""
        return self.model.update(policy, self._subset(expert), iteration)

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """The wrapped model's rewards."""
        return self.model.reward(policy, env_rewards)

    def state_dict(self) -> dict:
        """The wrapped model's state."""
        return self.model.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restore the wrapped model's state."""
        self.model.load_state_dict(state)
