"""PPO's minibatch gradient written out for the grid's lookup actor-critic.

Under autograd one bc-gail minibatch on the Key-Door grid runs the policy net twice (the
rollout's rows for PPO, the expert's for the BC term), the value net once, a dozen small
loss ops over 512 rows and the engine that strings their gradients together; at these
sizes the cost of each call outweighs its work. Here the policy net reads the rollout's
and the expert's rows in one pass, the loss terms' gradients are two compiled loops
(:func:`bcgail.nets.kernels.ppo_policy_terms`, :func:`~bcgail.nets.kernels.ppo_value_terms`),
and the nets' gradients are :mod:`bcgail.nets.lookup_mlp`'s chain rule, written into each
parameter's ``.grad``; clipping and the optimiser's step stay the learner's.

The loss is :func:`bcgail.learners.ppo.ppo_losses`' plus the likelihood term, with the
same gradients up to float32 rounding (a test compares them with autograd's), not to the
bit: the sums run in another order.
"""

from __future__ import annotations

import torch

from bcgail.learners.base import LikelihoodTerm, PolicyBatch
from bcgail.nets import lookup_mlp
from bcgail.nets.lookup import LookupRows
from bcgail.nets.policy import ActorCritic


def applies(policy: ActorCritic) -> bool:
    """Whether :func:`backward` can compute ``policy``'s gradient: a discrete ``ego-mlp``
    actor-critic with separate policy and value nets (the grid world's default)."""
    return policy.lookup_nets() is not None


def joined(first: LookupRows, second: LookupRows) -> LookupRows:
    """The rows of ``first``'s grids, then ``second``'s, as one batch."""
    return LookupRows(
        flat=torch.cat([first.flat, second.flat]),
        starts=torch.cat([first.starts, second.starts + len(first.flat)]),
        position=torch.cat([first.position, second.position]),
        grid=torch.cat([first.grid, second.grid + len(first.position)]),
        counts=torch.cat([first.counts, second.counts]))


def backward(policy: ActorCritic, mb: PolicyBatch, pg_weight: float,
             likelihood: LikelihoodTerm | None, *, clip: float, value_coef: float,
             entropy_coef: float) -> dict[str, torch.Tensor]:
    """Set each parameter's ``.grad`` to the gradient of
    ``pg_weight * L_clip + value_coef * L_value - entropy_coef * H + likelihood`` on the
    minibatch ``mb`` and return its terms (the means :func:`ppo_losses` returns).

    ``likelihood`` draws its expert minibatch here, where autograd's path calls it (after
    the minibatch's own rows are drawn), so the random stream is the same.
    """
    from bcgail.nets import kernels  # Numba, imported on first use

    nets = policy.lookup_nets()
    assert nets is not None, "backward() needs applies(policy)"
    pi_net, v_net = nets
    lookup = policy.encode.lookup  # type: ignore[union-attr]
    rows = lookup.rows_of(mb.obs)
    actions = mb.actions.long().reshape(-1)
    n = len(actions)
    pi_rows, pi_actions, m, weight = rows, actions, 0, 0.0
    if likelihood is not None:
        expert_obs, expert_actions = likelihood.draw(policy)
        pi_rows = joined(rows, lookup.rows_of(expert_obs))
        pi_actions = torch.cat([actions, expert_actions.long().reshape(-1)])
        m, weight = len(expert_actions), likelihood.weight

    pi_params = [p.detach() for p in pi_net.params()]
    outs = lookup_mlp.activations(pi_rows, pi_params)
    logits = outs[-1]
    logp, entropy = torch.empty(n + m), torch.empty(n + m)
    kernels.categorical_terms(logits.numpy(), pi_actions.numpy(), logp.numpy(),
                              entropy.numpy())
    logp_grad = torch.empty(n + m)
    surrogate, kl = kernels.ppo_policy_terms(
        logp[:n].numpy(), mb.logp.numpy(), mb.advantages.numpy(), clip, pg_weight / n,
        logp_grad[:n].numpy())
    # The likelihood term, weight * -mean log pi(a_E | s_E), on the expert's rows.
    logp_grad[n:] = -weight / max(m, 1)
    entropy_grad = torch.zeros(n + m)
    entropy_grad[:n] = -entropy_coef / n
    logits_grad = torch.empty_like(logits)
    kernels.categorical_backward(logits.numpy(), pi_actions.numpy(), logp_grad.numpy(),
                                 entropy_grad.numpy(), logits_grad.numpy())
    _set_grads(pi_net, lookup_mlp.param_grads(pi_rows, tuple(pi_params), tuple(outs),
                                                logits_grad))

    v_params = [p.detach() for p in v_net.params()]
    v_outs = lookup_mlp.activations(rows, v_params)
    v = v_outs[-1][:, 0].contiguous()
    v_grad = torch.empty(n)
    v_sum = kernels.ppo_value_terms(v.numpy(), mb.values.numpy(), mb.returns.numpy(), clip,
                                    0.5 * value_coef / n, v_grad.numpy())
    _set_grads(v_net, lookup_mlp.param_grads(rows, tuple(v_params), tuple(v_outs),
                                               v_grad.unsqueeze(-1)))
    if likelihood is not None:
        likelihood.record(-logp[n:].mean())
    return {"policy": torch.tensor(-surrogate / n), "value": torch.tensor(0.5 * v_sum / n),
            "entropy": entropy[:n].mean(), "approx_kl": torch.tensor(kl / n)}


def _set_grads(net: lookup_mlp.LookupNet, grads: list[torch.Tensor]) -> None:
    # As the optimiser's zero_grad(set_to_none=True) left them: no gradient to add to.
    for param, grad in zip(net.params(), grads, strict=True):
        param.grad = grad
