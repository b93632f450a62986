"""Shared fixtures: small demonstrations files built from real environments."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bcgail.data.demonstrations import Demonstrations, save_demos
from bcgail.experts.collect import record_demos


def cartpole_controller(obs: np.ndarray) -> int:
    """A linear controller that balances CartPole for the full 500 steps."""
    x, x_dot, theta, theta_dot = obs
    return int(theta + 0.5 * theta_dot + 0.01 * x + 0.1 * x_dot > 0)


def rollout_demos(env_id: str, policy, episodes: int, seed: int = 0) -> Demonstrations:
    """Record ``episodes`` episodes of ``policy(obs) -> action`` in our format."""
    return record_demos(env_id, policy, episodes, seed, {"kind": "test"}, random_episodes=5)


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
