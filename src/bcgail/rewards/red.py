"""Random Expert Distillation (Wang et al., 2019) and SAIL's product reward.

RED fits a predictor ``f`` to a fixed random target ``f_hat`` on expert pairs, once,
before RL; pairs the expert visits get a small error and a reward near 1:
``r = exp(-sigma * ||f(s, a) - f_hat(s, a)||^2)``.

Inputs: the raw states standardised with the expert pairs' own mean and std, fixed when
the predictor is trained and used unchanged for scoring, so training and scoring see
exactly the same transform (the agent's filter keeps moving and would break that).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bcgail.minibatches import minibatch_indices
from bcgail.nets.mlp import mlp
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import GAILDiscriminator, pairs_tensor


@dataclass
class REDConfig:
    """RED settings; defaults are the authors' variant (method.md section 3)."""

    hidden: int = 100
    out_dim: int = 1
    sigma: float = 1000.0
    lr: float = 1e-3
    epochs: int = 100
    batch_size: int = 128


class RED:
    """The RED reward model (no discriminator)."""

    def __init__(self, obs_dim: int, act_dim: int, discrete: bool, config: REDConfig,
                 generator: torch.Generator) -> None:
        self.config, self.generator = config, generator
        self.n_actions = act_dim if discrete else None
        h = config.hidden
        self.target = mlp([obs_dim + act_dim, h, h, config.out_dim])
        self.predictor = mlp([obs_dim + act_dim, h, h, config.out_dim])
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=config.lr)
        self.mean: torch.Tensor | None = None
        self.std: torch.Tensor | None = None
        self.trained = False

    def inputs(self, pairs: Pairs) -> torch.Tensor:
        """(state, action) rows with the state standardised by the fixed expert statistics."""
        assert pairs.raw_obs is not None, "RED scores raw states"
        assert self.mean is not None and self.std is not None
        raw = torch.as_tensor(pairs.raw_obs, dtype=torch.float32).reshape(len(pairs), -1)
        return pairs_tensor(Pairs((raw - self.mean) / self.std, pairs.actions), self.n_actions)

    def fit(self, expert: Pairs) -> float:
        """Train the predictor on the expert pairs; return the final epoch's mean loss."""
        assert expert.raw_obs is not None
        raw = torch.as_tensor(expert.raw_obs, dtype=torch.float32).reshape(len(expert), -1)
        self.mean, self.std = raw.mean(0), raw.std(0, unbiased=False).clamp_min(1e-6)
        x = self.inputs(expert)
        with torch.no_grad():
            y = self.target(x)
        bs, total = self.config.batch_size, 0.0
        for _ in range(self.config.epochs):
            total, batches = torch.zeros(()), 0
            for idx in minibatch_indices(len(x), bs, self.generator):
                loss = ((self.predictor(x[idx]) - y[idx]) ** 2).sum(-1).mean()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                total += loss.detach()
                batches += 1
            total = float(total) / batches
        self.trained = True
        return total

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Fit once, on the first call; nothing to learn afterwards."""
        assert expert is not None, "RED needs expert pairs"
        if not self.trained:
            return {"red_fit_loss": self.fit(expert)}
        return {}

    @torch.no_grad()
    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """``exp(-sigma * ||f - f_hat||^2)``, in (0, 1]."""
        x = self.inputs(policy)
        err = ((self.predictor(x) - self.target(x)) ** 2).sum(-1)
        return torch.exp(-self.config.sigma * err).numpy().astype(np.float32)

    def state_dict(self) -> dict:
        """Both nets, the optimiser and the fixed input statistics."""
        return {"target": self.target.state_dict(), "predictor": self.predictor.state_dict(),
                "optimizer": self.optimizer.state_dict(), "trained": self.trained,
                "mean": self.mean, "std": self.std}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.target.load_state_dict(state["target"])
        self.predictor.load_state_dict(state["predictor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.trained, self.mean, self.std = bool(state["trained"]), state["mean"], state["std"]


class SAIL:
    """SAIL: GAIL's discriminator trained as usual; reward ``D(s, a) * r_RED(s, a)``
    (the bounded ``D = sigmoid(d)``, not its log)."""

    def __init__(self, discriminator: GAILDiscriminator, red: RED) -> None:
        self.discriminator, self.red = discriminator, red

    def update(self, policy: Pairs, expert: Pairs | None, iteration: int) -> dict[str, float]:
        """Train the discriminator (and fit RED on the first call)."""
        return {**self.red.update(policy, expert, iteration),
                **self.discriminator.update(policy, expert, iteration)}

    def reward(self, policy: Pairs, env_rewards: np.ndarray) -> np.ndarray:
        """The product of the two rewards."""
        d = torch.sigmoid(self.discriminator.logits(policy)).numpy()
        return (d * self.red.reward(policy, env_rewards)).astype(np.float32)

    def state_dict(self) -> dict:
        """Both models' states."""
        return {"discriminator": self.discriminator.state_dict(), "red": self.red.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.discriminator.load_state_dict(state["discriminator"])
        self.red.load_state_dict(state["red"])
