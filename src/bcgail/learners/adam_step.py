"""The learner's step, gradient-norm clipping then fused Adam, as torch's own ops called
directly.

``nn.utils.clip_grad_norm_`` and ``torch.optim.Adam.step`` spend most of their time at the
grid world's sizes on bookkeeping around their kernels: grouping tensors by device, hooks,
the profiler's markers, building the optimiser's lists. A 12x12 bc-gail update takes 16
such steps per iteration, and the two calls cost 0.80 ms per step where their kernels cost
0.61 ms (a 2-core AMD EPYC box). :class:`ClippedAdamStep` runs the same kernels on the same
lists, so the numbers are the same to the bit (a test steps both side by side), and
falls back to the two calls wherever its assumptions do not hold.

It leans on torch's private ops (``_foreach_norm``, ``_fused_adam_``), the ones those
calls make in the torch release ``constraints.txt`` pins.
"""

from __future__ import annotations

import torch
from torch import nn


class ClippedAdamStep:
    """``nn.utils.clip_grad_norm_(params, max_norm)`` then ``optimizer.step()``.

    Args:
        optimizer: the learner's optimiser; only a fused ``torch.optim.Adam`` with one
            parameter group of exactly ``params`` takes the direct path.
        params: the parameters, in the optimiser's order.
        max_norm: the clipping threshold.
    """

    def __init__(self, optimizer: torch.optim.Optimizer, params: list[nn.Parameter],
                 max_norm: float) -> None:
        self.optimizer, self.params, self.max_norm = optimizer, params, float(max_norm)
        groups = optimizer.param_groups
        self.direct = (
            type(optimizer) is torch.optim.Adam and len(groups) == 1
            and len(groups[0]["params"]) == len(params)
            and all(a is b for a, b in zip(groups[0]["params"], params, strict=True))
            and bool(groups[0].get("fused")) and not groups[0]["amsgrad"]
            and not groups[0]["maximize"] and not groups[0]["differentiable"]
            and not groups[0]["capturable"] and groups[0]["weight_decay"] == 0
            and not groups[0].get("decoupled_weight_decay", False)
            and all(p.device.type == "cpu" and p.dtype == torch.float32 for p in params))

    def __call__(self) -> None:
        """Clip the gradients' norm and take one optimiser step."""
        grads = [p.grad for p in self.params]
        state = self.optimizer.state
        # The optimiser makes its state on its first step (and a checkpoint's load
        # replaces it): until every parameter has a gradient and a state, torch's calls.
        if (not self.direct or any(g is None or g.is_sparse for g in grads)
                or any(p not in state for p in self.params)):
            nn.utils.clip_grad_norm_(self.params, self.max_norm)
            self.optimizer.step()
            return
        with torch.no_grad():
            # clip_grad_norm_'s ops for one device and dtype.
            total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
            torch._foreach_mul_(grads, torch.clamp(self.max_norm / (total + 1e-6), max=1.0))
            # Adam(fused=True).step()'s ops for a single group without weight decay.
            group = self.optimizer.param_groups[0]
            per = [state[p] for p in self.params]
            steps = [s["step"] for s in per]
            beta1, beta2 = group["betas"]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(
                self.params, grads, [s["exp_avg"] for s in per],
                [s["exp_avg_sq"] for s in per], [], steps, amsgrad=False, lr=group["lr"],
                beta1=beta1, beta2=beta2, weight_decay=0.0, eps=group["eps"],
                maximize=False, grad_scale=None, found_inf=None)
