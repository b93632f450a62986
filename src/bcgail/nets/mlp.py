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


def flat_params(module: nn.Module) -> torch.Tensor:
    """All parameters of ``module`` as one flat tensor (for finiteness checks and tests)."""
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])
