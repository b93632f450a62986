"""Running mean / variance statistics, used for observation and return normalisation."""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    """Mean and variance of a stream of arrays, merged batch by batch (Chan et al.).

    Args:
        shape: shape of one sample.
        epsilon: initial pseudo-count, so the first batch does not divide by zero.
    """

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4) -> None:
        self.mean = np.zeros(shape, dtype=np.float64)
        self.var = np.ones(shape, dtype=np.float64)
        self.count = float(epsilon)

    def update(self, batch: np.ndarray) -> None:
        """Merge a batch of samples (first axis = samples) into the statistics."""
        batch = np.asarray(batch, dtype=np.float64)
        n = batch.shape[0]
        if n == 0:
            return
        b_mean = batch.mean(axis=0)
        b_var = batch.var(axis=0)
        delta = b_mean - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
        self.var = m2 / total
        self.count = total

    def state_dict(self) -> dict[str, np.ndarray]:
        """Return the statistics as plain arrays."""
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": np.array(self.count)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore statistics saved by :meth:`state_dict`."""
        self.mean = np.asarray(state["mean"], dtype=np.float64).copy()
        self.var = np.asarray(state["var"], dtype=np.float64).copy()
        self.count = float(np.asarray(state["count"]))


class ObservationNormalizer:
    """Running observation normalisation ``clip((x - mean) / sqrt(var + eps), -clip, clip)``.

    The statistics are updated explicitly (``update``) so that callers decide which states
    count: the agent's own rollouts do, expert states never do.
    """

    def __init__(self, shape: tuple[int, ...], clip: float = 10.0, eps: float = 1e-8,
                 enabled: bool = True) -> None:
        self.rms = RunningMeanStd(shape)
        self.clip = clip
        self.eps = eps
        self.enabled = enabled
        self.frozen = False
        self._refresh()

    def _refresh(self) -> None:
        # Cache float32 scale and shift: normalising runs once per env step.
        self._mean = self.rms.mean.astype(np.float32)
        self._inv_std = (1.0 / np.sqrt(self.rms.var + self.eps)).astype(np.float32)

    def update(self, batch: np.ndarray) -> None:
        """Merge raw observations into the statistics unless frozen or disabled."""
        if self.enabled and not self.frozen:
            self.rms.update(batch.reshape(-1, *self.rms.mean.shape))
            self._refresh()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Normalise raw observations (any leading batch shape) to float32; a disabled
        filter passes uint8 images through as they are (the CNNs scale them)."""
        if not self.enabled and isinstance(obs, np.ndarray) and obs.dtype == np.uint8:
            # A float copy of every frame would be 4x the memory of rollouts and demos.
            return obs
        obs = np.asarray(obs, dtype=np.float32)
        if not self.enabled:
            return obs
        return np.clip((obs - self._mean) * self._inv_std, -self.clip, self.clip)

    def state_dict(self) -> dict[str, object]:
        """Statistics and flags as plain values."""
        return {**self.rms.state_dict(), "frozen": self.frozen, "enabled": self.enabled}

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.rms.load_state_dict(state)  # type: ignore[arg-type]
        self.frozen = bool(state.get("frozen", False))
        self.enabled = bool(state.get("enabled", True))
        self._refresh()
