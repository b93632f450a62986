"""Behaviour cloning: the BC loss, the alpha-weighted BC term of the paper's method, and
plain supervised BC with a train / validation split and early stopping."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from bcgail.learners.base import linear_lr
from bcgail.minibatches import minibatch_indices
from bcgail.nets.lookup import IndexedGrids
from bcgail.nets.policy import ActorCritic


def policy_inputs(obs: np.ndarray) -> torch.Tensor:
    """``obs`` as the policy's input tensor: float32, except uint8 images, which stay uint8
    (no copy) and are scaled by the CNN per minibatch; the 20 CarRacing expert episodes
    are 650 MB as uint8 and would be 2.6 GB as float32."""
    if obs.dtype == np.uint8:
        return torch.from_numpy(np.ascontiguousarray(obs))
    return torch.as_tensor(obs, dtype=torch.float32)


def bc_loss(policy: ActorCritic, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """``-mean log pi(a_E | s_E)`` (the cross-entropy for a categorical policy)."""
    logp, _ = policy.log_prob_entropy(obs, actions)
    return -logp.mean()


@torch.no_grad()
def validation_loss(policy: ActorCritic, obs: torch.Tensor, actions: torch.Tensor,
                    chunk: int = 4096) -> float:
    """:func:`bc_loss` over a whole validation set, ``chunk`` rows at a time.

    One pass over the 5,000-odd stacked frames of the CarRacing demos' validation part
    would make a float copy of all their pixels (about 0.8 GB) at once; a set of at most
    ``chunk`` rows (every MuJoCo one) is one pass, as before, so its value is unchanged.
    """
    if len(obs) <= chunk:
        return float(bc_loss(policy, obs, actions))
    total = 0.0
    for start in range(0, len(obs), chunk):
        logp, _ = policy.log_prob_entropy(obs[start:start + chunk], actions[start:start + chunk])
        total += float(logp.sum())
    return -total / len(obs)


class ExpertInputs:
    """Expert observations as the policy reads them, made once for every iteration's
    :class:`BCTerm`: the tensor of :func:`policy_inputs`, and for an ``ego-mlp`` policy
    its grids with their lookup rows found once (:meth:`ActorCritic.indexed`)."""

    def __init__(self, obs: np.ndarray) -> None:
        self.obs = obs
        self.tensor = policy_inputs(obs)
        self._for: ActorCritic | None = None
        self.device = torch.device("cpu")  # the device of the net last asked for
        self._indexed: torch.Tensor | IndexedGrids = self.tensor

    def __len__(self) -> int:
        return len(self.tensor)

    def for_policy(self, policy: ActorCritic) -> torch.Tensor | IndexedGrids:
        """The inputs ``policy`` reads (its own rows, kept while it is the same net)."""
        if self._for is not policy:
            # Once per net, on its device (a no-op on the CPU).
            self.device = next(policy.parameters()).device
            self._indexed, self._for = policy.indexed(self.tensor.to(self.device)), policy
        return self._indexed


class BCTerm:
    """The extra policy loss ``alpha * L_BC`` on a fresh expert minibatch per call.

    ``obs`` (an array, or :class:`ExpertInputs` made from one) must already be
    normalised with the agent's filter (not updated by them). The unweighted losses are
    accumulated for logging; read them with :meth:`metrics`.
    """

    def __init__(self, obs: np.ndarray | ExpertInputs, actions: np.ndarray, alpha: float,
                 batch_size: int, generator: torch.Generator) -> None:
        self.inputs = obs if isinstance(obs, ExpertInputs) else ExpertInputs(obs)
        self.actions = torch.as_tensor(actions)
        self.alpha, self.batch_size, self.generator = alpha, batch_size, generator
        self._sum = torch.zeros(())
        self._count = 0

    @property
    def weight(self) -> float:
        """alpha, the weight of the loss (:class:`bcgail.learners.base.LikelihoodTerm`)."""
        return self.alpha

    def __call__(self, policy: ActorCritic) -> torch.Tensor:
        obs, actions = self.draw(policy)
        loss = bc_loss(policy, obs, actions)
        self.record(loss)
        return self.alpha * loss

    def draw(self, policy: ActorCritic) -> tuple[torch.Tensor, torch.Tensor]:
        """A fresh expert minibatch (inputs as ``policy`` reads them, actions)."""
        x = self.inputs.for_policy(policy)
        idx = torch.randint(len(self.inputs), (self.batch_size,), generator=self.generator)
        return x[idx], self.actions[idx].to(self.inputs.device)  # type: ignore[return-value]

    def record(self, loss: torch.Tensor) -> None:
        """Count one minibatch's unweighted loss for :meth:`metrics`."""
        self._sum = self._sum.to(loss.device)  # (a no-op on the CPU)
        self._sum += loss.detach()
        self._count += 1

    def metrics(self) -> dict[str, float]:
        """``{"bc_loss": mean unweighted BC loss since the last call}``, then reset."""
        mean = float(self._sum) / max(self._count, 1)
        self._sum, self._count = torch.zeros(()), 0
        return {"bc_loss": mean}


