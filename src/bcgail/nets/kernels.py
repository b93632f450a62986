"""The compiled loops of the ``ego-mlp`` nets (Numba), over NumPy arrays: float32, the
nets' dtype (:func:`add_rows` also float64), and int64 for the table rows a batch of
grids reads (:func:`lookup_indices`, :func:`select_rows`).

The lookup nets of the Key-Door grid (:mod:`bcgail.nets.lookup`) spend their time in
small steps that torch runs as many separate ops: a sum of table rows per grid, a tanh, a
softmax over a few actions, and their gradients. Here each is one loop over the batch.
This module imports Numba (about 0.3 s), so the torch-side modules import it on first
use: runs that never train a lookup (MuJoCo, CarRacing) do not pay for it. Each loop is
compiled once per machine (``cache=True``), or once per process where Numba finds no
writable place for its cache.

:func:`tanh` is not libm's: a rational approximation (the odd polynomial of degree 13
over one of degree 6 that Eigen and XLA use for float32), within 7 ulp of the exact value
(torch's own is within 1), and about 6x cheaper than torch's for a 512 x 64 batch (16
against 105 µs on a 2-core AMD EPYC box), because it vectorises.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

F32 = np.float32
# Beyond this |x|, tanh(x) rounds to +-1 in float32; the approximation is clamped there.
TANH_CLAMP = F32(7.90531110763549805)


def _jit(**options) -> Callable[[Callable], Callable]:
    # error_model="numpy": a division by zero gives inf as in NumPy instead of a check
    # per element, which would stop the loops from vectorising.
    def decorate(fn: Callable) -> Callable:
        try:
            return numba.njit(cache=True, nogil=True, error_model="numpy", **options)(fn)
        except RuntimeError:
            # Numba refuses caching when it finds no writable place for it (a read-only
            # install and home): the same code, compiled once per process instead.
            return numba.njit(nogil=True, error_model="numpy", **options)(fn)
    return decorate


@_jit(inline="always")
def tanh(x: float) -> float:
    """tanh of one float32, by the rational approximation (module docstring); NaN stays
    NaN."""
    # Two comparisons rather than min/max: NaN fails both and goes through as NaN, so a
    # broken net is still seen as one.
    if x > TANH_CLAMP:
        x = TANH_CLAMP
    elif x < -TANH_CLAMP:
        x = -TANH_CLAMP
    x2 = x * x
    p = x2 * F32(-2.76076847742355e-16) + F32(2.00018790482477e-13)
    p = x2 * p + F32(-8.60467152213735e-11)
    p = x2 * p + F32(5.12229709037114e-08)
    p = x2 * p + F32(1.48572235717979e-05)
    p = x2 * p + F32(6.37261928875436e-04)
    p = x2 * p + F32(4.89352455891786e-03)
    q = x2 * F32(1.19825839466702e-06) + F32(1.18534705686654e-04)
    q = x2 * q + F32(2.26843463243900e-03)
    q = x2 * q + F32(4.89352518554385e-03)
    return x * p / q


@_jit()
def tanh_into(x: np.ndarray, out: np.ndarray) -> None:
    """``out = tanh(x)`` for C-contiguous arrays of one shape. ``out`` may be ``x``, but
    then the loop runs unvectorised (its overlap check fails), about 6x slower."""
    src, dst = x.reshape(-1), out.reshape(-1)
    for i in range(src.shape[0]):
        dst[i] = tanh(src[i])


@_jit()
def add_rows(out: np.ndarray, flat: np.ndarray, grid: np.ndarray, position: np.ndarray,
             grad: np.ndarray) -> None:
    """``out[flat[j]] += grad[grid[j]]`` for every entry j in order, then
    ``out[position[g]] += grad[g]`` for every output g: the order of two ``index_add``
    calls, so the same sums to the bit."""
    width = grad.shape[1]
    for j in range(flat.shape[0]):
        row, source = flat[j], grid[j]
        for k in range(width):
            out[row, k] += grad[source, k]
    for source in range(position.shape[0]):
        row = position[source]
        for k in range(width):
            out[row, k] += grad[source, k]


@_jit()
def lookup_tanh(table: np.ndarray, bias: np.ndarray, flat: np.ndarray, starts: np.ndarray,
                counts: np.ndarray, position: np.ndarray, out: np.ndarray) -> None:
    """``out[g] = tanh(sum of table[flat[starts[g]:starts[g] + counts[g]]]
    + table[position[g]] + bias)``: a lookup layer and its tanh, one grid at a time."""
    n, width = out.shape
    acc = np.empty(width, np.float32)
    for g in range(n):
        acc[:] = 0
        start = starts[g]
        for j in range(start, start + counts[g]):
            row = flat[j]
            for k in range(width):
                acc[k] += table[row, k]
        row = position[g]
        for k in range(width):
            out[g, k] = tanh(acc[k] + table[row, k] + bias[k])


@_jit()
def lookup_tanh_backward(grad: np.ndarray, out: np.ndarray, flat: np.ndarray,
                         starts: np.ndarray, counts: np.ndarray, position: np.ndarray,
                         table_grad: np.ndarray, bias_grad: np.ndarray) -> None:
    """Backward of :func:`lookup_tanh` from its outputs ``out`` and their gradient
    ``grad``: adds into ``table_grad`` (zeros, or a gradient to add to) and sets
    ``bias_grad``."""
    n, width = grad.shape
    pre = np.empty(width, np.float32)
    bias_grad[:] = 0
    for g in range(n):
        for k in range(width):
            y = out[g, k]
            pre[k] = grad[g, k] * (F32(1) - y * y)
            bias_grad[k] += pre[k]
        start = starts[g]
        for j in range(start, start + counts[g]):
            row = flat[j]
            for k in range(width):
                table_grad[row, k] += pre[k]
        row = position[g]
        for k in range(width):
            table_grad[row, k] += pre[k]


@_jit(inline="always")
def _log_softmax(row: np.ndarray, out: np.ndarray) -> float:
    """``out = log softmax(row)``; returns the softmax's entropy."""
    top = row[0]
    for j in range(1, row.shape[0]):
        top = max(top, row[j])
    total = F32(0)
    for j in range(row.shape[0]):
        total += np.exp(row[j] - top)
    log_total = np.log(total) + top
    h = F32(0)
    for j in range(row.shape[0]):
        out[j] = row[j] - log_total
        h -= np.exp(out[j]) * out[j]
    return h


