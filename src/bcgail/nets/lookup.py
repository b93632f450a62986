"""An egocentric first layer for grids of object ids, computed by table lookup
(``encoder="ego-mlp"``).

A linear layer over the one-hot egocentric view (the grid re-centred on the agent, see
:mod:`bcgail.nets.grid`) is a sum, over the view's cells, of one weight row per (cell, id).
Two facts make that sum cheap on the Key-Door grid:

- Choosing one id per cell as the reference (its row is 0, the difference absorbed by the
  other rows and the bias) changes the parametrisation, not what the layer can compute.
  With "empty" as the reference, only the non-empty cells (the wall, the door, the key,
  the goal and the agent: ``N + 3`` of the ``N * N`` at most) contribute a row.
- The view's cells beyond the grid depend only on where the agent stands, so their rows'
  sum is any function of the agent's cell: one more table, indexed by it.

So the layer is ``b + P[agent cell] + sum over non-empty cells c of E[offset(c), id(c)]``,
``offset`` being the cell's place relative to the agent: whatever a linear layer over the
one-hot egocentric view can compute. One more table makes it generalise as the
convolution did: each non-empty cell also adds ``D[direction(c), id(c)]``, the direction
being which of the 9 (row sign, column sign) sectors around the agent the cell lies in, so
"the key is up and to my left" is learned once for every distance. Cloned from 180 of the
8x8 demonstrations (``benchmarks/keydoor_encoders.py``), the policy predicts the expert's
action on unseen layouts 96.9 % of the time with ``D`` and 92.4 % without (the ``ego``
convolution: 97.6 %), and it costs ``2 (N + 3) + 1`` row lookups per grid instead of a
convolution over ``(2N - 1)^2`` cells, where a 12x12 bc-gail iteration spent 95 % of its
time.

Read as a linear layer over its own input (one-hot agent cell, counts of (offset, id) and
of (direction, id)), its input gradient is ``W g`` for the gradient ``g`` at its output,
so ``||W g||^2 = g' (W' W) g``: the gradient penalty of a critic built on it needs only
the ``width x width`` Gram matrix of the table (:meth:`EgoLookup.gram`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.autograd.function import once_differentiable

from bcgail.envs.keydoor.env import EMPTY, OBJECTS
from bcgail.nets import fast_tanh
from bcgail.nets.grid import AGENT_IDS
from bcgail.nets.mlp import mlp
from bcgail.nets.row_sums import row_sums_backward

# EgoLookup finds the agent's cell as the grid's highest id.
assert set(AGENT_IDS) == set(range(min(AGENT_IDS), len(OBJECTS))), "agent ids must be highest"


@cache
def _frame_places(shape: tuple[int, int], categories: int) -> tuple[np.ndarray, np.ndarray]:
    # (H * W,) each: every cell's place in the (2H - 1, 2W - 1) offset frame, times the
    # number of ids (a row's (offset, id) index is offset * categories + id), and the same
    # shifted by the frame's centre: a cell's offset index from the agent is its centred
    # place - the agent's place. Built once per size, as every step's grids are encoded.
    h, w = shape
    cell = np.arange(h * w, dtype=np.int32)
    place = ((cell // w) * (2 * w - 1) + cell % w) * categories
    centre = ((h - 1) * (2 * w - 1) + (w - 1)) * categories
    return place, place + centre


@cache
def _direction_table(shape: tuple[int, int]) -> np.ndarray:
    # (agent cell, cell) -> which of the 9 directions (row and column signs) the cell lies
    # in from the agent.
    h, w = shape
    cell = np.arange(h * w)
    dr = np.sign((cell // w)[None, :] - (cell // w)[:, None]) + 1
    dc = np.sign((cell % w)[None, :] - (cell % w)[:, None]) + 1
    return (dr * 3 + dc).astype(np.int32)


@dataclass
class LookupRows:
    """The table rows a batch of grids adds up, as :meth:`EgoLookup.indices` finds them:
    ``flat`` two rows per non-empty cell ((offset, id), then (direction, id)), grid after
    grid, ``starts`` each grid's first place in ``flat`` (``embedding_bag``'s offsets),
    ``position`` each grid's agent-cell row."""

    flat: torch.Tensor
    starts: torch.Tensor
    position: torch.Tensor
    grid: torch.Tensor  # the grid each entry of ``flat`` belongs to
    counts: torch.Tensor  # each grid's number of entries in ``flat``

    def select(self, idx: torch.Tensor) -> LookupRows:
        """The rows of the grids ``idx`` (a 1-D index tensor), in that order: exactly
        what :meth:`EgoLookup.indices` finds for those grids, picked out of these."""
        from bcgail.nets import kernels  # Numba, imported on first use

        i, n = idx.numpy().astype(np.int64, copy=False), len(self.counts)
        # The compiled loop checks no bounds: an index outside the batch fails here, as
        # indexing would, and a negative one counts from the end, as in indexing.
        if len(i) and (i.min() < -n or i.max() >= n):
            raise IndexError(f"grid index out of range for a batch of {n} grids")
        if len(i) and i.min() < 0:
            i = np.where(i < 0, i + n, i)
        flat, starts, position, grid, counts = kernels.select_rows(
            i, self.flat.numpy(), self.starts.numpy(), self.counts.numpy(),
            self.position.numpy())
        return LookupRows(torch.from_numpy(flat), torch.from_numpy(starts),
                          torch.from_numpy(position), torch.from_numpy(grid),
                          torch.from_numpy(counts))


