"""Numerical faults stop the run with exit status 3 and keep the last good checkpoint;
data files with pickled payloads are refused without running them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from bcgail.pipeline import training
from bcgail.checkpoint import CHECKPOINT, load_checkpoint
from bcgail.config import TrainConfig
from bcgail.errors import NumericalError, UserError
from bcgail.learners.loop import params_finite
from bcgail.metrics import read_metrics
from bcgail.nets.agent import Agent
from bcgail.rewards.gail import GAILDiscriminator

SMALL = dict(algo="gail", env="Pendulum-v1", n_demos=2, steps=2560, n_envs=2, n_steps=256,
             minibatches=4, epochs=2, disc_warmup_epochs=2, eval_episodes=1)


def test_nan_reward_stops_the_run_and_keeps_the_last_checkpoint(
        pendulum_demos_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"n": 0}
    real = GAILDiscriminator.reward

    def poisoned(self, policy, env_rewards):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        r = real(self, policy, env_rewards)
        return np.full_like(r, np.nan) if calls["n"] == 3 else r

    monkeypatch.setattr(GAILDiscriminator, "reward", poisoned)
    out = tmp_path / "run"
    prep = training.prepare(TrainConfig(**SMALL, demos=str(pendulum_demos_file)), out)
    with pytest.raises(NumericalError, match="non-finite .*rewards.* at iteration 2"):
        training.run(prep, tensorboard=False)
    assert load_checkpoint(out / CHECKPOINT)["iteration"] == 2
    assert [r["iteration"] for r in read_metrics(out / "metrics.csv")] == ["0", "1"]
    assert not (out / "final.json").exists()


def test_cli_exits_3_on_divergence(pendulum_demos_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "bcgail", "train", "--algo", "gail", "--env", "Pendulum-v1",
         "--demos", str(pendulum_demos_file), "--steps", "1024", "--n-envs", "2", "--n-steps",
         "256", "--minibatches", "4", "--epochs", "2", "--disc-warmup-epochs", "2",
         "--lr", "1e30", "--out", str(out), "--quiet", "--no-tensorboard"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3
    # The start line says what runs; after it, the one error line and nothing else.
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("start: gail on Pendulum-v1"), proc.stderr
    assert lines[1].startswith("error: non-finite"), proc.stderr
    assert not (out / "final.json").exists()


class Payload:
    """Unpickling this object would create ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (Path.touch, (self.marker,))


def test_checkpoint_and_policy_with_a_pickle_payload_are_refused(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    for name in (CHECKPOINT, "policy.pt"):
        torch.save({"iteration": 1, "evil": Payload(marker)}, tmp_path / name)
    with pytest.raises(UserError, match="cannot load checkpoint"):
        load_checkpoint(tmp_path / CHECKPOINT)
    with pytest.raises(UserError, match="cannot load policy"):
        Agent.load(tmp_path / "policy.pt")
    assert not marker.exists()
    # Unpickling it for real would run the payload: the guard above is what stops it.
    torch.load(tmp_path / CHECKPOINT, weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_any_non_finite_parameter_is_found(bad: float) -> None:
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Linear(4, 2))
    assert params_finite(net)
    with torch.no_grad():
        net[1].weight[1, 2] = bad
    assert not params_finite(net)


def test_parameters_whose_sum_overflows_are_still_finite() -> None:
    # The quick check sums the parameters; a sum past float32's range must fall back to
    # looking at each one, not report a fault.
    net = torch.nn.Linear(4, 4)
    with torch.no_grad():
        net.weight.fill_(3e38)
    assert not torch.isfinite(net.weight.sum())
    assert params_finite(net)
