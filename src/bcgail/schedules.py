"""Schedules for alpha, the weight of the BC term: ``L = alpha L_BC + (1 - alpha) L_PG``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


class AlphaSchedule(Protocol):
    """alpha as a function of the iteration index and the env steps taken before it."""

    def __call__(self, iteration: int, env_steps: int) -> float:
        """alpha for the policy update of ``iteration``."""
        ...


@dataclass(frozen=True)
class HalfLife:
    """The paper's decay ``alpha_j = alpha_0 ** j`` with ``alpha_0 = 0.5 ** (1 / H)``.

    ``H`` is in iterations; ``alpha`` is 1 at iteration 0 and 0.5 at iteration ``H``.
    """

    iterations: float

    def __call__(self, iteration: int, env_steps: int) -> float:
        return 0.5 ** (iteration / self.iterations)


@dataclass(frozen=True)
class HalfLifeSteps:
    """The same decay with the half-life in environment steps, so runs with different
    rollout sizes anneal alike: ``alpha = 0.5 ** (env_steps / H_steps)``."""

    steps: float

    def __call__(self, iteration: int, env_steps: int) -> float:
        return 0.5 ** (env_steps / self.steps)


@dataclass(frozen=True)
class Constant:
    """A fixed alpha, never decayed (0 is plain GAIL, 1 pure BC)."""

    alpha: float

    def __call__(self, iteration: int, env_steps: int) -> float:
        return self.alpha
