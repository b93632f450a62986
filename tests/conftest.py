"""Shared fixtures: small demonstrations files built from real environments."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from bcgail.data.demonstrations import Demonstrations, describe_space, save_demos
from bcgail.evaluation import random_returns, run_episodes


def cartpole_controller(obs: np.ndarray) -> int:
    """A linear controller that balances CartPole for the full 500 steps."""
    x, x_dot, theta, theta_dot = obs
    return int(theta + 0.5 * theta_dot + 0.01 * x + 0.1 * x_dot > 0)


def rollout_demos(env_id: str, policy, episodes: int, seed: int = 0) -> Demonstrations:
    """Record ``episodes`` episodes of ``policy(obs) -> action`` in our format."""
    env = gym.make(env_id)
    obs_rows: list = []
    act_rows: list = []
    result, terminated = run_episodes(
        env, policy, episodes, seed,
        lambda obs, a: (obs_rows.append(np.asarray(obs, np.float32)), act_rows.append(a)))
    lengths, returns = result.lengths, result.returns
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    rand = random_returns(env_id, 5)
    meta = {"env_id": env_id, "observation_space": describe_space(env.observation_space),
            "action_space": describe_space(env.action_space), "source": {"kind": "test"},
            "expert_return": {"mean": float(np.mean(returns)), "std": float(np.std(returns)),
                              "episodes": episodes},
            "random_return": {"mean": rand.mean, "std": rand.std, "episodes": 5}}
    actions = np.asarray(act_rows, np.int64 if discrete else np.float32)
    return Demonstrations(np.stack(obs_rows), actions, np.asarray(lengths, np.int64),
                          np.asarray(returns, np.float64), np.asarray(terminated, bool), meta)


def pendulum_controller(obs: np.ndarray) -> np.ndarray:
    """A crude energy-shaping swing-up controller for Pendulum (a plausible expert)."""
    cos, sin, vel = obs
    theta = np.arctan2(sin, cos)
    if cos > 0.8:
        u = -10.0 * theta - 1.0 * vel
    else:
        energy = 0.5 * vel**2 + 10.0 * (cos - 1)
        u = -1.0 * vel * energy
    return np.clip(np.array([u], np.float32), -2.0, 2.0)


@pytest.fixture(scope="session")
def cartpole_demos_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A CartPole-v1 demos file (8 episodes of a 500-return controller)."""
    path = tmp_path_factory.mktemp("demos") / "cartpole.npz"
    save_demos(rollout_demos("CartPole-v1", cartpole_controller, 8), path)
    return path


@pytest.fixture(scope="session")
def pendulum_demos_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Pendulum-v1 demos file (4 episodes of a swing-up controller)."""
    path = tmp_path_factory.mktemp("demos") / "pendulum.npz"
    save_demos(rollout_demos("Pendulum-v1", pendulum_controller, 4), path)
    return path
