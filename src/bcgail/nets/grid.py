"""Convolutional encoders for grids of object ids (the Key-Door observation).

An MLP over the flat one-hot grid has to learn every layout's cells separately. A small
convolution is translation-equivariant, so "key to my left" means the same thing anywhere
on the grid. Cloned from 180 of the 8x8 A* demos (``benchmarks/keydoor_encoders.py``),
the MLP predicts the expert's action on unseen layouts 53 % of the time and the 8-channel,
2-layer encoder below 80 %; 16 channels gained 2 points of accuracy for twice the cost.

The convolution's features are still flattened by cell, so what follows them has to learn
"the key is two cells left of the agent" for every cell the agent can stand on. The
egocentric encoder (``encoder="ego"``) first shifts the grid so that the agent's cell is
the centre of a ``(2H - 1, 2W - 1)`` view (cells beyond the grid take an extra "outside"
id, so nothing is lost): the same relative layout then gives the same features wherever
it lies.
"""

from __future__ import annotations

from functools import cache

import torch
from torch import nn

from bcgail.envs.keydoor.env import AGENT, AGENT_ON_KEY, AGENT_WITH_KEY
from bcgail.nets.mlp import mlp, one_hot_float

CHANNELS = 8
LAYERS = 2
# The critic is retrained every iteration with a gradient penalty (a double backward
# through the convolution), which made a 2-layer critic cost more than the whole policy
# update; it only has to tell expert pairs from the current policy's, so it gets less.
CRITIC_CHANNELS = 8
CRITIC_LAYERS = 1
# The ids that mark the cell an egocentric view is centred on: the Key-Door agent (alone,
# with the key, or standing on it); every Key-Door grid shows exactly one of them.
AGENT_IDS = (AGENT, AGENT_WITH_KEY, AGENT_ON_KEY)


def egocentric_shape(shape: tuple[int, int]) -> tuple[int, int]:
    """The ``(2H - 1, 2W - 1)`` view that holds an ``(H, W)`` grid around any of its cells."""
    return 2 * shape[0] - 1, 2 * shape[1] - 1


def recentre(ids: torch.Tensor, shape: tuple[int, int], outside: int) -> torch.Tensor:
    """Flat ids ``(batch, H * W)`` -> flat ids of the egocentric view ``(batch, (2H - 1) *
    (2W - 1))``: the grid shifted so that its agent cell (:data:`AGENT_IDS`) is the centre,
    the view's cells beyond the grid set to ``outside``. A grid without an agent cell is
    centred on its first cell."""
    ids = ids.long()
    is_agent = torch.isin(ids, _agent_ids())
    where = is_agent.to(torch.uint8).argmax(dim=1)  # the first agent cell
    source, inside = _view_table(shape)
    view = torch.gather(ids, 1, source[where])
    return torch.where(inside[where], view, outside)


@cache
def _agent_ids() -> torch.Tensor:
    return torch.tensor(AGENT_IDS)


