"""The authors' behaviours as switches (our defaults stay): raw-state BC pretraining,
sampled actions for the reward models, untrained GAIL, and the untrained-policy anchor."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from bcgail.pipeline import training
from bcgail.algos.registry import resolve
from bcgail.config import TrainConfig
from bcgail.data.demonstrations import load_demos
from bcgail.errors import UserError
from bcgail.evaluation import gaussian_random_returns, random_returns
from bcgail.metrics import read_metrics
from bcgail.nets.agent import Agent
from bcgail.nets.mlp import flat_params
from bcgail.rewards.gail import GAILDiscriminator

SMALL = dict(env="Pendulum-v1", n_demos=2, n_envs=2, n_steps=256, minibatches=4, epochs=2,
             disc_warmup_iterations=1, disc_warmup_epochs=2, disc_epochs=1, bc_epochs=15,
             eval_episodes=1)


def _config(demos: Path, **kwargs) -> TrainConfig:
    return TrainConfig(**{**SMALL, "demos": str(demos), **kwargs})


def test_pretrain_obs_raw_trains_bc_on_raw_states_then_starts_a_fresh_filter(
        pendulum_demos_file: Path, tmp_path: Path) -> None:
    demos = load_demos(pendulum_demos_file).first(2)
    raw, _ = resolve(_config(pendulum_demos_file, algo="bc-pretrain-gail", pretrain_obs="raw"))
    ours, _ = resolve(_config(pendulum_demos_file, algo="bc-pretrain-gail"))
    # Ours keeps the expert-fitted filter frozen from the start; the authors' GAIL phase
    # runs the usual filter, updated by rollouts until iteration 10.
    assert ours.freeze_obs_norm_at == 0 and raw.freeze_obs_norm_at == 10

    fitted = {}
    for name, cfg in (("raw", raw), ("frozen", ours)):
        agent = Agent.for_spaces(*training._spaces(cfg.env))
        training._fit_bc(dataclasses.replace(cfg, bc_epochs=300, bc_patience=300), agent,
                         demos, torch.Generator().manual_seed(0), tmp_path / name)
        fitted[name] = agent
    # frozen: fitted to the training episode's states; raw: the filter never saw a state.
    assert fitted["frozen"].normalizer.frozen
    assert not np.allclose(fitted["frozen"].normalizer.rms.mean, 0)
    assert not fitted["raw"].normalizer.frozen
    np.testing.assert_array_equal(fitted["raw"].normalizer.rms.mean, 0)
    # BC on raw states learned: its training loss fell over the epochs.
    history = read_metrics(tmp_path / "raw" / "bc_history.csv")
    # (measured: 1.24 -> 1.10 over 300 epochs on 200 states)
    assert float(history[-1]["train_loss"]) < float(history[0]["train_loss"]) - 0.07

    out = tmp_path / "run"
    training.run(training.prepare(dataclasses.replace(raw, steps=1024), out),
                 tensorboard=False)
    state = torch.load(out / "policy.pt", weights_only=True)
    # The GAIL phase's filter counted its own rollouts (2 iterations x 512 states).
    assert float(state["obs_norm"]["count"]) == pytest.approx(1024, abs=1)


def _recorded_policy_actions(monkeypatch: pytest.MonkeyPatch, config: TrainConfig,
                             out: Path) -> np.ndarray:
    seen: list[np.ndarray] = []
    original = GAILDiscriminator.update

    def spy(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
        seen.append(np.array(policy.actions))
        return original(self, policy, expert, iteration)

    monkeypatch.setattr(GAILDiscriminator, "update", spy)
    training.run(training.prepare(config, out), tensorboard=False)
    return np.concatenate(seen)


def test_disc_actions_sampled_shows_the_discriminator_the_unclipped_sample(
        pendulum_demos_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    base = dict(algo="gail", steps=1024)
    executed = _recorded_policy_actions(monkeypatch, _config(pendulum_demos_file, **base),
                                        tmp_path / "executed")
    sampled = _recorded_policy_actions(
        monkeypatch, _config(pendulum_demos_file, disc_actions="sampled", **base),
        tmp_path / "sampled")
    # Pendulum's torque bound is 2; a std-1 Gaussian sample exceeds it a few % of the time.
    assert np.abs(executed).max() <= 2.0
    assert np.abs(sampled).max() > 2.0
    # Same seed, same first rollout: its executed actions are the sampled ones clipped
    # (later rollouts differ, as the two discriminators were trained on different actions).
    first = 2 * 256
    np.testing.assert_array_equal(np.clip(sampled[:first], -2, 2), executed[:first])


def test_untrained_gail_never_trains_its_discriminator_and_has_no_bc_term(
        pendulum_demos_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    config, method = resolve(_config(pendulum_demos_file, algo="gail",
                                     frozen_discriminator=True, steps=1024))
    assert config.alpha is None and not method.bc_term
    weights: list[torch.Tensor] = []
    original = GAILDiscriminator.update

    def spy(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
        weights.append(flat_params(self.net).clone())
        return original(self, policy, expert, iteration)

    monkeypatch.setattr(GAILDiscriminator, "update", spy)
    out = tmp_path / "untrained"
    training.run(training.prepare(config, out), tensorboard=False)
    assert len(weights) == 2 and torch.equal(weights[0], weights[1])
    rows = read_metrics(out / "metrics.csv")
    assert [float(r["alpha"]) for r in rows] == [0.0, 0.0]
    assert all(r["bc_loss"] == "" for r in rows)
    with pytest.raises(UserError, match="frozen-discriminator applies to gail and bc-gail"):
        resolve(_config(pendulum_demos_file, algo="sail", frozen_discriminator=True))


def test_the_untrained_gaussian_anchor_pays_the_control_cost_of_unclipped_samples() -> None:
    # Reacher charges sum(a^2) on the action it is given: std-1 samples cost more than
    # uniform samples in [-1, 1] (measured: about -112 against -44 over 20 episodes).
    gauss = gaussian_random_returns("Reacher-v5", episodes=4)
    uniform = random_returns("Reacher-v5", episodes=4)
    assert gauss.mean < uniform.mean - 30
    assert gaussian_random_returns("Reacher-v5", episodes=4).returns == gauss.returns
