"""The ``ego-mlp`` nets' written-out forward and backward (bcgail.nets.lookup_mlp) against
the same nets under autograd, and the compiled tanh against the exact one."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn
from torch.distributions import Categorical

from bcgail.nets import kernels, lookup_mlp
from bcgail.nets.lookup import IndexedGrids
from bcgail.nets.lookup_mlp import LookupNet
from bcgail.nets.policy import ActorCritic
from tests.unit.test_lookup_encoder import grids


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How many float32 steps apart ``a`` and ``b`` are (same-sign values)."""
    return np.abs(a.astype(np.float32).view(np.int32).astype(np.int64)
                  - b.astype(np.float32).view(np.int32).astype(np.int64))


def test_the_compiled_tanh_is_within_7_ulp_of_the_exact_one() -> None:
    x = np.concatenate([np.linspace(0, 12, 400_001, dtype=np.float32),
                        np.float32([1e-30, 1e-4, 7.9, 8.0, 1e30])])
    got = x.reshape(1, -1).copy()
    kernels.tanh_into(got, got)
    assert ulps(got[0], np.tanh(x.astype(np.float64))).max() <= 7
    # Odd, and exactly 1 where float32 tanh rounds to it.
    negative = -x.reshape(1, -1)
    kernels.tanh_into(negative, negative)
    assert np.array_equal(negative, -got)
    assert got.max() == 1.0 and got[0, -1] == 1.0 and got[0, 0] == 0.0


def test_the_compiled_tanh_keeps_nan() -> None:
    # A net gone non-finite must still look non-finite, not clamped to +-1.
    x = np.float32([[np.nan, np.inf, -np.inf]])
    kernels.tanh_into(x, x)
    assert np.isnan(x[0, 0]) and x[0, 1] == 1.0 and x[0, 2] == -1.0


def autograd_terms(ac: ActorCritic, x: torch.Tensor, actions: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    # The same nets through their modules: EgoFeatures (torch's tanh), nn.Sequential and
    # torch's Categorical, differentiated by autograd.
    dist = Categorical(logits=ac.actor(ac.encode(x)))
    return (dist.log_prob(actions), dist.entropy(),
            ac.critic(ac.value_encode(x)).squeeze(-1))


@pytest.mark.parametrize("hidden", [(64, 64), (32,), (16, 24, 8)])
def test_written_out_nets_give_autograds_values_and_gradients(hidden) -> None:
    torch.manual_seed(0)
    ac = ActorCritic(100, 6, discrete=True, hidden=hidden, categories=9,
                     encoder="ego-mlp", grid=(10, 10))
    # Larger output weights than the policy's 0.01 start, so that the softmax is far from
    # uniform and every term of its gradient counts.
    with torch.no_grad():
        ac.actor[-1].weight.mul_(100)
    assert ac.lookup_nets() is not None
    x = grids(300, 10, seed=5)
    actions = torch.randint(0, 6, (300,)).float()  # stored as floats, as in a rollout
    weights = torch.randn(3, 300)

    def loss(terms) -> torch.Tensor:
        return sum((w * t).sum() for w, t in zip(weights, terms))

    ac.zero_grad()
    want = autograd_terms(ac, x, actions.long())
    loss(want).backward()
    want_grads = [p.grad.clone() for p in ac.parameters()]
    ac.zero_grad()
    got = ac.evaluate(IndexedGrids.of(x, ac.encode.lookup), actions)
    loss(got).backward()
    for g, w in zip(got, want):
        torch.testing.assert_close(g, w.detach(), rtol=1e-5, atol=1e-6)
    for (name, p), w in zip(ac.named_parameters(), want_grads):
        assert p.grad is not None and p.grad.abs().sum() > 0, name
        # float32 rounding, in sums of hundreds of terms that partly cancel: measured
        # against the gradient's own scale.
        torch.testing.assert_close(p.grad, w, rtol=1e-4, atol=1e-5 * float(w.abs().max()),
                                   msg=lambda m, name=name: f"{name}: {m}")
    # The policy's terms alone (BC's path), and the value alone.
    lp, ent = ac.log_prob_entropy(x, actions)
    torch.testing.assert_close(lp, want[0].detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ac.value(x), want[2].detach(), rtol=1e-5, atol=1e-6)


def test_rollouts_read_the_numbers_training_computes() -> None:
    # The rollout's log-probabilities are the PPO ratio's denominator: at unchanged
    # weights the ratio must start at 1.
    torch.manual_seed(1)
    ac = ActorCritic(144, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(12, 12))
    x = grids(64, 12, seed=2)
    actions, logp, values = ac.snapshot().act_value(x.numpy(), np.random.default_rng(0))
    with torch.no_grad():
        lp, _, v = ac.evaluate(x, torch.from_numpy(actions))
    np.testing.assert_allclose(logp, lp.numpy(), rtol=0, atol=2e-6)
    np.testing.assert_allclose(values, v.numpy(), rtol=0, atol=1e-7)


def test_other_nets_keep_the_autograd_path() -> None:
    grid = dict(categories=9, grid=(8, 8))
    assert ActorCritic(64, 6, discrete=True, shared=True, encoder="ego-mlp",
                       **grid).lookup_nets() is None
    assert ActorCritic(64, 2, discrete=False, encoder="ego-mlp", **grid).lookup_nets() is None
    assert ActorCritic(64, 6, discrete=True, encoder="ego", **grid).lookup_nets() is None


def test_a_head_that_is_not_linear_and_tanh_layers_is_refused() -> None:
    ac = ActorCritic(64, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(8, 8))
    with pytest.raises(ValueError, match="Linear layers with a Tanh"):
        LookupNet.of(ac.encode, nn.Sequential(nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 6)))
    with pytest.raises(ValueError, match="Linear layers with a Tanh"):
        LookupNet.of(ac.encode, nn.Sequential(nn.Linear(64, 64), nn.Tanh()))
    assert len(LookupNet.of(ac.encode, ac.actor).params()) == 2 + 2 * 2
    assert lookup_mlp.output(LookupNet.of(ac.encode, ac.actor),
                             ac.encode.lookup.indices(grids(3, 8))).shape == (3, 6)


