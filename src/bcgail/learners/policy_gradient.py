"""A2C and REINFORCE: the vanilla policy gradient ``-mean(log pi(a|s) * A)``.

They share the minibatch loop and the extra-loss seam with PPO, so the BC term works on
either. They differ only in the advantage the loop computes: A2C uses GAE with the run's
lambda; REINFORCE the discounted Monte-Carlo return minus the value baseline (lambda = 1,
no GAE), bootstrapped only where the rollout or a time limit cuts an episode.
"""

from __future__ import annotations

import torch

from bcgail.learners.base import LearnerConfig, MinibatchLearner, PolicyBatch
from bcgail.nets.policy import ActorCritic


def pg_losses(policy: ActorCritic, mb: PolicyBatch) -> dict[str, torch.Tensor]:
    """Named loss terms: ``policy = -mean(logp * A)``, ``value = 0.5 * mean((V - R)^2)``."""
    logp, entropy, v = policy.evaluate(mb.obs, mb.actions)
    return {"policy": -(logp * mb.advantages).mean(),
            "value": 0.5 * ((v - mb.returns) ** 2).mean(), "entropy": entropy.mean()}


def make_policy_gradient(name: str, policy: ActorCritic, config: LearnerConfig,
                         generator: torch.Generator) -> MinibatchLearner:
    """A2C (``name="a2c"``) or REINFORCE (``name="reinforce"``): one pass per rollout.

    The two are the same learner; the name is checked so that a typo is not silently run
    as either. Raises ``ValueError`` for another name.
    """
    if name not in ("a2c", "reinforce"):
        raise ValueError(f"unknown policy-gradient learner {name!r}; use a2c or reinforce")
    return MinibatchLearner(policy, pg_losses, config, generator)
