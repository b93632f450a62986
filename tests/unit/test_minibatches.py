"""The one minibatch rule: a fresh permutation cut into full minibatches, the rest left out."""

from __future__ import annotations

import pytest
import torch

from bcgail.minibatches import minibatch_indices


def test_ppo_default_rollout_is_cut_into_its_32_minibatches() -> None:
    # 16 envs x 1024 steps and 32 minibatches of 512: the permutation, cut in order.
    batches = list(minibatch_indices(16384, 16384 // 32, torch.Generator().manual_seed(0)))
    perm = torch.randperm(16384, generator=torch.Generator().manual_seed(0))
    assert len(batches) == 32 and all(len(b) == 512 for b in batches)
    assert torch.equal(torch.cat(batches), perm)


def test_the_last_partial_minibatch_sits_the_pass_out() -> None:
    g = torch.Generator().manual_seed(1)
    batches = list(minibatch_indices(10, 4, g))
    assert [len(b) for b in batches] == [4, 4]
    rows = torch.cat(batches)
    assert len(set(rows.tolist())) == 8  # no row twice; 2 of the 10 wait for the next pass
    again = torch.cat(list(minibatch_indices(10, 4, g)))
    assert not torch.equal(rows, again)  # each pass reshuffles


def test_a_batch_larger_than_the_data_is_one_batch_of_everything() -> None:
    (only,) = minibatch_indices(5, 128, torch.Generator().manual_seed(0))
    assert sorted(only.tolist()) == [0, 1, 2, 3, 4]


def test_the_permutation_is_drawn_when_called() -> None:
    # GAIL draws the policy's then the expert's permutation before using either.
    g = torch.Generator().manual_seed(2)
    first, second = minibatch_indices(6, 3, g), minibatch_indices(6, 3, g)
    g2 = torch.Generator().manual_seed(2)
    p1, p2 = torch.randperm(6, generator=g2), torch.randperm(6, generator=g2)
    assert torch.equal(torch.cat(list(second)), p2) and torch.equal(torch.cat(list(first)), p1)


@pytest.mark.parametrize("n, batch_size", [(0, 4), (4, 0)])
def test_empty_data_or_batches_are_refused(n: int, batch_size: int) -> None:
    with pytest.raises(ValueError, match="need n >= 1"):
        minibatch_indices(n, batch_size, torch.Generator())