@_jit()
def categorical_terms(logits: np.ndarray, actions: np.ndarray, logp: np.ndarray,
                      entropy: np.ndarray) -> None:
    """Per row of ``logits``: ``logp`` the log-probability of ``actions`` under the
    softmax, ``entropy`` the softmax's entropy."""
    n, m = logits.shape
    ls = np.empty(m, np.float32)
    for i in range(n):
        # Numba does not check indices: an action outside the logits would read memory
        # that is not theirs. (categorical_backward reads the same, checked, actions.)
        if actions[i] < 0 or actions[i] >= m:
            raise IndexError("an action is outside the policy's range of actions")
        entropy[i] = _log_softmax(logits[i], ls)
        logp[i] = ls[actions[i]]


@_jit()
def categorical_backward(logits: np.ndarray, actions: np.ndarray, logp_grad: np.ndarray,
                         entropy_grad: np.ndarray, grad: np.ndarray) -> None:
    """The logits' gradient ``grad`` from those of :func:`categorical_terms`' outputs:
    ``dlogp (1[a = j] - p_j) - dH p_j (log p_j + H)`` per row."""
    n, m = logits.shape
    ls = np.empty(m, np.float32)
    for i in range(n):
        h = _log_softmax(logits[i], ls)
        for j in range(m):
            p = np.exp(ls[j])
            grad[i, j] = -logp_grad[i] * p - entropy_grad[i] * p * (ls[j] + h)
        grad[i, actions[i]] += logp_grad[i]


@_jit()
def ppo_policy_terms(logp: np.ndarray, old_logp: np.ndarray, advantages: np.ndarray,
                     clip: float, scale: float, logp_grad: np.ndarray) -> tuple[float, float]:
    """PPO's clipped surrogate over rows: returns (sum of ``min(r A, clip(r) A)``, sum of
    ``(r - 1) - log r``) and writes ``logp_grad = -scale * d surrogate / d logp``.

    The gradient is autograd's through ``torch.min`` and ``clamp``: ``A r`` where the
    unclipped term is the smaller or the two are equal (inside the clip range they are
    the same number), else 0.
    """
    surrogate = 0.0
    kl = 0.0
    lo, hi = F32(1.0 - clip), F32(1.0 + clip)
    for i in range(logp.shape[0]):
        log_ratio = logp[i] - old_logp[i]
        ratio = np.exp(log_ratio)
        a = advantages[i]
        clipped = min(max(ratio, lo), hi)
        plain_term, clipped_term = ratio * a, clipped * a
        surrogate += min(plain_term, clipped_term)
        kl += (ratio - F32(1.0)) - log_ratio
        logp_grad[i] = -scale * a * ratio if plain_term <= clipped_term else F32(0.0)
    return surrogate, kl


