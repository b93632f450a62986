"""How the grid world trains: the reference learner preset, the learner's optimiser and
schedule options, and the computations that were made cheaper without changing results
(the paired rollout encoders, the critic's reused values, the critic's warm-up)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bcgail.algos.registry import resolve
from bcgail.config import PRESETS, TrainConfig
from bcgail.envs.keydoor import KeyDoorVectorEnv
from bcgail.errors import UserError
from bcgail.learners.base import LearnerConfig, PolicyBatch
from bcgail.learners.policy_gradient import make_policy_gradient
from bcgail.nets.agent import Agent
from bcgail.nets.grid import PairedGridConv
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig
from bcgail.rewards.wasserstein import WassersteinCritic


def conv_agent(size: int) -> Agent:
    env = KeyDoorVectorEnv(1, size)
    return Agent.for_spaces(env.single_observation_space, env.single_action_space,
                            encoder="conv")


def test_hsp_preset_sits_between_env_defaults_and_flags() -> None:
    config, _ = resolve(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail", preset="hsp",
                                            lr=5e-4))
    assert config.lr == 5e-4  # a flag beats the preset
    assert (config.optimizer, config.lr_schedule, config.gamma) == ("rmsprop", "constant", 1.0)
    assert config.batch_size == 8192 and config.minibatches == 1 and config.epochs == 1
    assert config.entropy_coef == 0.0 and config.value_coef == 0.1
    assert config.normalize_advantages is False and config.gae_lambda == 1.0
    assert config.critic == "wasserstein"  # the env's defaults stay under the preset
    plain, _ = resolve(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail"))
    assert (plain.optimizer, plain.lr_schedule, plain.gamma) == ("adam", "linear", 0.99)
    assert plain.gae_lambda == 1.0 and plain.batch_size == 2048
    assert set(PRESETS) == {"hsp"}
    with pytest.raises(UserError, match="unknown preset 'x'"):
        TrainConfig.for_env("KeyDoor-8x8-v0", preset="x")


def test_gae_lambda_is_the_learners_own_unless_given() -> None:
    for learner, expected in (("reinforce", 1.0), ("a2c", 0.95), ("ppo", 0.95)):
        config, _ = resolve(TrainConfig(algo="gail", learner=learner))
        assert config.gae_lambda == expected
    config, _ = resolve(TrainConfig(algo="gail", learner="reinforce", gae_lambda=0.9))
    assert config.gae_lambda == 0.9  # GAE for REINFORCE, as an option
    again, _ = resolve(config)
    assert again == config
    with pytest.raises(UserError, match="gae-lambda must lie in"):
        resolve(TrainConfig(gae_lambda=1.5))


def make_batch(agent: Agent, n: int, seed: int) -> PolicyBatch:
    rng = np.random.default_rng(seed)
    obs = torch.from_numpy(rng.integers(0, 9, size=(n, 36)).astype(np.float32))
    return PolicyBatch(obs, torch.from_numpy(rng.integers(0, 6, n)), torch.zeros(n),
                       torch.zeros(n), torch.from_numpy(rng.normal(3.0, 2.0, n).astype(
                           np.float32)), torch.ones(n))


def test_rmsprop_constant_lr_and_raw_advantages() -> None:
    torch.manual_seed(0)
    agent = conv_agent(6)
    config = LearnerConfig(lr=1e-3, epochs=1, minibatches=1, optimizer="rmsprop",
                           lr_schedule="constant", normalize_advantages=False)
    learner = make_policy_gradient("reinforce", agent.policy, config,
                                   torch.Generator().manual_seed(0))
    opt = learner.optimizer
    assert isinstance(opt, torch.optim.RMSprop)
    assert opt.defaults["alpha"] == 0.97 and opt.defaults["eps"] == 1e-6
    batch = make_batch(agent, 64, 0)
    raw = batch.advantages.clone()
    before = [p.detach().clone() for p in agent.policy.parameters()]
    metrics = learner.update(batch, fraction_done=0.9)
    assert metrics["lr"] == 1e-3  # not decayed by the 90 % of the run done
    torch.testing.assert_close(batch.advantages, raw)  # not normalised
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.policy.parameters()))
    # The default: Adam, linear decay, normalised advantages.
    adam = make_policy_gradient("reinforce", conv_agent(6).policy, LearnerConfig(lr=1e-3),
                                torch.Generator().manual_seed(0))
    batch = make_batch(agent, 64, 1)
    assert isinstance(adam.optimizer, torch.optim.Adam)
    assert adam.update(batch, fraction_done=0.75)["lr"] == pytest.approx(2.5e-4)
    assert abs(float(batch.advantages.mean())) < 1e-5
    assert float(batch.advantages.std()) == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(ValueError, match="unknown optimizer"):
        make_policy_gradient("reinforce", agent.policy, LearnerConfig(optimizer="sgd"),
                             torch.Generator())


def test_paired_rollout_encoders_give_the_separate_encoders_bit_for_bit() -> None:
    torch.manual_seed(1)
    agent = conv_agent(12)
    obs = np.random.default_rng(0).integers(0, 9, size=(256, 144)).astype(np.float32)
    paired = PairedGridConv(agent.policy.encode, agent.policy.value_encode)
    with torch.no_grad():
        fa, fv = paired(torch.from_numpy(obs))
        torch.testing.assert_close(fa, agent.policy.encode(torch.from_numpy(obs)))
        torch.testing.assert_close(fv, agent.policy.value_encode(torch.from_numpy(obs)))
    snap = agent.policy.snapshot()
    a1, l1 = snap.act(obs, np.random.default_rng(3))
    a2, l2, v2 = snap.act_value(obs, np.random.default_rng(3))
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(l1, l2)
    np.testing.assert_array_equal(snap.value(obs), v2)


def grid_pairs(n: int, seed: int, action: int) -> Pairs:
    obs = np.random.default_rng(seed).integers(0, 9, size=(n, 36)).astype(np.float32)
    return Pairs(obs, np.full(n, action, dtype=np.int64), obs)


def test_critic_reward_reuses_its_values_and_warms_up() -> None:
    torch.manual_seed(0)
    config = DiscriminatorConfig(hidden=16, batch_size=64, warmup_iterations=2,
                                 warmup_epochs=6, epochs=2)
    critic = WassersteinCritic(36, 6, True, config, torch.Generator().manual_seed(0),
                               coef=0.1, obs_categories=9, grid=(6, 6))
    assert [critic.epochs_at(j) for j in range(4)] == [6, 6, 2, 2]
    expert, policy = grid_pairs(256, 0, 1), grid_pairs(256, 1, 4)
    steps = []
    original = critic.optimizer.step

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        steps.append(1)
        return original(*args, **kwargs)

    critic.optimizer.step = counted  # type: ignore[method-assign]
    metrics = critic.update(policy, expert, iteration=0)
    assert len(steps) == 6 * 256 // 64  # warm-up epochs x minibatches
    steps.clear()
    critic.update(policy, expert, iteration=2)
    assert len(steps) == 2 * 256 // 64
    assert np.isfinite(metrics["critic_gap"])
    env = np.zeros(256)
    cached = critic.reward(policy, env)
    # Another Pairs object with the same rows is computed afresh: the same rewards.
    fresh = critic.reward(Pairs(policy.obs.copy(), policy.actions.copy()), env)
    np.testing.assert_allclose(cached, fresh, rtol=1e-6, atol=1e-7)


def test_disc_encoder_picks_the_critics_own_encoder() -> None:
    from bcgail.algos.registry import method_for
    from bcgail.nets.grid import GridPairNet
    from bcgail.training import make_reward_model

    env = KeyDoorVectorEnv(1, 8)
    spaces = env.single_observation_space, env.single_action_space
    for disc_encoder, conv in ((None, True), ("conv", True), ("mlp", False)):
        config = TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail", disc_encoder=disc_encoder)
        critic = make_reward_model(config, method_for("gail"), *spaces,
                                   torch.Generator().manual_seed(0))
        assert isinstance(critic, WassersteinCritic)
        assert isinstance(critic.net, GridPairNet) == conv
        if not conv:  # the flat one-hot grid and the one-hot action
            assert critic.net[0].in_features == 64 * 9 + 6
    with pytest.raises(UserError, match="disc-encoder must be one of"):
        TrainConfig.for_env("KeyDoor-8x8-v0", disc_encoder="cnn").validate()


def test_bc_pretrain_gail_warms_its_critic_up_on_the_bc_policys_rollout(tmp_path,
                                                                         monkeypatch) -> None:
    from bcgail import training
    from bcgail.learners.base import MinibatchLearner
    from bcgail.learners.rollout import RolloutCollector

    events: list[tuple] = []
    fit_bc, collect = training._fit_bc, RolloutCollector.collect
    critic_update, learner_update = WassersteinCritic.update, MinibatchLearner.update

    def params(net: torch.nn.Module) -> list[torch.Tensor]:
        return [p.detach().clone() for p in net.parameters()]

    def spy_fit_bc(cfg, agent, *args, **kwargs):  # type: ignore[no-untyped-def]
        fit_bc(cfg, agent, *args, **kwargs)
        events.append(("bc done", params(agent.policy)))

    def spy_collect(self, policy):  # type: ignore[no-untyped-def]
        events.append(("collect", params(policy.net)))
        return collect(self, policy)

    def spy_critic(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
        events.append(("critic", iteration, self.epochs_at(iteration)))
        return critic_update(self, policy, expert, iteration)

    def spy_learner(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        events.append(("learner",))
        return learner_update(self, *args, **kwargs)

    monkeypatch.setattr(training, "_fit_bc", spy_fit_bc)
    monkeypatch.setattr(RolloutCollector, "collect", spy_collect)
    monkeypatch.setattr(WassersteinCritic, "update", spy_critic)
    monkeypatch.setattr(MinibatchLearner, "update", spy_learner)
    config = TrainConfig.for_env("KeyDoor-8x8-v0", algo="bc-pretrain-gail", steps=384,
                                 n_envs=8, n_steps=16, n_demos=20, bc_epochs=3,
                                 disc_warmup_iterations=2, disc_warmup_epochs=4,
                                 disc_epochs=2, eval_episodes=1)
    training.run(training.prepare(config, tmp_path / "run"), tensorboard=False)
    kinds = [e[0] for e in events]
    assert kinds[:5] == ["bc done", "collect", "critic", "learner", "collect"]
    # The first rollout is the BC policy's, and the critic's warm-up epochs train on it
    # before the policy's first update.
    for a, b in zip(events[0][1], events[1][1]):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert [e[1:] for e in events if e[0] == "critic"] == [(0, 4), (1, 4), (2, 2)]


def test_large_minibatches_in_chunks_give_the_same_update(monkeypatch) -> None:
    import copy

    import bcgail.learners.base as base

    torch.manual_seed(2)
    agent = conv_agent(6)
    # No clipping: a clipped gradient would hide a wrongly scaled sum of chunks.
    config = LearnerConfig(lr=1e-3, epochs=1, minibatches=1, optimizer="rmsprop",
                           lr_schedule="constant", normalize_advantages=False,
                           max_grad_norm=1e9)
    results = []
    for chunk_rows in (1 << 20, 1024):  # one pass over 3,000 rows, then chunks of 1,024
        monkeypatch.setattr(base, "CHUNK_ROWS", chunk_rows)
        policy = copy.deepcopy(agent.policy)
        learner = make_policy_gradient("reinforce", policy, config,
                                       torch.Generator().manual_seed(0))
        metrics = learner.update(make_batch(agent, 3000, 5), fraction_done=0.0)
        # The (clipped) gradient of the one step taken is left in .grad.
        results.append(([p.grad.clone() for p in policy.parameters()], metrics))
    (g_one, m_one), (g_chunked, m_chunked) = results
    assert max(float(g.abs().max()) for g in g_one) > 1e-3
    for a, b in zip(g_one, g_chunked):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)
    for key in ("policy_loss", "value_loss", "entropy"):
        assert m_chunked[key] == pytest.approx(m_one[key], rel=1e-5)
