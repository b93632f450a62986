"""Evaluating a policy over whole episodes, and the expert-normalised score."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bcgail.envs import make_env
from bcgail.nets.agent import Agent


@dataclass
class EvalResult:
    """Returns of ``episodes`` evaluation episodes."""

    returns: list[float]
    lengths: list[int]

    @property
    def mean(self) -> float:
        """Mean return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of the return."""
        return float(np.std(self.returns))


def evaluate(agent: Agent, env_id: str, episodes: int = 20, seed: int = 10_000,
             deterministic: bool = False) -> EvalResult:
    """Run ``episodes`` full episodes; stochastic actions by default, as in the paper.

    Each episode ``k`` resets with seed ``seed + k``, so two evaluations of the same policy
    see the same start states. The filter is read, never updated.
    """
    env = make_env(env_id)
    policy = agent.policy.snapshot()
    rng = np.random.default_rng(seed)
    discrete = policy.discrete
    low = None if discrete else env.action_space.low
    high = None if discrete else env.action_space.high
    returns, lengths = [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, length, done = 0.0, 0, False
        while not done:
            action, _ = policy.act(agent.normalize_flat(obs[None]), rng, deterministic)
            a = int(action[0]) if discrete else np.clip(action[0], low, high)
            obs, reward, term, trunc, _ = env.step(a)
            total += float(reward)
            length += 1
            done = term or trunc
        returns.append(total)
        lengths.append(length)
    env.close()
    return EvalResult(returns, lengths)


def random_returns(env_id: str, episodes: int = 20, seed: int = 20_000) -> EvalResult:
    """Returns of a uniform-random policy, the lower anchor of the normalised score."""
    env = make_env(env_id)
    env.action_space.seed(seed)
    returns, lengths = [], []
    for k in range(episodes):
        env.reset(seed=seed + k)
        total, length, done = 0.0, 0, False
        while not done:
            _, reward, term, trunc, _ = env.step(env.action_space.sample())
            total += float(reward)
            length += 1
            done = term or trunc
        returns.append(total)
        lengths.append(length)
    env.close()
    return EvalResult(returns, lengths)


def normalized_score(ret: float, expert: float, random: float) -> float:
    """``(R - R_random) / (R_expert - R_random)``: 0 is random, 1 is the expert."""
    if expert == random:
        raise ValueError("expert and random returns are equal; the score is undefined")
    return (ret - random) / (expert - random)
