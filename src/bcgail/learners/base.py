"""What every learner shares: the batch, the extra-loss seam and the minibatch loop.

A learner is a loss function over a minibatch (PPO's clipped surrogate, or the vanilla
policy gradient of A2C and REINFORCE) run by :class:`MinibatchLearner`, which adds the
caller's extra term (the alpha-weighted BC loss) to every minibatch. Learners know
nothing about imitation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch
from torch import nn

from bcgail.learners.adam_step import ClippedAdamStep
from bcgail.minibatches import minibatch_indices
from bcgail.nets.policy import ActorCritic

# The second seam of the loop: a function of the policy returning a scalar loss that is
# added to every policy update (the BC term, already weighted by alpha), or None.
ExtraLoss = Callable[[ActorCritic], torch.Tensor]


class ExtraTerm(Protocol):
    """An :data:`ExtraLoss` that also reports what it measured for the metrics row."""

    def __call__(self, policy: ActorCritic) -> torch.Tensor:
        """The weighted loss on a fresh minibatch."""
        ...

    def metrics(self) -> dict[str, float]:
        """Named means since the last call (e.g. ``{"bc_loss": ...}``), then reset."""
        ...


@runtime_checkable
class LikelihoodTerm(Protocol):
    """An :class:`ExtraTerm` of the form ``weight * -mean log pi(a | s)`` over a minibatch
    of pairs it draws (the BC term), telling its parts: a learner whose gradient is
    written out (:mod:`bcgail.learners.lookup_ppo`) folds it into its own pass."""

    weight: float

    def draw(self, policy: ActorCritic) -> tuple[torch.Tensor, torch.Tensor]:
        """A fresh minibatch ``(observations as policy reads them, actions)``, drawn as
        the term's own call would draw it."""
        ...

    def record(self, loss: torch.Tensor) -> None:
        """Count the unweighted loss of the minibatch :meth:`draw` gave for
        :meth:`ExtraTerm.metrics`."""
        ...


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
# The same loss's gradient, written out: sets every parameter's .grad for one minibatch,
# given pg_weight and the likelihood term (or None), and returns the loss terms.
WrittenOutGradient = Callable[[ActorCritic, PolicyBatch, float, "LikelihoodTerm | None"],
                              dict[str, torch.Tensor]]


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
    optimizer: str = "adam"  # or "rmsprop"
    lr_schedule: str = "linear"  # or "constant"
    normalize_advantages: bool = True


# RMSprop as the grid world's reference trainer sets it (tesatory/hsp): a shorter memory
# of squared gradients than torch's default 0.99, and a larger epsilon than its 1e-8.
RMSPROP_ALPHA = 0.97
RMSPROP_EPS = 1e-6
# Rows per forward/backward pass. A larger minibatch (the reference preset takes one step
# on 8,192 rows) is run in chunks whose gradients add up to the minibatch's: every loss
# term is a mean over rows, so the chunk means weighted by their share of the rows are
# the minibatch mean. On CPU the grid encoders run about 1.6x faster per row in chunks of
# 1,024 than in one pass of 8,192 (the activations fall out of cache). Minibatches of at
# most this many rows are one chunk, computed exactly as before.
CHUNK_ROWS = 1024


def make_optimizer(params: list[nn.Parameter], config: LearnerConfig) -> torch.optim.Optimizer:
    """The learner's optimiser: Adam (fused) or RMSprop; ValueError for another name."""
    if config.optimizer == "adam":
        # fused: one kernel for all parameters, about 3x cheaper per step at these sizes.
        return torch.optim.Adam(params, lr=config.lr, eps=config.adam_eps, fused=True)
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=config.lr, alpha=RMSPROP_ALPHA, eps=RMSPROP_EPS)
    raise ValueError(f"unknown optimizer {config.optimizer!r}; use adam or rmsprop")


def linear_lr(optimizer: torch.optim.Optimizer, base_lr: float, fraction_done: float) -> float:
    """Set the learning rate to ``base_lr * (1 - fraction_done)`` and return it."""
    lr = base_lr * max(0.0, 1.0 - fraction_done)
    for group in optimizer.param_groups:
        group["lr"] = lr
    return lr


