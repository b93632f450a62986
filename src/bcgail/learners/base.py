"""What every learner shares: the batch, the extra-loss seam and the minibatch loop.

A learner is a loss function over a minibatch (PPO's clipped surrogate, or the vanilla
policy gradient of A2C and REINFORCE) run by :class:`MinibatchLearner`, which adds the
caller's extra term (the alpha-weighted BC loss) to every minibatch. Learners know
nothing about imitation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from bcgail.nets.policy import ActorCritic

# The second seam of the loop: a function of the policy returning a scalar loss that is
# added to every policy update (the BC term, already weighted by alpha), or None.
ExtraLoss = Callable[[ActorCritic], torch.Tensor]


@dataclass
class PolicyBatch:
    """Flat tensors a learner trains on (one row per transition)."""

    obs: torch.Tensor
    actions: torch.Tensor
    logp: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def rows(self, idx: torch.Tensor) -> PolicyBatch:
        """The rows ``idx`` of every field."""
        return PolicyBatch(self.obs[idx], self.actions[idx], self.logp[idx],
                           self.values[idx], self.advantages[idx], self.returns[idx])


# Named loss terms of one minibatch: must hold "policy", "value" and "entropy".
LossFn = Callable[[ActorCritic, PolicyBatch], dict[str, torch.Tensor]]


@dataclass
class LearnerConfig:
    """Optimisation settings shared by the learners (defaults: the paper's PPO)."""

    lr: float = 3e-4
    epochs: int = 10
    minibatches: int = 32
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5


def linear_lr(optimizer: torch.optim.Optimizer, base_lr: float, fraction_done: float) -> float:
    """Set the learning rate to ``base_lr * (1 - fraction_done)`` and return it."""
    lr = base_lr * max(0.0, 1.0 - fraction_done)
    for group in optimizer.param_groups:
        group["lr"] = lr
    return lr


class MinibatchLearner:
    """Epochs of shuffled minibatches minimising
    ``pg_weight * L_policy + extra(policy) + value_coef * L_value - entropy_coef * H``.

    Advantages are normalised over the whole batch first. Adam, gradient-norm clipping
    and the linear learning-rate decay are shared by every learner.
    """

    def __init__(self, name: str, policy: ActorCritic, losses: LossFn, config: LearnerConfig,
                 generator: torch.Generator) -> None:
        self.name, self.policy, self.losses = name, policy, losses
        self.config, self.generator = config, generator
        # fused: one kernel for all parameters, about 3x cheaper per step at these sizes.
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr, eps=config.adam_eps,
                                          fused=True)

    def update(self, batch: PolicyBatch, fraction_done: float, pg_weight: float = 1.0,
               extra: ExtraLoss | None = None) -> dict[str, float]:
        """Train on one rollout; return the mean of each loss term over all minibatches."""
        cfg = self.config
        lr = linear_lr(self.optimizer, cfg.lr, fraction_done)
        adv = batch.advantages
        batch.advantages = (adv - adv.mean()) / (adv.std() + 1e-8)
        n = len(batch)
        mb_size = max(1, n // cfg.minibatches)
        sums: dict[str, torch.Tensor] = {}
        count = 0
        for _ in range(cfg.epochs):
            perm = torch.randperm(n, generator=self.generator)
            for start in range(0, n - mb_size + 1, mb_size):
                terms = self.losses(self.policy, batch.rows(perm[start:start + mb_size]))
                loss = (pg_weight * terms["policy"] + cfg.value_coef * terms["value"]
                        - cfg.entropy_coef * terms["entropy"])
                if extra is not None:
                    loss = loss + extra(self.policy)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + v.detach()
                count += 1
        # One sync at the end instead of an .item() per minibatch.
        out = {f"{k}_loss" if k in ("policy", "value") else k: float(v) / count
               for k, v in sums.items()}
        out["lr"] = lr
        return out