@_jit()
def ppo_value_terms(values: np.ndarray, old_values: np.ndarray, returns: np.ndarray,
                    clip: float, scale: float, value_grad: np.ndarray) -> float:
    """PPO's clipped value loss over rows: returns the sum of
    ``max((v - R)^2, (v_clipped - R)^2)`` and writes ``value_grad = scale * d that / d v``.

    As autograd has it through ``torch.max`` and ``clamp``: the larger term's gradient,
    half of each where they are equal, and none through the clipped one outside the clip
    range.
    """
    total = 0.0
    c = F32(clip)
    for i in range(values.shape[0]):
        v, old, ret = values[i], old_values[i], returns[i]
        delta = v - old
        inside = -c <= delta <= c
        v_clipped = old + min(max(delta, -c), c)
        plain, clipped = (v - ret) * (v - ret), (v_clipped - ret) * (v_clipped - ret)
        total += max(plain, clipped)
        g_plain = F32(2.0) * (v - ret)
        g_clipped = F32(2.0) * (v_clipped - ret) if inside else F32(0.0)
        if plain > clipped:
            g = g_plain
        elif clipped > plain:
            g = g_clipped
        else:
            g = F32(0.5) * (g_plain + g_clipped)
        value_grad[i] = scale * g
    return total


@_jit()
def lookup_indices(ids: np.ndarray, place: np.ndarray, centred: np.ndarray,
                   directions: np.ndarray, categories: int, position_base: int,
                   direction_base: int, empty: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lookup rows of int32 ids ``(grids, cells)``, as
    :meth:`bcgail.nets.lookup.EgoLookup.indices` returns them: ``(flat, starts,
    position, grid, counts)``, int64.

    A grid's agent stands on its first cell of the highest id. Each of its non-empty
    cells (``empty`` is the reference id), in order, adds two entries to ``flat``: the
    (offset, id) row ``centred[cell] - place[agent] + id`` and the (direction, id) row
    ``direction_base + directions[agent, cell] * categories + id``. ``position`` is
    ``position_base + agent``.
    """
    n, cells = ids.shape
    counts = np.empty(n, np.int64)
    total = 0
    for g in range(n):
        filled = 0
        for j in range(cells):
            if ids[g, j] != empty:
                filled += 1
        counts[g] = 2 * filled
        total += 2 * filled
    flat = np.empty(total, np.int64)
    grid = np.empty(total, np.int64)
    starts = np.empty(n, np.int64)
    position = np.empty(n, np.int64)
    k = 0
    for g in range(n):
        # The agent's cell: the grid's first maximum (argmax's rule).
        at, best = 0, ids[g, 0]
        for j in range(1, cells):
            if ids[g, j] > best:
                at, best = j, ids[g, j]
        starts[g] = k
        position[g] = position_base + at
        for j in range(cells):
            cid = ids[g, j]
            if cid != empty:
                flat[k] = centred[j] - place[at] + cid
                flat[k + 1] = direction_base + directions[at, j] * categories + cid
                grid[k] = g
                grid[k + 1] = g
                k += 2
    return flat, starts, position, grid, counts


@_jit()
def select_rows(idx: np.ndarray, flat: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                position: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lookup rows of the grids ``idx`` out of a batch's (``flat``, ``starts``,
    ``counts``, ``position``): ``(flat, starts, position, grid, counts)`` of those grids
    in that order, as :meth:`bcgail.nets.lookup.LookupRows.select` defines them."""
    m = idx.shape[0]
    new_counts = np.empty(m, np.int64)
    total = 0
    for r in range(m):
        new_counts[r] = counts[idx[r]]
        total += new_counts[r]
    new_flat = np.empty(total, np.int64)
    new_grid = np.empty(total, np.int64)
    new_starts = np.empty(m, np.int64)
    new_position = np.empty(m, np.int64)
    k = 0
    for r in range(m):
        g = idx[r]
        start = starts[g]
        new_starts[r] = k
        new_position[r] = position[g]
        for j in range(counts[g]):
            new_flat[k] = flat[start + j]
            new_grid[k] = r
            k += 1
    return new_flat, new_starts, new_position, new_grid, new_counts
