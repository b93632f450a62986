"""Evaluating a policy over whole episodes, and the expert-normalised score."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from bcgail.envs import make_env
from bcgail.utils.scores import normalized_score  # noqa: F401  (re-exported: one definition)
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


def run_episodes(env: gym.Env, act: Callable[[np.ndarray], Any], episodes: int, seed: int,
                 on_step: Callable[[np.ndarray, Any], None] | None = None,
                 on_episode: Callable[[int, float], None] | None = None,
                 on_frame: Callable[[], None] | None = None
                 ) -> tuple[EvalResult, list[bool]]:
    """Play ``episodes`` whole episodes with ``act(obs) -> action``.

    Episode ``k`` resets with seed ``seed + k``, so two runs see the same start states.
    ``on_step(obs, action)`` sees every transition (demonstration recording),
    ``on_episode(k, return)`` every finished episode (progress), and ``on_frame()`` is
    called after each reset and step (video recording). Returns the returns and lengths,
    and whether each episode terminated (rather than truncated).
    """
    returns, lengths, terminated = [], [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        if on_frame is not None:
            on_frame()
        total, length, done, term = 0.0, 0, False, False
        while not done:
            action = act(obs)
            if on_step is not None:
                on_step(obs, action)
            obs, reward, term, trunc, _ = env.step(action)
            if on_frame is not None:
                on_frame()
            total += float(reward)
            length += 1
            done = term or trunc
        returns.append(total)
        lengths.append(length)
        terminated.append(bool(term))
        if on_episode is not None:
            on_episode(k, total)
    return EvalResult(returns, lengths), terminated


def agent_actor(agent: Agent, env: gym.Env, rng: np.random.Generator, deterministic: bool
                ) -> Callable[[np.ndarray], Any]:
    """``act(obs)`` for one env: the agent's action, clipped to the bounds for Box spaces."""
    policy = agent.policy.snapshot()
    space = env.action_space

    def act(obs: np.ndarray) -> Any:
        action, _ = policy.act(agent.normalize_flat(obs[None]), rng, deterministic)
        if policy.discrete:
            return int(action[0])
        return np.clip(action[0], space.low, space.high).astype(np.float32)

    return act


def evaluate(agent: Agent, env_id: str, episodes: int = 20, seed: int = 10_000,
             deterministic: bool = False,
             on_episode: Callable[[int, float], None] | None = None) -> EvalResult:
    """Run ``episodes`` full episodes; stochastic actions by default, as in the paper.

    The observation filter is read, never updated. ``on_episode(k, return)`` is called
    after each episode.
    """
    env = make_env(env_id)
    act = agent_actor(agent, env, np.random.default_rng(seed), deterministic)
    result, _ = run_episodes(env, act, episodes, seed, on_episode=on_episode)
    env.close()
    return result


def random_returns(env_id: str, episodes: int = 20, seed: int = 20_000) -> EvalResult:
    """Returns of a uniform-random policy, the lower anchor of the normalised score."""
    env = make_env(env_id)
    env.action_space.seed(seed)
    result, _ = run_episodes(env, lambda obs: env.action_space.sample(), episodes, seed)
    env.close()
    return result


def gaussian_random_returns(env_id: str, episodes: int = 20, seed: int = 20_000
                            ) -> EvalResult:
    """Returns of the untrained policy: a freshly initialised agent (action mean near 0,
    std 1) whose sampled actions go to the env unclipped.

    This is what the paper's Random row measures (method.md section 7): in MuJoCo the
    simulator clamps the controls, but the control cost is paid on the unclipped sample,
    so it scores below the uniform-random anchor on tasks with a control cost.
    """
    env = make_env(env_id)
    with torch.random.fork_rng():
        torch.manual_seed(seed)  # the untrained weights, without touching the caller's RNG
        agent = Agent.for_spaces(env.observation_space, env.action_space)
    policy = agent.policy.snapshot()
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> Any:
        action, _ = policy.act(agent.normalize_flat(obs[None]), rng)
        return int(action[0]) if policy.discrete else action[0].astype(np.float32)

    result, _ = run_episodes(env, act, episodes, seed)
    env.close()
    return result
