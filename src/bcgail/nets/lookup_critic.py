"""The gradient of a lookup critic's GAIL loss, penalty included, written out.

A critic step of :class:`bcgail.nets.lookup.EgoLookupPairNet` minimises

    softplus(-d(e)).mean() + softplus(d(p)).mean() + coef * mean((||grad_x d(x_mix)|| - 1)^2)

where the penalty's input gradient ``g`` is itself a backward pass through the net
(:meth:`EgoLookupPairNet.gradient_penalty`), so autograd differentiates it a second time:
a graph of about a hundred small ops per 256-pair minibatch, whose cost per op outweighs
its work on the grid world's critic. Here that second derivative is the chain rule
written out, about forty torch ops without the engine.

Notation of the mixed forward and its input gradient (rows are the minibatch):

    h0 = tanh(pre),  h1 = tanh(h0 W1' + b1),  s = h1 W2' + b2,  d = sum(s * a)
    g = ((a W2) * (1 - h1^2)) W1 * (1 - h0^2)        (d d / d pre)
    q = g G g' + |s|^2,  norm = sqrt(max(q, 1e-12)),  G = W' W (the table's Gram)

The values are autograd's up to float32 rounding (a test compares the gradients), not
to the bit: the sums run in another order.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from bcgail.nets import fast_tanh
from bcgail.nets.lookup import EgoLookupPairNet, IndexedGrids
from bcgail.nets.row_sums import row_sums_backward


@torch.no_grad()
def bce_penalty_backward(net: EgoLookupPairNet, expert: IndexedGrids, policy: IndexedGrids,
                         u: torch.Tensor, coef: float) -> torch.Tensor:
    """Set each of ``net``'s parameters' ``.grad`` to the gradient of GAIL's loss with
    the gradient penalty (weight ``coef``, mixes ``u`` of shape ``(batch, 1)``) on the
    minibatch pair, and return the loss: what
    ``discriminator_loss(d_e, d_p) + coef * penalty`` from
    :meth:`EgoLookupPairNet.logits_and_penalty` gives."""
    lookup = net.lookup
    assert len(net.rest) == 3, "the written-out critic has one hidden layer after the lookup"
    first, second = net.rest[0], net.rest[2]
    assert isinstance(first, torch.nn.Linear) and isinstance(second, torch.nn.Linear)
    w1, b1, w2, b2 = first.weight, first.bias, second.weight, second.bias
    table = lookup.table
    rows_e, rows_p = lookup.rows_of(expert), lookup.rows_of(policy)
    a_e, a_p = expert[:, net.state_dim:], policy[:, net.state_dim:]
    pre_e, pre_p = lookup.from_indices(rows_e), lookup.from_indices(rows_p)
    n = len(u)

    def forward(pre: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        h0 = fast_tanh.values(pre)
        h1 = fast_tanh.values(torch.addmm(b1, h0, w1.t()))
        return h0, h1, torch.addmm(b2, h1, w2.t())

    # The penalty at the mixes, and its input gradient g.
    pre_m = u * pre_e + (1 - u) * pre_p
    a_m = u * a_e + (1 - u) * a_p
    h0, h1, s = forward(pre_m)
    t0, t1 = 1 - h0 * h0, 1 - h1 * h1
    dh1 = a_m.mm(w2)
    dz1 = dh1 * t1
    dh0 = dz1.mm(w1)
    g = dh0 * t0
    gram = table.t().mm(table)
    q = (g.mm(gram) * g).sum(1) + (s * s).sum(1)
    norm = q.clamp_min(1e-12).sqrt()
    penalty = ((norm - 1) ** 2).mean()

    # Back from the penalty: k = d loss / d q per row (none where the clamp holds).
    k = (coef * (norm - 1) / (n * norm)) * (q >= 1e-12)
    gk = g * k[:, None]
    d_g = gk.mm(gram + gram.t())
    d_gram = g.t().mm(gk)
    d_s = 2 * k[:, None] * s
    # g = dh0 * t0 and t0 = 1 - h0^2; dh0 = dz1 W1; dz1 = dh1 * t1 and t1 = 1 - h1^2;
    # dh1 = a W2 (a holds no parameters).
    d_dh0 = d_g * t0
    d_h0 = -2 * h0 * d_g * dh0
    d_dz1 = d_dh0.mm(w1.t())
    w1_grad = dz1.t().mm(d_dh0)
    d_h1 = -2 * h1 * d_dz1 * dh1
    w2_grad = a_m.t().mm(d_dz1 * t1)
    # The mixed forward itself, s = h1 W2' + b2 and h1 = tanh(h0 W1' + b1).
    d_h1 = d_h1 + d_s.mm(w2)
    w2_grad += d_s.t().mm(h1)
    b2_grad = d_s.sum(0)
    d_z1 = d_h1 * t1
    w1_grad += d_z1.t().mm(h0)
    b1_grad = d_z1.sum(0)
    d_pre_m = (d_h0 + d_z1.mm(w1)) * t0
    d_pre_e, d_pre_p = u * d_pre_m, (1 - u) * d_pre_m

    # The cross-entropy: d softplus(-d_e) = -sigmoid(-d_e), d softplus(d_p) = sigmoid(d_p).
    h0_e, h1_e, s_e = forward(pre_e)
    h0_p, h1_p, s_p = forward(pre_p)
    d_e, d_p = (s_e * a_e).sum(1), (s_p * a_p).sum(1)
    bce = F.softplus(-d_e).mean() + F.softplus(d_p).mean()
    for h0_x, h1_x, a_x, dd, d_pre in (
            (h0_e, h1_e, a_e, -torch.sigmoid(-d_e) / n, d_pre_e),
            (h0_p, h1_p, a_p, torch.sigmoid(d_p) / n, d_pre_p)):
        d_s_x = dd[:, None] * a_x
        w2_grad += d_s_x.t().mm(h1_x)
        b2_grad += d_s_x.sum(0)
        d_z1_x = d_s_x.mm(w2) * (1 - h1_x * h1_x)
        w1_grad += d_z1_x.t().mm(h0_x)
        b1_grad += d_z1_x.sum(0)
        d_pre += d_z1_x.mm(w1) * (1 - h0_x * h0_x)

    # The lookup: each side's rows, then the Gram's W (dG + dG').
    table_grad = torch.zeros_like(table)
    for rows, d_pre in ((rows_e, d_pre_e), (rows_p, d_pre_p)):
        row_sums_backward(d_pre, len(table), rows.flat, rows.grid, rows.position,
                          out=table_grad)
    table_grad.addmm_(table, d_gram + d_gram.t())
    grads = {table: table_grad, lookup.bias: d_pre_e.sum(0) + d_pre_p.sum(0),
             w1: w1_grad, b1: b1_grad, w2: w2_grad, b2: b2_grad}
    for param in net.parameters():
        param.grad = grads[param]
    return bce + coef * penalty
