"""The settings of ``bcgail expert distil`` (:mod:`bcgail.experts.dagger`), apart from
it so that the CLI reads their defaults without importing torch."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class DaggerSettings:
    """How the pursuit driver is distilled (``bcgail expert distil``'s flags)."""

    rounds: int = 8
    n_envs: int = 8
    steps: int = 1000  # per env and round: one episode's limit
    epochs: int = 10  # BC epochs over all labelled states, each round
    batch_size: int = 128
    lr: float = 3e-4
    beta_decay: float = 0.5  # round k executes the driver's action with probability this**k
    eval_episodes: int = 20
    eval_seed: int = 10_000
    seed: int = 0

    def validate(self) -> None:
        """Positive sizes and a decay in [0, 1]."""
        for name in ("rounds", "n_envs", "steps", "epochs", "batch_size", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.beta_decay <= 1.0:
            raise ValueError(f"beta_decay must lie in [0, 1], got {self.beta_decay}")
        if self.lr <= 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
