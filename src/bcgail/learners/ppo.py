"""PPO: clipped surrogate and clipped value loss, several epochs of minibatches."""

from __future__ import annotations

from functools import partial

import torch

from bcgail.learners import lookup_ppo
from bcgail.learners.base import LearnerConfig, MinibatchLearner, PolicyBatch
from bcgail.nets.policy import ActorCritic


def ppo_losses(policy: ActorCritic, mb: PolicyBatch, clip: float
               ) -> dict[str, torch.Tensor]:
    """The named PPO loss terms on one minibatch (advantages already normalised).

    ``policy`` is the clipped surrogate to minimise, ``value`` is half the larger of the
    clipped and unclipped squared errors, ``entropy`` the mean entropy, ``approx_kl`` the
    estimate ``mean((ratio - 1) - log ratio)``.
    """
    logp, entropy, v = policy.evaluate(mb.obs, mb.actions)
    log_ratio = logp - mb.logp
    ratio = log_ratio.exp()
    surrogate = torch.min(ratio * mb.advantages,
                          ratio.clamp(1 - clip, 1 + clip) * mb.advantages)
    v_clipped = mb.values + (v - mb.values).clamp(-clip, clip)
    v_loss = 0.5 * torch.max((v - mb.returns) ** 2, (v_clipped - mb.returns) ** 2).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean()
    return {"policy": -surrogate.mean(), "value": v_loss, "entropy": entropy.mean(),
            "approx_kl": approx_kl}


def make_ppo(policy: ActorCritic, config: LearnerConfig, generator: torch.Generator,
             clip: float = 0.2) -> MinibatchLearner:
    """PPO with the paper's settings by default (method.md section 4); for the grid's
    lookup actor-critic, its gradient written out (:mod:`bcgail.learners.lookup_ppo`)."""
    written_out = None
    if lookup_ppo.applies(policy):
        written_out = partial(lookup_ppo.backward, clip=clip, value_coef=config.value_coef,
                              entropy_coef=config.entropy_coef)
    return MinibatchLearner(policy, partial(ppo_losses, clip=clip), config, generator,
                            written_out=written_out)
