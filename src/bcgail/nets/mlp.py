"""Plain MLPs with orthogonal initialisation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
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


# The activations a config names (``policy_activation``), by name.
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}

# The activations :func:`numpy_forward` can apply after a linear layer.
NUMPY_ACTIVATIONS: dict[type[nn.Module], str] = {nn.Tanh: "tanh", nn.ReLU: "relu"}


@dataclass
class NumpyLayer:
    """One linear layer as float32 NumPy arrays and the activation that follows it."""

    weight: np.ndarray  # (in, out): the transpose of nn.Linear's, so that rows multiply
    bias: np.ndarray
    activation: str  # "tanh", "relu" or "identity"


def _leaves(net: nn.Module) -> list[nn.Module]:
    # Depth-first through nested Sequentials (the shared trunk is Sequential(trunk, head)):
    # looking at direct children only once gave the trunk's policy no layers at all.
    if isinstance(net, nn.Sequential):
        return [leaf for child in net for leaf in _leaves(child)]
    return [net]


def numpy_layers(net: nn.Module) -> list[NumpyLayer]:
    """The linear layers of an MLP (Sequentials nested in any way) with their activations,
    as float32 NumPy arrays.

    Rollouts evaluate the policy once per env step on a batch of a few rows; at these
    sizes NumPy is several times cheaper per call than torch. Raises ``ValueError`` for a
    module NumPy cannot evaluate, so that it is never silently skipped.
    """
    layers: list[NumpyLayer] = []
    for module in _leaves(net):
        kind = type(module)
        if isinstance(module, nn.Linear):
            layers.append(NumpyLayer(
                module.weight.detach().cpu().numpy().T.astype(np.float32).copy(),
                module.bias.detach().cpu().numpy().astype(np.float32).copy(), "identity"))
        elif isinstance(module, nn.Identity):
            continue  # a no-op wherever it stands
        elif kind in NUMPY_ACTIVATIONS and layers and layers[-1].activation == "identity":
            layers[-1].activation = NUMPY_ACTIVATIONS[kind]
        else:
            raise ValueError(f"numpy_layers cannot evaluate {kind.__name__} here; it takes "
                             "Linear layers, each followed by at most one Tanh or ReLU")
    return layers


def numpy_forward(layers: list[NumpyLayer], x: np.ndarray) -> np.ndarray:
    """Forward pass of :func:`numpy_layers` output, each layer's own activation after it."""
    for layer in layers:
        x = x @ layer.weight + layer.bias
        if layer.activation == "tanh":
            x = np.tanh(x)
        elif layer.activation == "relu":
            x = np.maximum(x, 0.0)
    return x


def one_hot_float(x: torch.Tensor, categories: int) -> torch.Tensor:
    """Integer ids of any shape to float32 one-hot vectors on a new last axis.

    The same values as ``one_hot(x.long(), k).float()``, as a row lookup in the identity
    matrix: that writes the floats once instead of building an int64 one-hot and copying
    it (about 5x faster on a rollout's 8,192 12x12 grids, where it was 13 % of training).
    """
    return nn.functional.embedding(x.long(), _identity(categories))


@cache
def _identity(categories: int) -> torch.Tensor:
    # Built once per size: the rollout encodes a grid at every env step. The lookup only
    # reads it, so one shared tensor is safe.
    return torch.eye(categories)


class OneHot(nn.Module):
    """Integer ids ``(batch, cells)`` (as floats or ints) to one-hot ``(batch, cells * k)``.

    The first layer of nets over grids of object ids (the Key-Door observation).
    """

    def __init__(self, categories: int) -> None:
        super().__init__()
        self.categories = categories

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return one_hot_float(x, self.categories).flatten(1)


def one_hot_numpy(x: np.ndarray, categories: int) -> np.ndarray:
    """NumPy twin of :class:`OneHot`: ``(batch, cells)`` ids to float32 one-hot rows."""
    ids = np.asarray(x).astype(np.int64)
    out = np.zeros((ids.shape[0], ids.shape[1] * categories), dtype=np.float32)
    rows = np.arange(ids.shape[0])[:, None]
    out[rows, np.arange(ids.shape[1]) * categories + ids] = 1.0
    return out


def flat_params(module: nn.Module) -> torch.Tensor:
    """All parameters of ``module`` as one flat tensor (for finiteness checks and tests)."""
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])
