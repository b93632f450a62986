"""Shared fixtures and helpers: small demonstrations files built from real environments,
the command line in a subprocess, the rollout snapshot checked against the torch policy."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch

from bcgail.data.demonstrations import Demonstrations, save_demos
from bcgail.experts.collect import record_demos
from bcgail.nets.agent import Agent

# Demos built from a recipe go to a fresh folder, never the user's ~/.cache/bcgail: a test
# that needed the 20-lap CarRacing build (80 s) would then show up as slow in every run.
os.environ["BCGAIL_CACHE"] = tempfile.mkdtemp(prefix="bcgail-test-cache-")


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


def bcgail(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None
           ) -> subprocess.CompletedProcess:
    """Run the command line in a subprocess (``env``: variables added to this one's)."""
    return subprocess.run([sys.executable, "-m", "bcgail", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300,
                          env={**os.environ, **env} if env else None)


def assert_clean_error(proc: subprocess.CompletedProcess, fragment: str) -> None:
    """The command failed the way bad input must: exit 2, one ``error:`` line naming it."""
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and fragment in lines[0], lines[0]
    assert "Traceback" not in proc.stderr


def assert_snapshot_matches(agent: Agent, obs: np.ndarray) -> tuple:
    """The rollout snapshot computes what the torch policy does on ``obs``: the same
    action means (Box), the same log-probabilities of sampled actions and the same
    greedy actions (Discrete: together, the logits up to a constant), the same values.

    Returns the snapshot, its sampled actions and their log-probabilities.
    """
    snap = agent.policy.snapshot()
    actions, logp = snap.act(obs, np.random.default_rng(1))
    greedy, _ = snap.act(obs, np.random.default_rng(1), deterministic=True)
    x = torch.from_numpy(obs)
    with torch.no_grad():
        lp, _ = agent.policy.log_prob_entropy(x, torch.from_numpy(actions))
        dist = agent.policy.distribution(x)
        values = agent.policy.value(x).numpy()
    if agent.policy.discrete:
        np.testing.assert_array_equal(greedy, dist.logits.argmax(-1).numpy())
    else:
        np.testing.assert_allclose(greedy, dist.mean.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(logp, lp.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(snap.value(obs), values, rtol=1e-5, atol=1e-5)
    return snap, actions, logp


def assert_same_grads(want: torch.nn.Module, got: torch.nn.Module) -> None:
    """Every parameter of ``got`` has a non-zero gradient equal to ``want``'s (the same
    net's under autograd) to float32 rounding: sums of hundreds of terms that partly
    cancel, so measured against each gradient's own scale."""
    for (name, w), mine in zip(want.named_parameters(), got.parameters(), strict=True):
        assert w.grad is not None and mine.grad is not None, name
        assert mine.grad.abs().sum() > 0, name
        torch.testing.assert_close(mine.grad, w.grad, rtol=1e-4,
                                   atol=1e-5 * float(w.grad.abs().max()),
                                   msg=lambda m, name=name: f"{name}: {m}")
