"""PPO: clipped surrogate, clipped value loss, several epochs of minibatches."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from bcgail.learners.base import ExtraLoss, PolicyBatch, linear_lr
from bcgail.nets.policy import ActorCritic


@dataclass
class PPOConfig:
    """PPO settings; defaults are the paper's MuJoCo ones (method.md section 4)."""

    lr: float = 3e-4
    epochs: int = 10
    minibatches: int = 32
    clip: float = 0.2
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5


def ppo_losses(policy: ActorCritic, mb: PolicyBatch, clip: float
               ) -> dict[str, torch.Tensor]:
    """The named PPO loss terms on one minibatch (advantages already normalised).

    ``policy`` is the clipped surrogate to minimise, ``value`` is half the larger of the
    clipped and unclipped squared errors, ``entropy`` the mean entropy, ``approx_kl`` the
    estimate ``mean((ratio - 1) - log ratio)``.
    """
    logp, entropy = policy.log_prob_entropy(mb.obs, mb.actions)
    log_ratio = logp - mb.logp
    ratio = log_ratio.exp()
    surrogate = torch.min(ratio * mb.advantages,
                          ratio.clamp(1 - clip, 1 + clip) * mb.advantages)
    v = policy.value(mb.obs)
    v_clipped = mb.values + (v - mb.values).clamp(-clip, clip)
    v_loss = 0.5 * torch.max((v - mb.returns) ** 2, (v_clipped - mb.returns) ** 2).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean()
    return {"policy": -surrogate.mean(), "value": v_loss, "entropy": entropy.mean(),
            "approx_kl": approx_kl}


class PPO:
    """PPO learner over an :class:`ActorCritic`.

    ``update`` minimises ``pg_weight * L_clip + extra(policy) + value_coef * L_value -
    entropy_coef * H`` on every minibatch; the caller supplies ``pg_weight`` and ``extra``
    (the BC term), so imitation stays outside the learner.
    """

    name = "ppo"

    def __init__(self, policy: ActorCritic, config: PPOConfig, generator: torch.Generator
                 ) -> None:
        self.policy, self.config, self.generator = policy, config, generator
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr, eps=config.adam_eps)

    def update(self, batch: PolicyBatch, fraction_done: float, pg_weight: float = 1.0,
               extra: ExtraLoss | None = None) -> dict[str, float]:
        """Train on one rollout; return mean loss terms over all minibatches."""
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
                terms = ppo_losses(self.policy, batch.rows(perm[start:start + mb_size]), cfg.clip)
                loss = (pg_weight * terms["policy"] + cfg.value_coef * terms["value"]
                        - cfg.entropy_coef * terms["entropy"])
                if extra is not None:
                    terms["extra"] = extra(self.policy)
                    loss = loss + terms["extra"]
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + v.detach()
                count += 1
        # One sync at the end instead of an .item() per minibatch.
        out = {f"{k}_loss" if k in ("policy", "value", "extra") else k: float(v) / count
               for k, v in sums.items()}
        out["lr"] = lr
        return out
