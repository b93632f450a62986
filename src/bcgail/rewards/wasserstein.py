"""A Wasserstein critic as the imitation reward, added to the environment's reward.

The grid world's reward is sparse, and a GAIL reward ``-log(1 - D)`` is always positive,
which biases an agent towards long episodes (Kostrikov et al., "reward bias"). Following
the paper (after InfoGAIL), the critic ``d(s, a)`` is trained as a WGAN critic:

    loss = mean d(pi) - mean d(E) + grad_penalty * mean((||grad d(x_mix)|| - 1)^2)

(the gradient penalty keeps it near 1-Lipschitz), and the policy's reward is

    r = r_env + coef * (d(s, a) - m),   m = (mean d(E) + mean d(pi)) / 2

over this iteration's pairs. A critic is defined up to a constant, so ``m`` centres the
imitation term: expert-like pairs are rewarded, policy-like ones penalised, and the
constant does not leak into a reward for merely staying alive.
"""

from __future__ import annotations

import numpy as np
import torch

from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator

# Where the imitation term is centred (``m``): "midpoint" of the expert's and the policy's
# mean critic values, or the "expert"'s mean (the expert's own pairs then earn 0 on
# average and any less expert-like behaviour less, so lingering never pays).
CENTRES = ("midpoint", "expert")


class WassersteinCritic(GAILDiscriminator):
    """Same schedule, minibatches and gradient penalty as GAIL's discriminator; a WGAN loss
    and a signed reward added to the environment's.

    Args:
        coef: weight of the imitation term in the reward.
        (the rest as :class:`GAILDiscriminator`)
    """

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool, config: DiscriminatorConfig,
                 generator: torch.Generator, coef: float = 1.0, trainable: bool = True,
                 obs_categories: int | None = None, grid: tuple[int, int] | None = None,
                 action_head: bool = False, action_negatives: float = 0.0,
                 centre: str = "midpoint", state_only: bool = False,
                 egocentric: bool = False) -> None:
        super().__init__(obs_dim, act_dim, discrete, config, generator, trainable,
                         obs_categories, grid, action_head=action_head, state_only=state_only,
                         egocentric=egocentric)
        if action_negatives and not action_head:
            raise ValueError("action_negatives needs action_head")
        if centre not in CENTRES:
            raise ValueError(f"unknown centre {centre!r}; use one of {', '.join(CENTRES)}")
        self.centre = centre
        self.coef = coef
        self.action_negatives = action_negatives
        self._centre = 0.0
        # d(s, a) on the policy pairs of the last update, computed by its summary after
        # training: the reward of the same pairs reuses it instead of a second forward
        # pass (the net has not changed in between). Keyed by the Pairs object itself.
        self._last_policy: tuple[Pairs, torch.Tensor] | None = None
        self._summary_policy: torch.Tensor | None = None

    def loss(self, logits_expert: torch.Tensor, logits_policy: torch.Tensor) -> torch.Tensor:
        """``mean d(pi) - mean d(E)``: minimising it raises the critic on expert pairs."""
        return logits_policy.mean() - logits_expert.mean()

    def expert_extra_loss(self, expert_rows: torch.Tensor) -> torch.Tensor | None:
        """With ``action_negatives`` w > 0: ``w * mean(mean_a d(s_E, a) - d(s_E, a_E))``,
        the expert's states with every action (uniformly) as further negatives, so that
        the critic also ranks the expert's action above the others in the same state."""
        if not self.action_negatives:
            return None
        scores = self.net.scores(expert_rows)  # type: ignore[operator]
        chosen = (scores * expert_rows[:, -scores.shape[1]:]).sum(dim=1)
        return self.action_negatives * (scores.mean(dim=1) - chosen).mean()

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Train as GAIL's discriminator does, then fix this iteration's centre ``m`` from
        the mean critic values it reports."""
        metrics = super().update(policy, expert, iteration)
        if self.centre == "expert":
            self._centre = metrics["critic_expert"]
        else:
            self._centre = 0.5 * (metrics["critic_expert"] + metrics["critic_policy"])
        assert self._summary_policy is not None and len(self._summary_policy) == len(policy)
        self._last_policy = (policy, self._summary_policy)
        self._summary_policy = None
        return metrics

    @torch.no_grad()
    def summary(self, x_e: torch.Tensor, x_p: torch.Tensor) -> dict[str, float]:
        """Mean critic values on expert and policy inputs, and their gap."""
        values_p = self.net(x_p).squeeze(-1)
        self._summary_policy = values_p
        d_e, d_p = float(self.net(x_e).mean()), float(values_p.mean())
        return {"critic_expert": d_e, "critic_policy": d_p, "critic_gap": d_e - d_p}

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """``r_env + coef * (d(s, a) - m)``."""
        cached = self._last_policy
        d_t = cached[1] if cached is not None and cached[0] is policy else self.logits(policy)
        d = d_t.numpy().astype(np.float64)
        return (env_rewards + self.coef * (d - self._centre)).astype(np.float32)

    def state_dict(self) -> dict:
        """Network, optimiser and the current centre."""
        return {**super().state_dict(), "centre": self._centre}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        super().load_state_dict(state)
        self._centre = float(state.get("centre", 0.0))
        self._last_policy = None  # values of the old weights