@dataclass
class BCConfig:
    """Supervised BC settings (method.md section 3)."""

    epochs: int = 1000
    batch_size: int = 128
    lr: float = 3e-4
    max_grad_norm: float = 0.5
    patience: int = 10


def split_train_val(n_episodes: int, lengths: np.ndarray, val_fraction: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of the training and validation parts.

    Whole episodes go to one side (70 / 30 by default); with a single episode its rows
    are split in time instead, first part for training.
    """
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    if n_episodes == 1:
        cut = max(1, int(round(lengths[0] * (1 - val_fraction))))
        cut = min(cut, int(lengths[0]) - 1) if lengths[0] > 1 else cut
        return np.arange(cut), np.arange(cut, int(lengths[0]))
    n_val = min(n_episodes - 1, max(1, int(round(n_episodes * val_fraction))))
    n_train = n_episodes - n_val

    def rows(eps: range) -> np.ndarray:
        return np.concatenate([np.arange(starts[i], starts[i] + lengths[i]) for i in eps])

    return rows(range(n_train)), rows(range(n_train, n_episodes))


def train_bc(policy: ActorCritic, obs: np.ndarray, actions: np.ndarray, train_rows: np.ndarray,
             val_rows: np.ndarray, config: BCConfig, generator: torch.Generator,
             on_epoch=None) -> list[dict[str, float]]:  # type: ignore[no-untyped-def]
    """Supervised BC on normalised ``obs``; keeps the best-validation weights in ``policy``.

    Stops after ``patience`` consecutive epochs whose validation loss rose, or after
    ``epochs``. The learning rate decays linearly to 0 over ``epochs``. Returns one record
    per epoch (``epoch``, ``train_loss``, ``val_loss``).
    """
    # On the policy's device (a no-op on the CPU): the demos fit there whole.
    device = next(policy.parameters()).device
    x = policy_inputs(obs).to(device)
    y = torch.as_tensor(actions).to(device)
    x_tr, y_tr, x_val, y_val = x[train_rows], y[train_rows], x[val_rows], y[val_rows]
    opt = torch.optim.Adam(policy.parameters(), lr=config.lr)
    best, best_state, prev, rises = float("inf"), copy.deepcopy(policy.state_dict()), None, 0
    history: list[dict[str, float]] = []
    for epoch in range(config.epochs):
        linear_lr(opt, config.lr, epoch / config.epochs)
        total, batches = torch.zeros((), device=device), 0
        for idx in minibatch_indices(len(x_tr), config.batch_size, generator):
            loss = bc_loss(policy, x_tr[idx], y_tr[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(policy.parameters(), config.max_grad_norm)
            opt.step()
            total += loss.detach()
            batches += 1
        with torch.no_grad():
            val = validation_loss(policy, x_val, y_val)
        record = {"epoch": epoch, "train_loss": float(total) / batches, "val_loss": val}
        history.append(record)
        if on_epoch is not None:
            on_epoch(record)
        if val < best:
            best, best_state = val, copy.deepcopy(policy.state_dict())
        rises = rises + 1 if prev is not None and val > prev else 0
        prev = val
        if rises >= config.patience:
            break
    policy.load_state_dict(best_state)
    return history