class MinibatchLearner:
    """Epochs of shuffled minibatches minimising
    ``pg_weight * L_policy + extra(policy) + value_coef * L_value - entropy_coef * H``.

    Advantages are normalised over the whole batch first (unless
    ``normalize_advantages`` is off). The optimiser (Adam or RMSprop), gradient-norm
    clipping and the learning-rate schedule (linear decay to 0, or constant) are shared
    by every learner.

    ``written_out``, where given, computes the same gradient as ``losses`` under
    autograd (to float32 rounding) without it, for a minibatch of one chunk whose extra
    term, if any, is a :class:`LikelihoodTerm`; autograd computes every other one.
    """

    def __init__(self, policy: ActorCritic, losses: LossFn, config: LearnerConfig,
                 generator: torch.Generator,
                 written_out: WrittenOutGradient | None = None) -> None:
        self.policy, self.losses, self.written_out = policy, losses, written_out
        self.config, self.generator = config, generator
        if config.lr_schedule not in ("linear", "constant"):
            raise ValueError(f"unknown lr_schedule {config.lr_schedule!r}; use linear or "
                             "constant")
        self._params = list(policy.parameters())
        self.optimizer = make_optimizer(self._params, config)
        self._step = ClippedAdamStep(self.optimizer, self._params, config.max_grad_norm)

    def update(self, batch: PolicyBatch, fraction_done: float, pg_weight: float = 1.0,
               extra: ExtraLoss | None = None) -> dict[str, float]:
        """Train on one rollout; return the mean of each loss term over all minibatches."""
        cfg = self.config
        # A constant rate is the linear rule with no time passing.
        lr = linear_lr(self.optimizer, cfg.lr,
                       fraction_done if cfg.lr_schedule == "linear" else 0.0)
        if cfg.normalize_advantages:
            adv = batch.advantages
            batch.advantages = (adv - adv.mean()) / (adv.std() + 1e-8)
        # Grids read by lookups: their table rows found once for every epoch's minibatches.
        batch.obs = self.policy.indexed(batch.obs)  # type: ignore[assignment]
        n = len(batch)
        mb_size = max(1, n // cfg.minibatches)
        sums: dict[str, torch.Tensor] = {}
        count = 0
        for _ in range(cfg.epochs):
            for idx in minibatch_indices(n, mb_size, self.generator):
                self.optimizer.zero_grad(set_to_none=True)
                chunks = idx.split(CHUNK_ROWS)
                for k, v in self._backward_chunks(batch, chunks, len(idx), pg_weight,
                                                  extra).items():
                    sums[k] = sums.get(k, 0.0) + v
                self._step()  # clip_grad_norm_, then the optimiser's step
                count += 1
        # One sync at the end instead of an .item() per minibatch.
        out = {f"{k}_loss" if k in ("policy", "value") else k: float(v) / count
               for k, v in sums.items()}
        out["lr"] = lr
        return out

    def _backward_chunks(self, batch: PolicyBatch, chunks: tuple[torch.Tensor, ...],
                         rows: int, pg_weight: float, extra: ExtraLoss | None
                         ) -> dict[str, torch.Tensor]:
        """Accumulate the gradient of one minibatch (``chunks`` of its row indices, ``rows``
        in all) and return its loss terms (detached means over the minibatch)."""
        cfg = self.config
        if (self.written_out is not None and len(chunks) == 1
                and (extra is None or isinstance(extra, LikelihoodTerm))):
            terms = self.written_out(self.policy, batch.rows(chunks[0]), pg_weight, extra)
            return {k: v.detach() for k, v in terms.items()}
        terms_sum: dict[str, torch.Tensor] = {}
        for chunk in chunks:
            terms = self.losses(self.policy, batch.rows(chunk))
            share = len(chunk) / rows
            loss = (pg_weight * terms["policy"] + cfg.value_coef * terms["value"]
                    - cfg.entropy_coef * terms["entropy"])
            if len(chunks) > 1:
                loss = share * loss
            else:
                share = 1.0  # one chunk: the very loss of the unchunked minibatch
            if extra is not None and chunk is chunks[-1]:
                # The extra term draws its own minibatch: once per optimiser step, after
                # the policy terms, as in the unchunked order of random draws.
                loss = loss + extra(self.policy)
            loss.backward()
            for k, v in terms.items():
                terms_sum[k] = terms_sum.get(k, 0.0) + share * v.detach()
        return terms_sum
