"""Shuffled minibatches: the one rule every training loop (PPO and the other learners, BC,
GAIL's discriminator, RED's predictor) cuts its data by."""

from __future__ import annotations

from collections.abc import Iterator

import torch


def minibatch_indices(n: int, batch_size: int, generator: torch.Generator
                      ) -> Iterator[torch.Tensor]:
    """Row indices of one pass (epoch) over ``n`` rows in shuffled minibatches.

    The rule: one fresh permutation of ``range(n)``, drawn from ``generator`` when this is
    called, cut into ``n // batch_size`` minibatches of exactly ``batch_size`` rows; the
    last ``n % batch_size`` rows of the permutation sit this pass out (the next pass
    reshuffles). A ``batch_size`` above ``n`` is cut down to ``n``: one minibatch of all
    rows.

    Why full minibatches only: GAIL pairs an expert and a policy minibatch row by row (the
    gradient penalty mixes them), which needs equal sizes, and a learner asked for ``k``
    minibatches makes ``k`` updates, not ``k + 1`` with a small, noisy last one.

    Raises ``ValueError`` for ``n < 1`` or ``batch_size < 1``.
    """
    if n < 1 or batch_size < 1:
        raise ValueError(f"need n >= 1 and batch_size >= 1, got n={n}, batch_size={batch_size}")
    batch_size = min(batch_size, n)
    perm = torch.randperm(n, generator=generator)
    return iter(perm.split(batch_size)[:n // batch_size])
