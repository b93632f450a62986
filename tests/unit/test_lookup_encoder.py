"""The lookup encoder of the grid world (``encoder="ego-mlp"``): what it computes, its
gradients, its critic's gradient penalty, and how runs use it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bcgail.algos.bc import BCTerm, ExpertInputs
from bcgail.config import TrainConfig
from bcgail.envs.keydoor.env import AGENT, EMPTY, GOAL, KEY, WALL, KeyDoorVectorEnv
from bcgail.errors import UserError
from bcgail.nets.agent import Agent
from bcgail.nets.grid import egocentric_shape, recentre
from bcgail.nets.lookup import EgoLookup, EgoLookupPairNet, IndexedGrids, LookupRows
from bcgail.nets.mlp import one_hot_float
from bcgail.nets.row_sums import row_sums_backward
from bcgail.nets.policy import TorchPolicy
from bcgail.rewards.gail import gradient_penalty
from tests.conftest import assert_snapshot_matches


def grids(n: int, size: int, seed: int = 0, steps: int = 6) -> torch.Tensor:
    """``n`` flat Key-Door grids a few random steps into their episodes (some agents
    have moved, some hold the key)."""
    env = KeyDoorVectorEnv(n, size)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, *_ = env.step(rng.integers(0, 6, n))
    return torch.from_numpy(obs.reshape(n, -1).astype(np.float32))


def lookup_one_hot(layer: EgoLookup, x: torch.Tensor) -> torch.Tensor:
    """The layer's input written out: one column per table row, counting how often each
    grid adds that row (the input the layer is linear in)."""
    rows = layer.indices(x)
    dense = torch.zeros(len(x), layer.table.shape[0])
    dense.index_put_((rows.grid, rows.flat), torch.ones(len(rows.flat)), accumulate=True)
    dense[torch.arange(len(x)), rows.position] += 1
    return dense


def test_the_lookup_is_a_linear_layer_over_the_egocentric_view() -> None:
    # The module docstring's claim: with empty as every cell's reference id and the
    # outside of the grid folded into a table of agent cells, any linear layer over the
    # one-hot egocentric view is a lookup table (the direction rows at 0). Build the
    # table from a random dense layer and compare the two on real grids.
    torch.manual_seed(0)
    size, categories, width = 7, 9, 5
    x = grids(40, size)
    view_h, view_w = egocentric_shape((size, size))
    outside = categories  # recentre's id for the view's cells beyond the grid
    dense = torch.randn(view_h * view_w, categories + 1, width)
    bias = torch.randn(width)
    expected = one_hot_float(recentre(x, (size, size), outside), categories + 1).flatten(1) \
        @ dense.reshape(-1, width) + bias

    layer = EgoLookup((size, size), categories, width)
    with torch.no_grad():
        layer.table[layer.direction_base:] = 0.0
        cells = dense[:, :categories] - dense[:, EMPTY:EMPTY + 1]  # empty's row is 0
        layer.table[:layer.position_base] = cells.reshape(-1, width)
        for cell in range(size * size):  # an empty grid with the agent on ``cell``
            empty = torch.zeros(1, size * size)
            empty[0, cell] = AGENT
            view = recentre(empty, (size, size), outside)[0]
            inside = view != outside
            base = dense[torch.arange(len(view)), torch.where(inside, EMPTY, outside)].sum(0)
            # the agent's own cell is non-empty: its row comes from the cell table
            layer.table[layer.position_base + cell] = base
        layer.bias.copy_(bias)
    torch.testing.assert_close(layer(x), expected, rtol=1e-5, atol=1e-4)


def test_the_lookup_does_not_move_with_the_agent_but_for_its_cell() -> None:
    # The same layout around the agent, anywhere on the grid: the same cell rows; only
    # the agent-cell row (which stands for the grid's border) differs.
    a = torch.zeros(10, 10)
    a[4, 4], a[4, 6], a[6, 5], a[2, 3] = AGENT, KEY, GOAL, WALL
    b = torch.roll(a, shifts=(1, 2), dims=(0, 1))
    layer = EgoLookup((10, 10), 9, 8)
    ra, rb = (layer.indices(g.reshape(1, -1)) for g in (a, b))
    assert torch.equal(ra.flat, rb.flat) and not torch.equal(ra.position, rb.position)
    # The four non-empty cells, the agent's among them, each by its offset and direction.
    assert len(ra.flat) == 8
    offsets, directions = ra.flat[0::2], ra.flat[1::2]
    assert bool((offsets < layer.position_base).all())
    assert bool((directions >= layer.direction_base).all())
    # The key (two cells right) and a key three cells right share their direction row.
    c = a.clone()
    c[4, 6], c[4, 7] = 0, KEY
    rc = layer.indices(c.reshape(1, -1))
    assert set(rc.flat[1::2].tolist()) == set(directions.tolist())
    assert set(rc.flat[0::2].tolist()) != set(offsets.tolist())


def test_the_lookups_gradient_is_the_dense_layers() -> None:
    torch.manual_seed(1)
    x = grids(33, 8, seed=3)
    layer = EgoLookup((8, 8), 9, 6)
    weights = torch.randn(33, 6)
    (layer(x) * weights).sum().backward()
    table = layer.table.detach().clone().requires_grad_(True)
    ((lookup_one_hot(layer, x) @ table + layer.bias.detach()) * weights).sum().backward()
    torch.testing.assert_close(layer.table.grad, table.grad)
    torch.testing.assert_close(layer.bias.grad, weights.sum(0))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_compiled_backward_adds_what_index_add_adds_to_the_bit(dtype) -> None:
    # row_sums' promise: the same additions in the same order as two index_add calls
    # (which the lookup used before), so runs learn exactly as they did.
    torch.manual_seed(2)
    layer = EgoLookup((12, 12), 9, 64)
    rows = layer.indices(grids(200, 12, seed=4))
    grad = torch.randn(200, 64, dtype=dtype)
    expected = torch.zeros(layer.table.shape, dtype=dtype)
    expected.index_add_(0, rows.flat, grad.index_select(0, rows.grid))
    expected.index_add_(0, rows.position, grad)
    got = row_sums_backward(grad, layer.table.shape[0], rows.flat, rows.grid, rows.position)
    assert got.dtype == dtype and torch.equal(got, expected)
    # Many grids share rows (every grid has walls), so the order of additions matters.
    assert len(torch.unique(rows.flat)) < len(rows.flat) // 2
    # A transposed (non-contiguous) output gradient reads the same numbers.
    t = grad.T.contiguous().T
    assert not t.is_contiguous()
    assert torch.equal(row_sums_backward(t, layer.table.shape[0], rows.flat, rows.grid,
                                         rows.position), expected)


def test_the_compiled_loops_work_where_numba_cannot_cache(monkeypatch) -> None:
    # A read-only install and home: Numba refuses cache=True with a RuntimeError, and the
    # loops are then compiled without a cache, giving the same numbers.
    import importlib

    import numba

    from bcgail.nets import kernels

    njit = numba.njit

    def refusing(*args, **kwargs):
        if kwargs.get("cache"):
            raise RuntimeError("cannot cache function 'add_rows': no locator available")
        return njit(*args, **kwargs)

    monkeypatch.setattr(numba, "njit", refusing)
    try:
        importlib.reload(kernels)
        got = row_sums_backward(torch.ones(2, 3), 4, torch.tensor([0, 3, 3]),
                                torch.tensor([0, 0, 1]), torch.tensor([1, 2]))
        x = np.array([[0.5, -2.0]], np.float32)
        kernels.tanh_into(x, x)
    finally:
        monkeypatch.undo()
        importlib.reload(kernels)
    assert got.tolist() == [[1.0] * 3, [1.0] * 3, [1.0] * 3, [2.0] * 3]
    np.testing.assert_allclose(x, np.tanh([[0.5, -2.0]]), rtol=1e-6)


def test_a_grid_with_nothing_in_it_adds_only_its_agent_cell_row() -> None:
    layer = EgoLookup((6, 6), 9, 4)
    x = torch.zeros(2, 36)
    x[1, 7] = GOAL  # no agent: read as standing on the first cell of the highest id
    rows = layer.indices(x)
    assert isinstance(rows, LookupRows)
    assert rows.position.tolist() == [layer.position_base, layer.position_base + 7]
    with torch.no_grad():
        torch.testing.assert_close(layer(x)[0], layer.table[layer.position_base] + layer.bias)


def assert_same_rows(a: LookupRows, b: LookupRows) -> None:
    for name in ("flat", "starts", "position", "grid", "counts"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
        # int64: what embedding_bag and the compiled loops index with.
        assert getattr(a, name).dtype == getattr(b, name).dtype == torch.int64, name


def test_rows_are_int64_and_an_empty_batch_has_none() -> None:
    layer = EgoLookup((8, 8), 9, 4)
    rows = layer.indices(grids(5, 8))
    assert_same_rows(rows, rows)
    # Entries grid after grid: each grid's run starts where the last one's ended.
    assert rows.starts.tolist() == (rows.counts.cumsum(0) - rows.counts).tolist()
    assert rows.grid.tolist() == np.repeat(np.arange(5), rows.counts.numpy()).tolist()
    empty = layer.indices(torch.zeros(0, 64))
    assert [len(getattr(empty, k)) for k in ("flat", "starts", "position", "counts")] == [0] * 4


def test_indexed_grids_pick_exactly_the_rows_the_lookup_finds() -> None:
    layer = EgoLookup((8, 8), 9, 4)
    x = torch.cat([grids(40, 8), torch.arange(40.0)[:, None]], dim=1)  # one extra column
    indexed = IndexedGrids.of(x, layer)
    idx = torch.tensor([7, 3, 3, 39, 0, 21])  # repeats and any order, as minibatches draw
    part = indexed[idx]
    assert isinstance(part, IndexedGrids) and len(part) == 6 and part.shape == (6, 65)
    assert_same_rows(part.rows, layer.indices(x[idx, :64]))
    assert torch.equal(part.ids, x[idx]) and torch.equal(part[:, 64:], x[idx, 64:])
    # A slice, and a selection of a selection.
    assert_same_rows(indexed[::5].rows, layer.indices(x[::5, :64]))
    again = part[torch.tensor([5, 0])]
    assert_same_rows(again.rows, layer.indices(x[torch.tensor([21, 7]), :64]))
    assert torch.equal(again.ids, x[torch.tensor([21, 7])])
    assert len(indexed[torch.tensor([], dtype=torch.long)].rows.flat) == 0
    # Negative indices count from the end; one outside the batch is refused.
    assert_same_rows(indexed[torch.tensor([-1, 3])].rows, layer.indices(x[[39, 3], :64]))
    for bad in (40, -41):
        with pytest.raises(IndexError, match="out of range"):
            indexed[torch.tensor([0, bad])]
    with torch.no_grad():
        assert torch.equal(layer(part), layer(x[idx, :64]))
    with pytest.raises(ValueError, match="indexed for"):
        EgoLookup((6, 6), 9, 4).rows_of(IndexedGrids.of(grids(2, 6), EgoLookup((6, 6), 10, 4)))


def test_bc_term_keeps_one_indexing_of_the_demos_per_policy() -> None:
    env = KeyDoorVectorEnv(1, 8)
    agent = Agent.for_spaces(env.single_observation_space, env.single_action_space,
                             encoder="ego-mlp")
    obs = grids(30, 8).numpy()
    inputs = ExpertInputs(obs)
    first = inputs.for_policy(agent.policy)
    assert isinstance(first, IndexedGrids) and inputs.for_policy(agent.policy) is first
    term = BCTerm(inputs, np.zeros(30, np.int64), 0.5, 8, torch.Generator().manual_seed(0))
    plain = BCTerm(obs, np.zeros(30, np.int64), 0.5, 8, torch.Generator().manual_seed(0))
    assert torch.equal(term(agent.policy), plain(agent.policy))  # the same draw, same loss


def test_the_lookup_critics_penalty_is_the_dense_penalty() -> None:
    # Rows of ids cannot be mixed, but the first layer is linear in its one-hot input:
    # the penalty computed after the lookup equals autograd's on the written-out input.
    torch.manual_seed(2)
    net = EgoLookupPairNet((8, 8), 9, 6, 16)
    x = grids(48, 8, seed=5)
    actions = torch.nn.functional.one_hot(torch.randint(0, 6, (48,)), 6).float()
    e, p = torch.cat([x, actions], 1), torch.cat([x.flip(0), actions.flip(0)], 1)
    u = torch.rand(48, 1)
    ours = net.gradient_penalty(e, p, u)

    d_e, d_p = lookup_one_hot(net.lookup, x), lookup_one_hot(net.lookup, x.flip(0))
    mix = torch.cat([u * d_e + (1 - u) * d_p, u * actions + (1 - u) * actions.flip(0)], 1)
    mix.requires_grad_(True)
    width = d_e.shape[1]
    pre = mix[:, :width] @ net.lookup.table + net.lookup.bias
    out = (net.rest(torch.tanh(pre)) * mix[:, width:]).sum()
    (grad,) = torch.autograd.grad(out, mix, create_graph=True)
    torch.testing.assert_close(ours, ((grad.norm(dim=1) - 1) ** 2).mean())
    # The critic starts as an orthogonal dense layer would: a penalty of order 1, not
    # the thousands of rows' worth a unit-variance table would give.
    assert 0.0 < float(ours.detach()) < 2.0
    # And the one-call form gives the same logits and penalty as the separate calls.
    generator = torch.Generator().manual_seed(7)
    u2 = torch.rand(48, 1, generator=torch.Generator().manual_seed(7))
    d_e2, d_p2, penalty = net.logits_and_penalty(e, p, u2)
    torch.testing.assert_close(d_e2, net(e))
    torch.testing.assert_close(d_p2, net(p))
    torch.testing.assert_close(penalty, gradient_penalty(net, e, p, generator))


def test_ego_mlp_agent_snapshot_evaluate_and_save_load(tmp_path) -> None:
    env = KeyDoorVectorEnv(1, 8)
    agent = Agent.for_spaces(env.single_observation_space, env.single_action_space,
                             encoder="ego-mlp")
    x = grids(20, 8, seed=4)
    snap, _, _ = assert_snapshot_matches(agent, x.numpy())
    assert isinstance(snap, TorchPolicy)
    actions = torch.randint(0, 6, (20,))
    logp, entropy, value = agent.policy.evaluate(x, actions)
    logp2, entropy2 = agent.policy.log_prob_entropy(x, actions)
    torch.testing.assert_close(logp, logp2)
    torch.testing.assert_close(entropy, entropy2)
    torch.testing.assert_close(value, agent.policy.value(x))
    # Separate encoders for the policy and the value, as with the convolutions.
    assert agent.policy.encode is not agent.policy.value_encode
    agent.save(tmp_path / "policy.pt")
    restored = Agent.load(tmp_path / "policy.pt")
    assert restored.policy.encoder == "ego-mlp"
    with torch.no_grad():
        torch.testing.assert_close(restored.policy.value(x), agent.policy.value(x))


def test_ego_mlp_runs_pick_the_lookup_critic_and_refuse_what_it_cannot_do() -> None:
    from bcgail.algos.registry import method_for
    from bcgail.rewards.log_d import LogDReward
    from bcgail.pipeline.training import make_reward_model, prepare

    env = KeyDoorVectorEnv(1, 8)
    spaces = env.single_observation_space, env.single_action_space
    critic = make_reward_model(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail",
                                                   encoder="ego-mlp"),
                               method_for("gail"), *spaces, torch.Generator().manual_seed(0))
    assert isinstance(critic, LogDReward) and isinstance(critic.net, EgoLookupPairNet)
    with pytest.raises(UserError, match="ego-mlp critic takes"):
        prepare(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail", encoder="ego-mlp",
                                    critic="wasserstein"), None)
    with pytest.raises(UserError, match="not a Key-Door env"):
        prepare(TrainConfig(algo="gail", env="Pendulum-v1", encoder="ego-mlp"), None)
