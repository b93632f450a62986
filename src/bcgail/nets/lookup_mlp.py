"""An ``ego-mlp`` policy or value net as one autograd node, its backward written out.

Each of the two nets of an ``ego-mlp`` actor-critic is ``tanh(lookup)``, then
``Linear -> tanh`` layers, then a ``Linear`` head (:class:`bcgail.nets.lookup.EgoFeatures`
and :func:`bcgail.nets.mlp.mlp`). Under autograd a minibatch runs its lookup, every tanh,
the softmax's terms and all of their gradients as separate ops, most of them small enough
that their cost per call outweighs the work. Here the policy's log-probabilities and
entropy, and the value, are each one node: the matrix products stay torch's, everything
else is a compiled loop (:mod:`bcgail.nets.kernels`), and the gradients are the chain rule
written out. For a 512-grid 12x12 minibatch, forward and backward of both nets under a
PPO-shaped loss took 2.0 against 2.7-3.2 ms under autograd (the best of 15 tries, in
three runs) on a 2-core AMD EPYC box.

The values are those of the autograd nets up to float32 rounding (the tanh is an
approximation within 7 ulp, see :mod:`bcgail.nets.kernels`), not to the bit, so runs
learn as before within seed noise, not identically (docs/benchmarks.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from bcgail.nets.lookup import EgoFeatures, LookupRows


@dataclass(frozen=True)
class LookupNet:
    """``tanh(lookup)``, then ``Linear -> tanh`` layers, then a ``Linear`` head: the
    parameters of one ``ego-mlp`` net, in order of use."""

    features: EgoFeatures
    layers: tuple[nn.Linear, ...]

    @classmethod
    def of(cls, features: EgoFeatures, head: nn.Sequential) -> LookupNet:
        """The net ``head(features(x))`` where ``head`` is ``Linear (Tanh Linear)*``, as
        :func:`bcgail.nets.mlp.mlp` builds it; ValueError for any other module."""
        modules = list(head)
        linears = modules[0::2]
        if (not all(isinstance(m, nn.Linear) for m in linears)
                or not all(isinstance(m, nn.Tanh) for m in modules[1::2])
                or len(modules) % 2 == 0):
            raise ValueError("a lookup net's head must be Linear layers with a Tanh between "
                             f"each two, not {head}")
        return cls(features, tuple(linears))  # type: ignore[arg-type]

    def params(self) -> list[torch.Tensor]:
        """``[table, bias, weight, bias, ...]``, the order :func:`log_prob_entropy` and
        :func:`value` pass them in."""
        out = [self.features.lookup.table, self.features.lookup.bias]
        for layer in self.layers:
            out += [layer.weight, layer.bias]
        return out


def _kernels():
    from bcgail.nets import kernels  # Numba, imported on first use

    return kernels


def activations(rows: LookupRows, params: list[torch.Tensor]) -> list[torch.Tensor]:
    """Every layer's output for the grids of ``rows``, the head's last:
    ``[tanh(lookup), tanh(layer 1), ..., head]``, from :meth:`LookupNet.params` (detached:
    called with gradients off, inside a Function's forward or under no_grad)."""
    k = _kernels()
    table, bias = params[0].detach(), params[1].detach()
    h = torch.empty((rows.position.shape[0], table.shape[1]), dtype=table.dtype)
    k.lookup_tanh(table.numpy(), bias.numpy(), rows.flat.numpy(), rows.starts.numpy(),
                  rows.counts.numpy(), rows.position.numpy(), h.numpy())
    outs = [h]
    for i in range(2, len(params), 2):
        x = torch.addmm(params[i + 1].detach(), outs[-1], params[i].detach().t())
        if i + 2 < len(params):
            # Into a new array: in place, the compiled loop finds its input and output
            # overlapping and runs unvectorised (about 126 against 19 µs for 512 x 64).
            y = torch.empty_like(x)
            k.tanh_into(x.numpy(), y.numpy())
            x = y
        outs.append(x)
    return outs


def param_grads(rows: LookupRows, params: tuple[torch.Tensor, ...],
                outs: tuple[torch.Tensor, ...], grad: torch.Tensor) -> list[torch.Tensor]:
    """The gradient of each of ``params`` (in order) from the head's output gradient
    ``grad``, ``outs`` being :func:`activations` of those parameters: the chain rule."""
    grads: list[torch.Tensor] = [torch.empty(0)] * len(params)
    g = grad.contiguous()
    for layer in range(len(outs) - 1, 0, -1):
        x = outs[layer - 1]
        grads[2 * layer] = g.t().mm(x)
        grads[2 * layer + 1] = g.sum(0)
        g = g.mm(params[2 * layer])
        if layer > 1:  # through that layer's tanh (the lookup's is in the loop below)
            g = torch.ops.aten.tanh_backward(g, x)
    table_grad, bias_grad = torch.zeros_like(params[0]), torch.empty_like(params[1])
    _kernels().lookup_tanh_backward(g.contiguous().numpy(), outs[0].numpy(),
                                    rows.flat.numpy(), rows.starts.numpy(), rows.counts.numpy(),
                                    rows.position.numpy(), table_grad.numpy(),
                                    bias_grad.numpy())
    grads[0], grads[1] = table_grad, bias_grad
    return grads


class _Categorical(torch.autograd.Function):
    """(log-probability of ``actions``, entropy) per grid under the softmax of the net."""

    @staticmethod
    def forward(ctx, rows: LookupRows, actions: torch.Tensor,  # type: ignore[override]
                *params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        outs = activations(rows, list(params))
        logits = outs[-1]
        logp, entropy = torch.empty(len(logits)), torch.empty(len(logits))
        _kernels().categorical_terms(logits.numpy(), actions.numpy(), logp.numpy(),
                                     entropy.numpy())
        ctx.rows = rows
        ctx.save_for_backward(actions, *params, *outs)
        ctx.params = len(params)
        return logp, entropy

    @staticmethod
    def backward(ctx, logp_grad: torch.Tensor, entropy_grad: torch.Tensor
                 ) -> tuple[torch.Tensor | None, ...]:  # type: ignore[override]
        actions, *saved = ctx.saved_tensors
        params, outs = saved[:ctx.params], saved[ctx.params:]
        logits = outs[-1]
        grad = torch.empty_like(logits)
        _kernels().categorical_backward(logits.numpy(), actions.numpy(),
                                        logp_grad.contiguous().numpy(),
                                        entropy_grad.contiguous().numpy(), grad.numpy())
        return None, None, *param_grads(ctx.rows, params, outs, grad)


class _Value(torch.autograd.Function):
    """The net's single output per grid."""

    @staticmethod
    def forward(ctx, rows: LookupRows, *params: torch.Tensor  # type: ignore[override]
                ) -> torch.Tensor:
        outs = activations(rows, list(params))
        ctx.rows = rows
        ctx.save_for_backward(*params, *outs)
        ctx.params = len(params)
        return outs[-1].squeeze(-1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:  # type: ignore[override]
        saved = ctx.saved_tensors
        params, outs = saved[:ctx.params], saved[ctx.params:]
        return None, *param_grads(ctx.rows, params, outs, grad.unsqueeze(-1))


def log_prob_entropy(net: LookupNet, rows: LookupRows, actions: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """(log-probability of ``actions``, entropy) per grid of ``rows`` under the softmax
    of ``net``'s outputs (its logits)."""
    return _Categorical.apply(rows, actions.long().reshape(-1), *net.params())


def value(net: LookupNet, rows: LookupRows) -> torch.Tensor:
    """``net``'s single output per grid of ``rows``."""
    return _Value.apply(rows, *net.params())


@torch.no_grad()
def output(net: LookupNet, rows: LookupRows) -> torch.Tensor:
    """``net``'s outputs ``(grids, out)`` for ``rows``, without gradients: the same
    numbers as :func:`log_prob_entropy` and :func:`value` compute from."""
    return activations(rows, net.params())[-1]