class IndexedGrids:
    """A batch of rows of flat ids (``(batch, columns)``, the first ``H * W`` columns a
    grid, any further ones passed through) with their :class:`LookupRows` found once.

    The learners index the same rollout and the same expert demonstrations minibatch
    after minibatch; the rows of a minibatch are then picked out of the whole batch's
    (:meth:`LookupRows.select`) instead of found again from its ids (about 7x cheaper at
    512 12x12 grids, 61 against 422 µs on a 2-core AMD EPYC box, both in NumPy).
    Indexing by rows (``x[idx]``, an index tensor or a slice) gives an
    :class:`IndexedGrids` of those rows; indexing by ``(rows, columns)`` gives the plain
    tensor of ids.
    """

    def __init__(self, ids: torch.Tensor, rows: LookupRows, key: tuple,
                 picked: torch.Tensor | None = None) -> None:
        # The ids are ``ids[picked]`` (all of ``ids`` when None), gathered only when read:
        # the lookups need the rows alone, and a critic only the columns after the grid.
        self._ids, self._picked = ids, picked
        self.rows, self.key = rows, key

    @classmethod
    def of(cls, x: torch.Tensor, lookup: EgoLookup) -> IndexedGrids:
        """``x`` with the rows ``lookup`` reads from its first ``H * W`` columns."""
        return cls(x, lookup.indices(x[:, :lookup.cells]), lookup.rows_key)

    @property
    def ids(self) -> torch.Tensor:
        """The rows of ids themselves."""
        return self._ids if self._picked is None else self._ids[self._picked]

    @property
    def shape(self) -> torch.Size:
        return torch.Size((len(self), self._ids.shape[1]))

    def __len__(self) -> int:
        return int((self._ids if self._picked is None else self._picked).shape[0])

    def __getitem__(self, key: torch.Tensor | slice | tuple) -> IndexedGrids | torch.Tensor:
        if isinstance(key, tuple):  # (rows, columns): the ids; the columns picked first
            rows, cols = key
            part = self._ids[:, cols]
            return (part if self._picked is None else part[self._picked])[rows]
        if isinstance(key, slice):
            key = torch.arange(len(self))[key]
        picked = key if self._picked is None else self._picked[key]
        return IndexedGrids(self._ids, self.rows.select(key), self.key, picked)


class _LookupSum(torch.autograd.Function):
    """``table`` rows summed per grid: ``embedding_bag`` forward, and a compiled backward
    (:mod:`bcgail.nets.row_sums`), cheaper than ``embedding_bag``'s own and than
    ``index_add`` (the backward was the largest single cost of a bc-gail minibatch)."""

    @staticmethod
    def forward(ctx, table: torch.Tensor, rows: LookupRows) -> torch.Tensor:  # type: ignore[override]
        ctx.rows, ctx.table_rows = rows, table.shape[0]
        # One bag per grid (its non-empty cells; a grid of empty cells has an empty bag,
        # which sums to 0), plus the row of the agent's cell.
        bags = F.embedding_bag(rows.flat, table, rows.starts, mode="sum")
        return bags + F.embedding(rows.position, table)

    @staticmethod
    @once_differentiable  # the gradient penalty differentiates the layers above it only
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:  # type: ignore[override]
        rows: LookupRows = ctx.rows
        return row_sums_backward(grad, ctx.table_rows, rows.flat, rows.grid, rows.position), None