def test_the_compiled_tanh_op_differentiates_twice_as_torchs() -> None:
    # The critic's gradient penalty differentiates its tanh twice.
    from bcgail.nets import fast_tanh

    torch.manual_seed(3)
    x = (torch.randn(64, 16) * 2).requires_grad_(True)
    w = torch.randn(64, 16)
    results = []
    for op in (fast_tanh.tanh, torch.tanh):
        (g,) = torch.autograd.grad((op(x) * w).sum(), x, create_graph=True)
        (h,) = torch.autograd.grad((g ** 2).sum(), x)
        results.append((op(x).detach(), g.detach(), h))
    for got, want in zip(*results):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=2e-6)
    # float64 (and any other dtype) is torch's own tanh.
    x64 = torch.randn(5, dtype=torch.float64)
    assert torch.equal(fast_tanh.tanh(x64), torch.tanh(x64))


def test_the_tables_gram_has_autograds_gradient() -> None:
    from bcgail.nets.lookup import EgoLookup

    torch.manual_seed(4)
    layer = EgoLookup((8, 8), 9, 16, orthogonal_gain=2 ** 0.5)
    g = torch.randn(32, 16)
    ((g @ layer.gram()) * g).sum().backward()
    table = layer.table.detach().clone().requires_grad_(True)
    torch.testing.assert_close(layer.gram(), table.T @ table)
    ((g @ (table.T @ table)) * g).sum().backward()
    torch.testing.assert_close(layer.table.grad, table.grad, rtol=1e-5, atol=1e-5)


def test_an_action_outside_the_policys_range_is_refused() -> None:
    ac = ActorCritic(64, 6, discrete=True, categories=9, encoder="ego-mlp", grid=(8, 8))
    x = grids(4, 8)
    for bad in (6, -1):
        with pytest.raises(IndexError, match="outside the policy's range"):
            ac.log_prob_entropy(x, torch.tensor([0, 1, bad, 2]))
