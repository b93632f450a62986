"""The backward pass of a sum of table rows per grid (:class:`bcgail.nets.lookup.EgoLookup`),
compiled by Numba.

Each grid's output gradient is added to every row that grid summed. torch has no single
op for that: ``index_add`` needs the gradient gathered once per entry first (a 15k x 64
copy for 512 12x12 grids), and ``embedding_bag``'s own backward sorts the entries. This
loop (:func:`bcgail.nets.kernels.add_rows`) reads the gradient in place and adds into the
table's gradient in the same order as ``index_add`` would (entry after entry, then the
agent-cell rows), so the result is the same to the bit, in about a third of the time in
isolation (149-184 against 485-562 µs for 512 12x12 grids, 64 wide, on a 2-core AMD EPYC
box). Inside a bc-gail run, where the tables are no longer in cache, a call takes about
455 µs, and the 12x12 update phase is 16-20 % shorter than with ``index_add``
(docs/benchmarks.md). The policy's and value's lookups have their own backward
(:mod:`bcgail.nets.lookup_mlp`); this one is the critic's.
"""

from __future__ import annotations

import torch


def row_sums_backward(grad: torch.Tensor, table_rows: int, flat: torch.Tensor,
                      grid: torch.Tensor, position: torch.Tensor,
                      out: torch.Tensor | None = None) -> torch.Tensor:
    """The gradient of a ``(table_rows, width)`` table whose rows ``flat`` were summed into the
    outputs ``grid`` (one entry each) and whose rows ``position`` were added one per
    output, given the outputs' gradient ``grad`` (``(outputs, width)``). Added into
    ``out`` (contiguous, the table's shape) where given, else into new zeros."""
    g = grad.detach().contiguous()
    if out is None:
        out = torch.zeros((table_rows, g.shape[1]), dtype=g.dtype)
    from bcgail.nets import kernels  # Numba, imported on first use

    kernels.add_rows(out.numpy(), flat.numpy(), grid.numpy(), position.numpy(), g.numpy())
    return out
