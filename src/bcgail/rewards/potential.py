"""A discriminator of states as a shaping potential, added to the environment's reward.

Any reward of the state alone can be exploited: a policy finds states the critic rates as
the expert's and stays in them (on the Key-Door grid, a critic trained on the random
policy's states and then frozen led the policy to walk into the top wall for 94 % of its
steps, never reaching the goal). Potential-based shaping (Ng, Harada and Russell 1999)
pays for *moving* to a more expert-like state instead,

    r = r_env + coef * (gamma * phi(s') - phi(s)),    phi(s) = log D(s) <= 0,

with ``D`` GAIL's discriminator of the state alone (binary cross-entropy, gradient
penalty) and ``phi = 0`` after a terminal state. Over an episode the shaping terms add up
to about ``phi(s_end) - phi(s_0)``, so staying anywhere earns nothing, and for a fixed
``phi`` the best policy is the best policy of the environment's reward: the imitation
term guides exploration (towards the key, through the door) without changing the task.
Because ``phi <= 0`` and a terminal state's is 0, ending an episode at the goal is never
charged for leaving a state the critic likes. Demonstrations as shaping potentials are
the idea of Brys et al. 2015, which the paper cites for this setting.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator


class PotentialShaping(GAILDiscriminator):
    """GAIL's discriminator of the state alone; the reward
    ``r_env + coef * (gamma * phi(s') - phi(s))`` with ``phi = log D``.

    Args:
        gamma: the learner's discount (shaping is policy-invariant only with it).
        coef: weight of the shaping term in the reward.
        (the rest as :class:`GAILDiscriminator`; the net always reads the state alone)
    """

    # The loop hands in each pair's next state and termination flag.
    needs_next_obs = True

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool, config: DiscriminatorConfig,
                 generator: torch.Generator, gamma: float, coef: float = 1.0,
                 **kwargs: object) -> None:
        super().__init__(obs_dim, act_dim, discrete, config, generator,  # type: ignore[arg-type]
                         state_only=True, **kwargs)
        self.gamma, self.coef = gamma, coef

    def potential(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``phi(s) = log D(s) = -softplus(-d(s))`` of flat (normalised) states."""
        logits = self.logits(Pairs(obs, actions))
        return -F.softplus(-logits).numpy().astype(np.float64)

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """``r_env + coef * (gamma * phi(s') * (1 - terminated) - phi(s))``."""
        if policy.next_obs is None or policy.terminated is None:
            raise ValueError("potential shaping needs the pairs' next states; the loop "
                             "fills them for reward models with needs_next_obs")
        phi = self.potential(policy.obs, policy.actions)
        phi_next = np.where(policy.terminated, 0.0,
                            self.potential(policy.next_obs, policy.actions))
        shaping = self.gamma * phi_next - phi
        return (env_rewards + self.coef * shaping).astype(np.float32)
