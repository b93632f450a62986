"""Generalised advantage estimation with separate termination and truncation."""

from __future__ import annotations

import numpy as np


def gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray,
        terminated: np.ndarray, truncated: np.ndarray, gamma: float, lam: float,
        truncation: str = "bootstrap") -> tuple[np.ndarray, np.ndarray]:
    """Advantages and value targets for a ``(T, N)`` rollout.

    ``next_values[t]`` is V of the state after step t: the next row's value within an
    episode, V(final observation) where the episode was truncated (so a time limit is
    bootstrapped, as if it had gone on), anything where it terminated (masked out).
    The advantage recursion is cut at every episode end, terminated or truncated.
    ``lam = 1`` gives discounted Monte-Carlo returns minus the baseline.

    ``truncation="zero"`` is the authors' handling of a time limit (the ``bad_masks`` of
    pytorch-a2c-ppo-acktr): the truncated step's advantage is 0 and its value target its
    own value, so that step teaches neither net anything.
    """
    if truncation not in ("bootstrap", "zero"):
        raise ValueError(f"truncation is 'bootstrap' or 'zero', not {truncation!r}")
    T = rewards.shape[0]
    not_terminated = 1.0 - terminated.astype(np.float32)
    not_done = 1.0 - np.logical_or(terminated, truncated).astype(np.float32)
    deltas = rewards + gamma * next_values * not_terminated - values
    adv = np.zeros_like(rewards, dtype=np.float32)
    last = np.zeros(rewards.shape[1:], dtype=np.float32)
    zero = truncation == "zero"
    kept = 1.0 - truncated.astype(np.float32)
    for t in range(T - 1, -1, -1):
        last = deltas[t] + gamma * lam * not_done[t] * last
        if zero:
            last = last * kept[t]
        adv[t] = last
    return adv, adv + values
