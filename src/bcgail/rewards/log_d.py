"""GAIL's discriminator with the reward ``log D``, added to the environment's reward.

GAIL's usual reward ``-log(1 - D)`` is positive at every step, so an agent earns more the
longer its episodes last; where an episode ends only on success (the Key-Door grid ends
when the goal is reached) that bias works against the task (Kostrikov et al., "reward
bias"). The other sign of the same discriminator, ``log D(s, a) <= 0``, charges every
step that does not look like the expert's: the charge stops only when the episode ends,
so reaching the goal pays, and the states on the expert's way to it cost least. The
discriminator itself trains exactly as GAIL's (binary cross-entropy, gradient penalty),
and the policy's reward is

    r = r_env + coef * log D(s, a) = r_env - coef * softplus(-d(s, a)).

Unlike a Wasserstein critic, the term is bounded above (by 0): a critic that grows more
confident cannot inflate the reward of any behaviour, only lower what it rejects.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator


class LogDReward(GAILDiscriminator):
    """GAIL's discriminator (same loss, schedule and networks); the reward
    ``r_env + coef * log D(s, a)``.

    Args:
        coef: weight of the imitation term in the reward.
        (the rest as :class:`GAILDiscriminator`)
    """

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool, config: DiscriminatorConfig,
                 generator: torch.Generator, coef: float = 1.0, **kwargs: object) -> None:
        super().__init__(obs_dim, act_dim, discrete, config, generator, **kwargs)  # type: ignore[arg-type]
        self.coef = coef

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """``r_env + coef * log D(s, a)``, with ``log D = -softplus(-d)``."""
        log_d = -F.softplus(-self.logits(policy)).cpu().numpy().astype(np.float64)
        return (env_rewards + self.coef * log_d).astype(np.float32)