class EgoLookup(nn.Module):
    """Flat ids ``(batch, H * W)`` (floats or ints) -> ``(batch, width)``: a linear layer
    over the egocentric view, by lookup (module docstring).

    Args:
        shape: the grid's ``(H, W)``.
        categories: number of object ids (``EMPTY``, 0, is the reference id).
        width: output features.
        orthogonal_gain: None starts the table normal, so that one grid's rows add up
            to a variance near 2 (the policy's and value's); a gain starts it
            orthogonal, as a dense layer over the lookup's one-hot input would
            (``W' W = gain^2 I``): a critic's gradient penalty then starts where a
            dense critic's does.

    A grid without an agent cell is read as if the agent stood on the first cell of its
    highest id.
    """

    def __init__(self, shape: tuple[int, int], categories: int, width: int,
                 orthogonal_gain: float | None = None) -> None:
        super().__init__()
        self.grid_shape = (int(shape[0]), int(shape[1]))
        self.categories = categories
        h, w = self.grid_shape
        self.cells = h * w
        self.offsets = (2 * h - 1) * (2 * w - 1)
        # Rows: (offset, id) for every offset and id, one per agent cell, then (direction,
        # id) for the 9 directions.
        self.position_base = self.offsets * categories
        self.direction_base = self.position_base + self.cells
        self.table = nn.Parameter(torch.empty(self.direction_base + 9 * categories, width))
        self.bias = nn.Parameter(torch.zeros(width))
        if orthogonal_gain is None:
            # About 2N + 7 rows add up per grid: their sum starts at a variance near 2.
            nn.init.normal_(self.table, std=(h + 4) ** -0.5)
        else:
            nn.init.orthogonal_(self.table, gain=orthogonal_gain)

    def indices(self, x: torch.Tensor) -> LookupRows:
        """The table rows each grid of ``x`` adds up (:class:`LookupRows`)."""
        from bcgail.nets import kernels  # Numba, imported on first use

        # One compiled pass per grid: it runs at every env step and for every batch, and
        # the dozen NumPy array ops it replaced cost more in calls than in work (24
        # against 92 µs for the 64 grids of an env step). int32 ids: half the bytes.
        ids = x.detach().numpy().astype(np.int32)
        place, centred = _frame_places(self.grid_shape, self.categories)
        flat, starts, position, grid, counts = kernels.lookup_indices(
            ids, place, centred, _direction_table(self.grid_shape), self.categories,
            self.position_base, self.direction_base, EMPTY)
        return LookupRows(torch.from_numpy(flat), torch.from_numpy(starts),
                          torch.from_numpy(position), torch.from_numpy(grid),
                          torch.from_numpy(counts))

    @property
    def rows_key(self) -> tuple:
        """What :meth:`indices` depends on: lookups of equal keys read the same rows."""
        return (self.grid_shape, self.categories)

    def rows_of(self, x: torch.Tensor | IndexedGrids) -> LookupRows:
        """The rows of ``x``: found once already for :class:`IndexedGrids` (of this
        lookup's grids), else by :meth:`indices`."""
        if isinstance(x, IndexedGrids):
            if x.key != self.rows_key:
                raise ValueError(f"grids indexed for {x.key}, read by a lookup of "
                                 f"{self.rows_key}")
            return x.rows
        return self.indices(x)

    def forward(self, x: torch.Tensor | IndexedGrids) -> torch.Tensor:
        return self.from_indices(self.rows_of(x))

    def from_indices(self, rows: LookupRows) -> torch.Tensor:
        """The layer's output from :meth:`indices`' rows."""
        return _LookupSum.apply(self.table, rows) + self.bias

    def gram(self) -> torch.Tensor:
        """``W' W`` over the table (``(width, width)``): ``g' gram g`` is the squared
        norm of the layer's input gradient for an output gradient ``g``."""
        return _Gram.apply(self.table)


