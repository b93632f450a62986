"""A reward model that sees some observation columns as zeros (``disc_obs_drop``).

The authors ran Ant-v2 on mujoco-py 2.0, where the 84 contact-force entries of the
observation are always 0 (a known gym issue), so their discriminator never saw contact
forces. Ant-v5 fills its 78 with real values; ``disc_obs_drop="27:"`` gives our
discriminator the authors' view: those columns are 0 for every pair, expert and policy,
after the observation filter (a constant column normalises to 0 as well).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from bcgail.rewards.base import Pairs


class DroppedObservations:
    """Wraps a reward model: the columns ``columns`` of ``obs``, ``raw_obs`` and
    ``next_obs`` read 0 in every pair it is given."""

    def __init__(self, model: Any, columns: list[slice]) -> None:
        self.model, self.columns = model, columns
        self._expert: tuple[Pairs, Pairs] | None = None

    @property
    def needs_next_obs(self) -> bool:
        """Whether the wrapped model needs s' (potential shaping)."""
        return bool(getattr(self.model, "needs_next_obs", False))

    def _drop(self, pairs: Pairs) -> Pairs:
        def zeroed(x: np.ndarray | None) -> np.ndarray | None:
            if x is None:
                return None
            x = x.copy()
            for cols in self.columns:
                x[:, cols] = 0
            return x

        return replace(pairs, obs=zeroed(pairs.obs), raw_obs=zeroed(pairs.raw_obs),
                       next_obs=zeroed(pairs.next_obs))

    def _drop_expert(self, expert: Pairs | None) -> Pairs | None:
        # The loop hands over the same expert object while the filter is static; so does
        # this, so that the model's own cache of the expert's inputs keeps working.
        if expert is None:
            return None
        if self._expert is None or self._expert[0] is not expert:
            self._expert = (expert, self._drop(expert))
        return self._expert[1]

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """The wrapped model's update on the masked pairs."""
        return self.model.update(self._drop(policy), self._drop_expert(expert), iteration)

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """The wrapped model's rewards of the masked pairs."""
        return self.model.reward(self._drop(policy), env_rewards)

    def state_dict(self) -> dict:
        """The wrapped model's state."""
        return self.model.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restore the wrapped model's state."""
        self.model.load_state_dict(state)
