"""GAIL's discriminator: BCE on logits with a gradient penalty, reward ``softplus(d)``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from bcgail.nets.grid import GridPairNet
from bcgail.nets.mlp import mlp
from bcgail.rewards.base import Pairs


@dataclass
class DiscriminatorConfig:
    """Discriminator settings (method.md section 2)."""

    hidden: int = 100
    lr: float = 1e-3
    batch_size: int = 128
    grad_penalty: float = 10.0
    warmup_iterations: int = 10
    warmup_epochs: int = 100
    epochs: int = 5


def gradient_penalty(net: torch.nn.Module, expert: torch.Tensor, policy: torch.Tensor,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """``mean((||grad_x d(x_mix)|| - 1)^2)`` at random mixes of expert and policy inputs."""
    u = torch.rand(expert.shape[0], 1, generator=generator)
    mix = (u * expert + (1 - u) * policy).requires_grad_(True)
    out = net(mix)
    (grad,) = torch.autograd.grad(out.sum(), mix, create_graph=True)
    return ((grad.norm(dim=1) - 1) ** 2).mean()


def discriminator_loss(logits_expert: torch.Tensor, logits_policy: torch.Tensor
                       ) -> torch.Tensor:
    """Binary cross-entropy on logits: expert label 1, policy label 0.

    Written with softplus, ``-log D = softplus(-d)`` and ``-log(1 - D) = softplus(d)``,
    which stays finite for any logit.
    """
    return F.softplus(-logits_expert).mean() + F.softplus(logits_policy).mean()


def pairs_tensor(pairs: Pairs, n_actions: int | None, obs_categories: int | None = None
                 ) -> torch.Tensor:
    """Concatenate flat states with actions (one-hot when ``n_actions`` is given; states
    one-hot too when they are grids of ``obs_categories`` object ids)."""
    obs = torch.as_tensor(pairs.obs, dtype=torch.float32).reshape(len(pairs), -1)
    if obs_categories is not None:
        obs = F.one_hot(obs.long(), obs_categories).flatten(1).float()
    if n_actions is not None:
        act = F.one_hot(torch.as_tensor(pairs.actions).long().reshape(-1), n_actions).float()
    else:
        act = torch.as_tensor(pairs.actions, dtype=torch.float32).reshape(len(pairs), -1)
    return torch.cat([obs, act], dim=1)


class GAILDiscriminator:
    """The adversarial reward model of GAIL.

    Args:
        obs_dim: flat state size.
        act_dim: action size, or the number of actions when ``discrete``.
        discrete: one-hot the actions.
        config: network and schedule settings.
        generator: torch RNG for minibatches and penalty mixes.
        trainable: False freezes the random initial network (the frozen-discriminator
            ablation).
        obs_categories: states are grids of this many object ids, one-hot encoded.
        grid: the grid's ``(H, W)`` to read the one-hot state with a convolution
            (:class:`GridPairNet`) instead of an MLP; needs ``obs_categories``.
    """

    uses_env_reward = False

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool, config: DiscriminatorConfig,
                 generator: torch.Generator, trainable: bool = True,
                 obs_categories: int | None = None, grid: tuple[int, int] | None = None
                 ) -> None:
        self.config, self.generator, self.trainable = config, generator, trainable
        self.n_actions = act_dim if discrete else None
        self.obs_categories = obs_categories
        h = config.hidden
        self.net: torch.nn.Module
        if grid is not None:
            assert obs_categories is not None, "a grid critic needs categorical states"
            self.net = GridPairNet(grid, obs_categories, act_dim, h)
        else:
            self.net = mlp([obs_dim * (obs_categories or 1) + act_dim, h, h, 1])
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, fused=True)
        self._expert_cache: tuple[Pairs, torch.Tensor] | None = None

    def epochs_at(self, iteration: int) -> int:
        """Discriminator epochs after rollout ``iteration`` (more during the warm-up)."""
        cfg = self.config
        return cfg.warmup_epochs if iteration < cfg.warmup_iterations else cfg.epochs

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Train for this iteration's epochs; one epoch pairs expert and policy minibatches."""
        assert expert is not None, "GAIL needs expert pairs"
        x_p, x_e = self._inputs(policy), self._expert_inputs(expert)
        # Metrics (and the Wasserstein centre) on at most as many expert rows as policy
        # rows, evenly spaced: the grid world's 11k one-hot expert pairs through the
        # critic each iteration cost more than its training steps did.
        stride = max(1, len(x_e) // len(x_p))
        if not self.trainable:
            return self.summary(x_e[::stride], x_p)
        # Equal-sized expert and policy minibatches (the penalty mixes them row by row).
        bs = min(self.config.batch_size, len(x_p), len(x_e))
        n_batches = min(len(x_p), len(x_e)) // bs
        total = torch.zeros(())
        steps = 0
        for _ in range(self.epochs_at(iteration)):
            perm_p = torch.randperm(len(x_p), generator=self.generator)
            perm_e = torch.randperm(len(x_e), generator=self.generator)
            for b in range(n_batches):
                e = x_e[perm_e[b * bs:(b + 1) * bs]]
                p = x_p[perm_p[b * bs:(b + 1) * bs]]
                loss = self.loss(self.net(e), self.net(p))
                loss = loss + self.config.grad_penalty * gradient_penalty(
                    self.net, e, p, self.generator)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                total += loss.detach()
                steps += 1
        return {"disc_loss": float(total) / max(steps, 1), **self.summary(x_e[::stride], x_p)}

    def loss(self, logits_expert: torch.Tensor, logits_policy: torch.Tensor) -> torch.Tensor:
        """The loss of one minibatch pair, before the gradient penalty (BCE here)."""
        return discriminator_loss(logits_expert, logits_policy)

    def _inputs(self, pairs: Pairs) -> torch.Tensor:
        return pairs_tensor(pairs, self.n_actions, self.obs_categories)

    def _expert_inputs(self, expert: Pairs) -> torch.Tensor:
        # The loop hands over the same Pairs object while its filter is static: encode
        # those pairs once instead of every iteration.
        if self._expert_cache is None or self._expert_cache[0] is not expert:
            self._expert_cache = (expert, self._inputs(expert))
        return self._expert_cache[1]

    @torch.no_grad()
    def summary(self, x_e: torch.Tensor, x_p: torch.Tensor) -> dict[str, float]:
        """Metrics after this iteration's training, on all expert and policy inputs."""
        return {"disc_acc_expert": float((self.net(x_e) > 0).float().mean()),
                "disc_acc_policy": float((self.net(x_p) < 0).float().mean())}

    @torch.no_grad()
    def logits(self, pairs: Pairs) -> torch.Tensor:
        """Discriminator logits ``d(s, a)``."""
        return self.net(self._inputs(pairs)).squeeze(-1)

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """``-log(1 - D(s, a)) = softplus(d(s, a))``."""
        return F.softplus(self.logits(policy)).numpy().astype(np.float32)

    def state_dict(self) -> dict:
        """Network and optimiser state."""
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