class _Gram(torch.autograd.Function):
    """``W' W``, with its gradient ``W (dG + dG')`` taken as one product, where autograd
    takes two (about 0.5 ms each for the 4,986 x 64 table of a 12x12 grid, in every
    critic step)."""

    @staticmethod
    def forward(ctx, table: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        ctx.save_for_backward(table)
        return table.t().mm(table)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        (table,) = ctx.saved_tensors
        return table.mm(grad + grad.t())


class EgoFeatures(nn.Module):
    """``tanh(EgoLookup(ids))``: the first hidden layer of an MLP over the egocentric
    view (``encoder="ego-mlp"``); ``out_dim`` features.

    Args:
        shape, categories: the grid's, as :class:`EgoLookup`.
        width: the layer's width.
    """

    def __init__(self, shape: tuple[int, int], categories: int, width: int) -> None:
        super().__init__()
        self.lookup = EgoLookup(shape, categories, width)
        self.out_dim = width

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.lookup(x))

    def from_indices(self, rows: LookupRows) -> torch.Tensor:
        """The features from :meth:`EgoLookup.indices`' rows (the same for every
        encoder of one grid shape, so a rollout computes them once for two encoders)."""
        return torch.tanh(self.lookup.from_indices(rows))


class EgoLookupPairNet(nn.Module):
    """A GAIL critic ``d(s, a) = body(s)[a]`` over rows ``[ids (H * W), one-hot action]``
    with an :class:`EgoLookup` first layer, and its own gradient penalty.

    The usual penalty mixes expert and policy input rows; mixing ids means nothing, but
    the first layer is linear in its one-hot input, so the mix's first-layer output is the
    mix of the two rows' outputs, and the input gradient's norm comes from
    :meth:`EgoLookup.gram` (module docstring). The action part is linear too: its gradient
    is the row of every action's value. So :meth:`gradient_penalty` is the penalty of the
    same net read as a dense MLP over [one-hot lookup input, one-hot action].
    """

    def __init__(self, shape: tuple[int, int], categories: int, act_dim: int,
                 hidden: int) -> None:
        super().__init__()
        self.lookup = EgoLookup(shape, categories, hidden, orthogonal_gain=2 ** 0.5)
        # The compiled tanh (:mod:`bcgail.nets.fast_tanh`) in every layer: a critic step
        # runs six on 256 x 64 batches and differentiates the penalty's two twice.
        self.rest = mlp([hidden, hidden, act_dim], activation=fast_tanh.Tanh)
        self.state_dim = self.lookup.cells

    def _split(self, x: torch.Tensor | IndexedGrids) -> tuple[torch.Tensor, torch.Tensor]:
        if isinstance(x, IndexedGrids):
            return self.lookup(x), x[:, self.state_dim:]
        return self.lookup(x[:, :self.state_dim]), x[:, self.state_dim:]

    def _logits(self, pre: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        # d(s, a) from the lookup's output for s and the (one-hot or mixed) action row.
        return (self.rest(fast_tanh.tanh(pre)) * actions).sum(dim=1, keepdim=True)

    def scores(self, x: torch.Tensor) -> torch.Tensor:
        """``(batch, act_dim)``: every action's value in each row's state."""
        return self.rest(fast_tanh.tanh(self._split(x)[0]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self._logits(*self._split(x))

    def logits_and_penalty(self, expert: torch.Tensor, policy: torch.Tensor,
                           u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(d(e), d(p), penalty)``, what ``self(e)``, ``self(p)`` and
        :meth:`gradient_penalty` give, with each side's lookup done once."""
        pre_e, a_e = self._split(expert)
        pre_p, a_p = self._split(policy)
        return (self._logits(pre_e, a_e), self._logits(pre_p, a_p),
                self._penalty(pre_e, a_e, pre_p, a_p, u))

    def gradient_penalty(self, expert: torch.Tensor, policy: torch.Tensor,
                         u: torch.Tensor) -> torch.Tensor:
        """``mean((||grad_x d(x_mix)|| - 1)^2)`` at ``x_mix = u e + (1 - u) p``, ``u``
        ``(batch, 1)``, with ``x`` the one-hot input the first layer is linear in."""
        return self._penalty(*self._split(expert), *self._split(policy), u)

    def _penalty(self, pre_e: torch.Tensor, a_e: torch.Tensor, pre_p: torch.Tensor,
                 a_p: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        pre = u * pre_e + (1 - u) * pre_p
        scores = self.rest(fast_tanh.tanh(pre))
        actions = u * a_e + (1 - u) * a_p
        (g,) = torch.autograd.grad((scores * actions).sum(), pre, create_graph=True)
        state_sq = ((g @ self.lookup.gram()) * g).sum(dim=1)
        norm = (state_sq + (scores ** 2).sum(dim=1)).clamp_min(1e-12).sqrt()
        return ((norm - 1) ** 2).mean()