@cache
def _view_table(shape: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    # Built once per grid size (the rollout re-centres a grid at every env step): for an
    # agent on each cell, the grid cell every view cell shows, and whether it is inside.
    h, w = shape
    agent = torch.arange(h * w)
    rows = (agent // w)[:, None] + torch.arange(2 * h - 1) - (h - 1)  # (H * W, 2H - 1)
    cols = (agent % w)[:, None] + torch.arange(2 * w - 1) - (w - 1)  # (H * W, 2W - 1)
    inside = ((rows >= 0) & (rows < h))[:, :, None] & ((cols >= 0) & (cols < w))[:, None, :]
    source = rows.clamp(0, h - 1)[:, :, None] * w + cols.clamp(0, w - 1)[:, None, :]
    return source.flatten(1), inside.flatten(1)


class GridConv(nn.Module):
    """Flat ids ``(batch, H * W)`` -> one-hot channels -> 3x3 convolutions -> flat features.

    Args:
        shape: the grid's ``(H, W)``.
        categories: number of object ids.
        channels: channels of each convolution.
        layers: number of convolutions (padding keeps the grid's size).
        egocentric: read the grid through :func:`recentre` first (the view is then the
            grid's :func:`egocentric_shape` with one more id, "outside").
    """

    def __init__(self, shape: tuple[int, int], categories: int, channels: int = CHANNELS,
                 layers: int = LAYERS, egocentric: bool = False) -> None:
        super().__init__()
        self.grid_shape = (int(shape[0]), int(shape[1]))
        self.egocentric = egocentric
        # What the convolutions read: the grid itself, or the egocentric view of it.
        self.shape = egocentric_shape(self.grid_shape) if egocentric else self.grid_shape
        self.categories = categories + 1 if egocentric else categories
        convs: list[nn.Module] = []
        c_in = self.categories
        for _ in range(layers):
            conv = nn.Conv2d(c_in, channels, 3, padding=1)
            nn.init.orthogonal_(conv.weight, gain=2 ** 0.5)
            nn.init.zeros_(conv.bias)
            convs += [conv, nn.ReLU()]
            c_in = channels
        self.convs = nn.Sequential(*convs)
        self.out_dim = channels * self.shape[0] * self.shape[1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self._convolve(one_hot_float(self.view(x), self.categories))

    def view(self, x: torch.Tensor) -> torch.Tensor:
        """The flat ids the convolutions read: ``x`` itself, or its egocentric view."""
        return recentre(x, self.grid_shape, self.categories - 1) if self.egocentric else x

    def from_one_hot(self, x: torch.Tensor) -> torch.Tensor:
        """The same encoder applied to an already one-hot (or mixed) grid
        ``(batch, H * W * categories)``, cell-major as :func:`one_hot` flattens it (not
        for an egocentric encoder: a mix of two grids has no one agent cell)."""
        if self.egocentric:
            raise ValueError("an egocentric encoder reads object ids, not one-hot grids")
        return self._convolve(x)

    def _convolve(self, x: torch.Tensor) -> torch.Tensor:
        grid = x.reshape(-1, *self.shape, self.categories).permute(0, 3, 1, 2)
        return self.convs(grid).flatten(1)


class ActionHead(nn.Module):
    """``d(s, a) = body(s) . a``: one output per discrete action, read off by the one-hot
    action (``--set disc_action_input=head``).

    Concatenated to 500-odd state features, a one-hot action is a small part of the
    critic's input, and a critic trained on the grid world learned to score states and
    hardly actions (on the expert's states its values varied about 10x more across states
    than across actions). Here every action has its own output, so the critic compares
    actions in the same state directly. The result is linear in the action part of the
    row, so the gradient penalty's mixes of expert and policy rows (mixed one-hots) still
    give a well-defined value: the mix of the two actions' outputs.
    """

    def __init__(self, body: nn.Module, state_dim: int) -> None:
        super().__init__()
        self.body, self.state_dim = body, state_dim

    def scores(self, x: torch.Tensor) -> torch.Tensor:
        """``(batch, act_dim)``: the value of every action in each row's state."""
        return self.body(x[:, :self.state_dim])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (self.scores(x) * x[:, self.state_dim:]).sum(dim=1, keepdim=True)


class StateOnly(nn.Module):
    """``d(s, a) = body(s)``: a critic that ignores the action part of its input rows
    (``--set disc_action_input=none``).

    Retrained against each rollout, a critic that reads actions lowers whatever action
    the policy takes in states the expert never visited, which pushes the policy back
    towards uniform actions there. A critic of the state alone can only score where the
    policy is; an action changes the policy's return through the states it leads to.
    The rows keep their action columns, so the gradient penalty's mixes work unchanged
    (the gradient is 0 there).
    """

    def __init__(self, body: nn.Module, state_dim: int) -> None:
        super().__init__()
        self.body, self.state_dim = body, state_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x[:, :self.state_dim])


class GridPairNet(nn.Module):
    """A critic ``d(s, a)`` over a one-hot grid state and an action, as one flat input.

    It reads the same ``[one-hot state, action]`` rows as the MLP discriminator, so the
    gradient penalty's mixes of expert and policy rows work unchanged: the state part
    goes through a :class:`GridConv`, the action joins after it (``action_head=False``),
    or picks one of ``act_dim`` outputs (``action_head=True``, see :class:`ActionHead`),
    or is ignored (``state_only=True``, see :class:`StateOnly`).
    """

    def __init__(self, shape: tuple[int, int], categories: int, act_dim: int,
                 hidden: int, action_head: bool = False, state_only: bool = False) -> None:
        super().__init__()
        if action_head and state_only:
            raise ValueError("a critic reads the action by a head or not at all, not both")
        self.encoder = GridConv(shape, categories, CRITIC_CHANNELS, CRITIC_LAYERS)
        self.state_dim = shape[0] * shape[1] * categories
        self.action_head, self.state_only = action_head, state_only
        if action_head:
            self.head = mlp([self.encoder.out_dim, hidden, hidden, act_dim])
        elif state_only:
            self.head = mlp([self.encoder.out_dim, hidden, hidden, 1])
        else:
            self.head = mlp([self.encoder.out_dim + act_dim, hidden, hidden, 1])

    def scores(self, x: torch.Tensor) -> torch.Tensor:
        """``(batch, act_dim)``: every action's value in each row's state (``action_head``
        only)."""
        assert self.action_head, "scores need action_head=True"
        return self.head(self.encoder.from_one_hot(x[:, :self.state_dim]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.action_head:
            return (self.scores(x) * x[:, self.state_dim:]).sum(dim=1, keepdim=True)
        features = self.encoder.from_one_hot(x[:, :self.state_dim])
        if self.state_only:
            return self.head(features)
        return self.head(torch.cat([features, x[:, self.state_dim:]], dim=1))


class PairedGridConv:
    """Two :class:`GridConv` encoders of the same shape evaluated as one convolution.

    The policy and the value net read the same grid through separate encoders. Stacking
    their first layers' filters (one convolution with twice the output channels) and
    running the later layers as a two-group convolution gives exactly both encoders'
    features in one call per layer instead of two: a rollout evaluates both at every env
    step, where the per-call overhead dominates (about 1.5x faster at 64-512 rows). The
    weights are copied when this is built (for frozen rollout snapshots), not tracked.
    """

    def __init__(self, a: GridConv, b: GridConv) -> None:
        convs_a = [m for m in a.convs if isinstance(m, nn.Conv2d)]
        convs_b = [m for m in b.convs if isinstance(m, nn.Conv2d)]
        if (a.shape != b.shape or a.categories != b.categories or len(convs_a) != len(convs_b)
                or a.egocentric != b.egocentric):
            raise ValueError("PairedGridConv needs two encoders of the same grid and depth")
        self.shape, self.categories = a.shape, a.categories
        self.view = a.view  # the same for both: the grid, or its egocentric view
        self.channels = convs_a[0].out_channels
        self.layers = [(torch.cat([ca.weight, cb.weight]).detach().clone(),
                        torch.cat([ca.bias, cb.bias]).detach().clone())
                       for ca, cb in zip(convs_a, convs_b)]

    @torch.no_grad()
    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Flat ids ``(batch, H * W)`` -> (features of ``a``, features of ``b``)."""
        grid = one_hot_float(self.view(x), self.categories)
        h = grid.reshape(-1, *self.shape, self.categories).permute(0, 3, 1, 2)
        for k, (weight, bias) in enumerate(self.layers):
            # The first layer reads the shared grid; later ones each encoder's own channels.
            h = nn.functional.conv2d(h, weight, bias, padding=1, groups=1 if k == 0 else 2)
            h = torch.relu(h)
        c = self.channels
        return h[:, :c].flatten(1), h[:, c:].flatten(1)
