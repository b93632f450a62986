"""How the grid world trains: the reference learner preset, the learner's optimiser and
schedule options, and the computations that were made cheaper without changing results
(the paired rollout encoders, the critic's reused values, the critic's warm-up)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bcgail.algos.registry import resolve
from bcgail.config import PRESETS, TrainConfig
from bcgail.envs.keydoor.env import KeyDoorVectorEnv
from bcgail.errors import UserError
from bcgail.learners.base import LearnerConfig, PolicyBatch
from bcgail.learners.policy_gradient import make_policy_gradient
from bcgail.nets.agent import Agent
from bcgail.nets.grid import PairedGridConv
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig, GAILDiscriminator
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
    assert config.critic == "logd"  # the env's defaults stay under the preset
    assert config.learner == "reinforce"  # the preset's learner over the method's PPO
    plain, _ = resolve(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail"))
    assert (plain.optimizer, plain.lr_schedule, plain.gamma) == ("adam", "linear", 0.99)
    # Without the preset GAIL takes its own learner: PPO, GAE 0.95, 4 epochs x 4 minibatches.
    assert plain.learner == "ppo" and plain.gae_lambda == 0.95 and plain.batch_size == 2048
    assert (plain.epochs, plain.minibatches) == (4, 4)
    baseline, _ = resolve(TrainConfig.for_env("KeyDoor-8x8-v0", algo="reinforce"))
    assert baseline.learner == "reinforce" and baseline.epochs == 1 and baseline.gae_lambda == 1.0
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
    from bcgail.nets.lookup import EgoLookupPairNet
    from bcgail.rewards.log_d import LogDReward
    from bcgail.algos.compose import make_reward_model

    env = KeyDoorVectorEnv(1, 8)
    spaces = env.single_observation_space, env.single_action_space
    for disc_encoder, conv in (("conv", True), ("mlp", False), ("ego", True)):
        # The paper's critic, reading the action as one more input.
        config = TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail", disc_encoder=disc_encoder,
                                     critic="wasserstein", disc_action_input="concat")
        critic = make_reward_model(config, method_for("gail"), *spaces,
                                   torch.Generator().manual_seed(0))
        assert isinstance(critic, WassersteinCritic)
        assert isinstance(critic.net, GridPairNet) == conv
        if not conv:  # the flat one-hot grid and the one-hot action
            assert critic.net[0].in_features == 64 * 9 + 6
        else:  # ego: the 15x15 view of the 8x8 grid, with one more id for "outside"
            ego = disc_encoder == "ego"
            assert critic.net.state_dim == (15 * 15 * 10 if ego else 64 * 9)
    # The grid's default: GAIL's discriminator with the log D reward, one output per
    # action, over the lookup of the grid's default encoder (ego-mlp).
    default = make_reward_model(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail"),
                                method_for("gail"), *spaces, torch.Generator().manual_seed(0))
    assert isinstance(default, LogDReward) and isinstance(default.net, EgoLookupPairNet)
    # The Wasserstein critic has no lookup form: refused, never silently another net.
    with pytest.raises(ValueError, match="lookup"):
        make_reward_model(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail",
                                              critic="wasserstein"),
                          method_for("gail"), *spaces, torch.Generator().manual_seed(0))
    with pytest.raises(UserError, match="disc_encoder must be one of"):
        TrainConfig.for_env("KeyDoor-8x8-v0", disc_encoder="cnn").validate()


def test_bc_pretrain_gail_warms_its_critic_up_on_the_bc_policys_rollout(tmp_path,
                                                                         monkeypatch) -> None:
    from bcgail.pipeline import training
    from bcgail.learners.base import MinibatchLearner
    from bcgail.learners.rollout import RolloutCollector

    events: list[tuple] = []
    fit_bc, collect = training._fit_bc, RolloutCollector.collect
    # The grid's default critic (log D) trains with GAIL's discriminator's update.
    critic_update, learner_update = GAILDiscriminator.update, MinibatchLearner.update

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
    monkeypatch.setattr(GAILDiscriminator, "update", spy_critic)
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


def test_disc_action_input_head_scores_each_action_from_the_state() -> None:
    from bcgail.algos.registry import method_for
    from bcgail.nets.grid import ActionHead, GridPairNet
    from bcgail.algos.compose import make_reward_model

    env = KeyDoorVectorEnv(1, 8)
    spaces = env.single_observation_space, env.single_action_space
    assert TrainConfig().disc_action_input == "concat"  # the default, MuJoCo's included
    # the plain grid's convolution, whose one-hot rows this test builds by hand
    config = TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail", disc_action_input="head",
                                 disc_encoder="conv")
    config.validate()
    critic = make_reward_model(config, method_for("gail"), *spaces,
                               torch.Generator().manual_seed(0))
    assert isinstance(critic.net, GridPairNet) and critic.net.action_head
    assert critic.net.head[-1].out_features == 6  # one output per action
    obs = np.random.default_rng(0).integers(0, 9, size=(5, 64)).astype(np.float32)
    per_action = np.stack([critic.logits(Pairs(obs, np.full(5, a))).numpy()
                           for a in range(6)], 1)
    with torch.no_grad():
        x = torch.nn.functional.one_hot(torch.as_tensor(obs).long(), 9).flatten(1).float()
        direct = critic.net.head(critic.net.encoder.from_one_hot(x)).numpy()
    np.testing.assert_allclose(per_action, direct, rtol=1e-5, atol=1e-6)
    # A mix of two one-hot actions (the gradient penalty's interpolates) mixes their values.
    mix = torch.cat([x[:1], torch.tensor([[0.0, 0.25, 0.0, 0.0, 0.75, 0.0]])], dim=1)
    with torch.no_grad():
        mixed = float(critic.net(mix))
    assert mixed == pytest.approx(0.25 * direct[0, 1] + 0.75 * direct[0, 4], rel=1e-5)
    # The flat-MLP critic gets the same head; the concat default keeps its input layer.
    flat = make_reward_model(TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail",
                                                 disc_encoder="mlp", disc_action_input="head"),
                             method_for("gail"), *spaces, torch.Generator().manual_seed(0))
    assert isinstance(flat.net, ActionHead) and flat.net.body[0].in_features == 64 * 9
    assert flat.net.body[-1].out_features == 6
    with pytest.raises(UserError, match="disc-action-input must be one of concat, head"):
        TrainConfig.for_env("KeyDoor-8x8-v0", disc_action_input="onehot").validate()
    from bcgail.overrides import parse_sets, settable_fields

    assert "disc_action_input (str; concat)" in settable_fields()
    assert parse_sets(["disc_action_input=head"]) == {"disc_action_input": "head"}


def test_disc_action_input_head_learns_which_action_the_expert_takes() -> None:
    # Same states, expert action 1 and policy action 4: only the action tells them apart.
    torch.manual_seed(0)
    obs = np.random.default_rng(3).integers(0, 9, size=(512, 36)).astype(np.float32)
    expert = Pairs(obs, np.ones(512, dtype=np.int64), obs)
    policy = Pairs(obs, np.full(512, 4, dtype=np.int64), obs)
    critic = WassersteinCritic(36, 6, True, DiscriminatorConfig(hidden=16, epochs=20,
                                                                warmup_iterations=0),
                               torch.Generator().manual_seed(0), obs_categories=9,
                               grid=(6, 6), action_head=True)
    metrics = critic.update(policy, expert, iteration=0)
    assert metrics["critic_gap"] > 0.5
    env = np.zeros(512)
    assert critic.reward(expert, env).mean() > 0 > critic.reward(policy, env).mean()


def test_disc_action_input_head_is_refused_for_box_actions(tmp_path) -> None:
    from bcgail.pipeline.training import prepare

    config = TrainConfig.for_env("Hopper-v5", algo="gail", disc_action_input="head")
    with pytest.raises(UserError, match="disc_action_input=head needs discrete actions"):
        prepare(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_critic_action_negatives_rank_the_expert_action_in_its_own_state() -> None:
    # Expert and policy pairs share the states and the action, so the WGAN loss alone has
    # nothing to tell apart; the negatives term still raises the expert's action (1) above
    # the other actions in the expert's states.
    obs = np.random.default_rng(4).integers(0, 9, size=(512, 36)).astype(np.float32)
    expert = Pairs(obs, np.ones(512, dtype=np.int64), obs)
    policy = Pairs(obs.copy(), np.ones(512, dtype=np.int64), obs)
    ranks = {}
    for weight in (0.0, 1.0):
        torch.manual_seed(0)
        critic = WassersteinCritic(36, 6, True, DiscriminatorConfig(hidden=16, epochs=10,
                                                                    warmup_iterations=0),
                                   torch.Generator().manual_seed(0), obs_categories=9,
                                   grid=(6, 6), action_head=True, action_negatives=weight)
        x = critic._inputs(expert)
        term = critic.expert_extra_loss(x)
        if weight == 0.0:
            assert term is None
        else:  # w * mean(mean_a d(s, a) - d(s, a_E)) at the initial weights
            with torch.no_grad():
                scores = critic.net.scores(x)
                want = float((scores.mean(1) - scores[:, 1]).mean())
            assert float(term.detach()) == pytest.approx(want, rel=1e-5, abs=1e-7)
        critic.update(policy, expert, iteration=0)
        with torch.no_grad():
            scores = critic.net.scores(x)
        ranks[weight] = float((scores.argmax(1) == 1).float().mean())
    assert ranks[1.0] > 0.95 and ranks[1.0] > ranks[0.0]
    with pytest.raises(ValueError, match="needs action_head"):
        WassersteinCritic(36, 6, True, DiscriminatorConfig(), torch.Generator(),
                          obs_categories=9, grid=(6, 6), action_negatives=1.0)
    with pytest.raises(UserError, match="critic_action_negatives needs"):
        TrainConfig.for_env("KeyDoor-8x8-v0", critic="wasserstein", disc_action_input="concat",
                            critic_action_negatives=1.0).validate()
    with pytest.raises(UserError, match="critic_action_negatives needs"):
        TrainConfig.for_env("KeyDoor-8x8-v0", critic_action_negatives=1.0).validate()  # logd
    with pytest.raises(UserError, match="critic-action-negatives must be a non-negative"):
        TrainConfig.for_env("KeyDoor-8x8-v0", critic="wasserstein",
                            critic_action_negatives=-1.0).validate()
    TrainConfig.for_env("KeyDoor-8x8-v0", critic="wasserstein",
                        critic_action_negatives=0.5).validate()


def test_critic_centre_expert_centres_the_reward_on_the_experts_mean() -> None:
    rewards = {}
    for centre in ("midpoint", "expert"):
        torch.manual_seed(0)
        critic = WassersteinCritic(36, 6, True, DiscriminatorConfig(hidden=16, epochs=5,
                                                                    warmup_iterations=0),
                                   torch.Generator().manual_seed(0), coef=0.5,
                                   obs_categories=9, grid=(6, 6), centre=centre)
        expert, policy = grid_pairs(256, 0, 1), grid_pairs(256, 1, 4)
        metrics = critic.update(policy, expert, iteration=0)
        want = metrics["critic_expert"] if centre == "expert" else 0.5 * (
            metrics["critic_expert"] + metrics["critic_policy"])
        assert critic._centre == pytest.approx(want)
        rewards[centre] = critic.reward(policy, np.zeros(256))
        # The expert's own pairs earn 0 on average under the expert centre.
        if centre == "expert":
            assert float(critic.reward(expert, np.zeros(256)).mean()) == pytest.approx(
                0.0, abs=1e-5)
    # Same net (same seeds): the two differ by the constant coef * (gap / 2).
    shift = rewards["midpoint"] - rewards["expert"]
    np.testing.assert_allclose(shift, shift[0], atol=1e-5)
    assert shift[0] > 0
    with pytest.raises(ValueError, match="unknown centre"):
        WassersteinCritic(36, 6, True, DiscriminatorConfig(), torch.Generator(),
                          obs_categories=9, centre="policy")
    with pytest.raises(UserError, match="critic-centre must be one of midpoint, expert"):
        TrainConfig.for_env("KeyDoor-8x8-v0", critic_centre="policy").validate()
    assert TrainConfig().critic_centre == "midpoint"


def test_disc_reward_timing_before_scores_with_the_critic_before_its_update() -> None:
    from bcgail.learners.loop import LoopSettings, OnPolicyLoop

    class Recorder:
        """A reward model that says in which order it was asked."""

        def __init__(self) -> None:
            self.calls: list[str] = []

        def update(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
            self.calls.append("update")
            return {}

        def reward(self, policy, env_rewards):  # type: ignore[no-untyped-def]
            self.calls.append("reward")
            return np.zeros(len(policy), np.float32)

    order = {}
    for before in (False, True):
        envs = KeyDoorVectorEnv(2, 6)
        agent = conv_agent(6)
        learner = make_policy_gradient("reinforce", agent.policy, LearnerConfig(
            epochs=1, minibatches=1), torch.Generator().manual_seed(0))
        model = Recorder()
        settings = LoopSettings(iterations=1, n_steps=4, gamma=0.99, gae_lambda=1.0,
                                normalize_reward=False, freeze_obs_norm_at=None,
                                reward_before_update=before)
        OnPolicyLoop(envs, agent, learner, model, None, None, settings,
                     np.random.default_rng(0), torch.Generator().manual_seed(0)).step()
        order[before] = model.calls
    assert order == {False: ["update", "reward"], True: ["reward", "update"]}
    config = TrainConfig.for_env("KeyDoor-8x8-v0", disc_reward_timing="before")
    config.validate()
    assert TrainConfig().disc_reward_timing == "after"
    with pytest.raises(UserError, match="disc-reward-timing must be one of after, before"):
        TrainConfig.for_env("KeyDoor-8x8-v0", disc_reward_timing="during").validate()


def test_disc_replay_trains_on_the_latest_rollouts_and_reports_the_current_one() -> None:
    torch.manual_seed(0)
    critic = WassersteinCritic(36, 6, True, DiscriminatorConfig(hidden=16, batch_size=64,
                                                                warmup_iterations=0,
                                                                epochs=1, replay=2),
                               torch.Generator().manual_seed(0), obs_categories=9)
    expert = grid_pairs(1024, 0, 1)
    seen = []
    original = critic.net.forward

    def recording(x):  # type: ignore[no-untyped-def]
        seen.append(x.detach().clone())
        return original(x)

    critic.net.forward = recording  # type: ignore[method-assign]
    rollouts = [grid_pairs(128, 10 + k, 4) for k in range(3)]
    for k, rollout in enumerate(rollouts):
        seen.clear()
        metrics = critic.update(rollout, expert, iteration=k)
        # The last two rollouts (one at first): their rows in the replay buffer ...
        kept = rollouts[max(0, k - 1):k + 1]
        assert len(critic._replay) == len(kept)
        for stored, pairs in zip(critic._replay, kept):
            torch.testing.assert_close(stored, critic._inputs(pairs))
        # ... and every policy minibatch drawn from them: 64-row batches, 2 per rollout.
        # (expert, policy, penalty mix) per minibatch, then the summary's two passes
        trained_rows = sum(len(x) for x in seen[:-2][1::3])
        assert trained_rows == 64 * min(len(kept) * 2, 1024 // 64)
        # The summary (and the critic's values for the reward) cover the current rollout.
        assert critic._last_policy is not None and critic._last_policy[0] is rollout
        assert len(critic._last_policy[1]) == 128 and np.isfinite(metrics["critic_gap"])
    with pytest.raises(UserError, match="disc-replay must be positive"):
        TrainConfig.for_env("KeyDoor-8x8-v0", disc_replay=0).validate()
    assert TrainConfig().disc_replay == 1
