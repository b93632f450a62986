"""Reward scaling by the running standard deviation of the discounted return."""

from __future__ import annotations

import numpy as np

from bcgail.nets.normalizer import RunningMeanStd


class ReturnStdNormalizer:
    """Divides rewards by the running std of the discounted return ``G = gamma G + r``.

    No mean is subtracted (a shift would change which states the agent prefers to end
    in); ``G`` is reset at every episode end and carried across rollouts.
    """

    def __init__(self, n_envs: int, gamma: float, eps: float = 1e-8) -> None:
        self.gamma, self.eps = gamma, eps
        self.rms = RunningMeanStd(())
        self.ret = np.zeros(n_envs, dtype=np.float64)

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """Normalise ``(T, N)`` rewards; ``dones[t]`` marks episodes ending at step t."""
        returns = np.empty(rewards.shape, dtype=np.float64)
        ret = self.ret
        for t in range(rewards.shape[0]):
            ret = ret * self.gamma + rewards[t]
            returns[t] = ret
            ret = np.where(dones[t], 0.0, ret)
        self.ret = ret
        self.rms.update(returns.reshape(-1))
        return (rewards / np.sqrt(self.rms.var + self.eps)).astype(np.float32)

    def state_dict(self) -> dict:
        """Statistics and the running returns."""
        return {**self.rms.state_dict(), "ret": self.ret.copy()}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.rms.load_state_dict(state)  # type: ignore[arg-type]
        self.ret = np.asarray(state["ret"], dtype=np.float64).copy()
