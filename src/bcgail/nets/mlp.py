"""Plain MLPs with orthogonal initialisation."""

from __future__ import annotations

import math

import torch
from torch import nn


def mlp(sizes: list[int], activation: type[nn.Module] = nn.Tanh, out_gain: float = 1.0,
        hidden_gain: float = math.sqrt(2)) -> nn.Sequential:
    """An MLP ``sizes[0] -> ... -> sizes[-1]`` with ``activation`` between linear layers.

    Hidden layers are orthogonally initialised with ``hidden_gain``, the output layer with
    ``out_gain``; biases start at zero.
    """
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, gain=out_gain if last else hidden_gain)
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(activation())
    return nn.Sequential(*layers)


def numpy_layers(net: nn.Sequential) -> list[tuple[object, object]]:
    """The (weight^T, bias) pairs of a tanh MLP as float32 NumPy arrays.

    Rollouts evaluate the policy once per env step on a batch of a few rows; at these
    sizes NumPy is several times cheaper per call than torch.
    """
    out = []
    for layer in net:
        if isinstance(layer, nn.Linear):
            w = layer.weight.detach().cpu().numpy().T.astype("float32").copy()
            b = layer.bias.detach().cpu().numpy().astype("float32").copy()
            out.append((w, b))
    return out


def numpy_forward(layers: list[tuple[object, object]], x):  # type: ignore[no-untyped-def]
    """Forward pass of :func:`numpy_layers` output with tanh between layers."""
    import numpy as np

    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            x = np.tanh(x)
    return x


class OneHot(nn.Module):
    """Integer ids ``(batch, cells)`` (as floats or ints) to one-hot ``(batch, cells * k)``.

    The first layer of nets over grids of object ids (the Key-Door observation).
    """

    def __init__(self, categories: int) -> None:
        super().__init__()
        self.categories = categories

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.one_hot(x.long(), self.categories).flatten(1).float()


def one_hot_numpy(x, categories: int):  # type: ignore[no-untyped-def]
    """NumPy twin of :class:`OneHot`: ``(batch, cells)`` ids to float32 one-hot rows."""
    import numpy as np

    ids = np.asarray(x).astype(np.int64)
    out = np.zeros((ids.shape[0], ids.shape[1] * categories), dtype=np.float32)
    rows = np.arange(ids.shape[0])[:, None]
    out[rows, np.arange(ids.shape[1]) * categories + ids] = 1.0
    return out


def flat_params(module: nn.Module) -> torch.Tensor:
    """All parameters of ``module`` as one flat tensor (for finiteness checks and tests)."""
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])
