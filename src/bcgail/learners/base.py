"""What every learner shares: the batch it trains on and the extra-loss seam."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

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


def linear_lr(optimizer: torch.optim.Optimizer, base_lr: float, fraction_done: float) -> float:
    """Set the learning rate to ``base_lr * (1 - fraction_done)`` and return it."""
    lr = base_lr * max(0.0, 1.0 - fraction_done)
    for group in optimizer.param_groups:
        group["lr"] = lr
    return lr
