"""tanh by the compiled approximation of :func:`bcgail.nets.kernels.tanh` as a torch op,
differentiable twice.

The lookup critic (:class:`bcgail.nets.lookup.EgoLookupPairNet`) runs a tanh on three
256 x 64 batches per step and differentiates them twice (its gradient penalty); torch's
tanh takes about 105 µs per 512 x 64 batch on a 2-core AMD EPYC box, this one about
16 µs.
Its values are within 7 ulp of the exact tanh (torch's within 1). Other dtypes than
float32 go to torch's tanh.
"""

from __future__ import annotations

import torch
from torch import nn


def values(x: torch.Tensor) -> torch.Tensor:
    """The compiled tanh of a float32 CPU tensor, as a new tensor without a gradient
    (what the op below computes forward)."""
    from bcgail.nets import kernels  # Numba, imported on first use

    src = x.detach().contiguous()
    out = torch.empty_like(src)
    kernels.tanh_into(src.numpy(), out.numpy())
    return out


class _Tanh(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        out = values(x)
        ctx.save_for_backward(out)
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        # In torch ops on the saved output, so that autograd can differentiate this
        # backward again (the penalty's second derivative).
        (out,) = ctx.saved_tensors
        return grad * (1 - out * out)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """``tanh(x)``: the compiled approximation for a float32 CPU tensor, torch's
    otherwise."""
    if x.dtype != torch.float32 or x.device.type != "cpu":
        return torch.tanh(x)
    return _Tanh.apply(x)


class Tanh(nn.Module):
    """:func:`tanh` as a layer (the activation of :func:`bcgail.nets.mlp.mlp`)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh(x)
