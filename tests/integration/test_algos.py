"""Every algorithm for a few thousand steps on small environments, in-process."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from bcgail.pipeline import training
from bcgail.config import TrainConfig
from bcgail.envs import make_vec_env
from bcgail.learners.rollout import RolloutCollector
from bcgail.metrics import BC_COLUMNS, COLUMNS, read_metrics
from bcgail.nets.agent import Agent

SMALL = dict(n_envs=2, n_steps=512, minibatches=4, epochs=2, disc_warmup_iterations=1,
             disc_warmup_epochs=3, disc_epochs=1, bc_epochs=20, eval_episodes=2)


def run(tmp_path: Path, **kwargs) -> tuple[dict, Path]:
    config = TrainConfig(**{**SMALL, **kwargs})
    out = tmp_path / f"{config.algo}-{config.env}"
    final = training.run(training.prepare(config, out), tensorboard=False)
    return final, out


@pytest.mark.parametrize("algo", ["ppo", "bc", "gail", "bc-gail", "bc-pretrain-gail", "red",
                                  "sail"])
def test_each_algo_runs_on_pendulum(algo: str, tmp_path: Path, pendulum_demos_file: Path
                                    ) -> None:
    final, out = run(tmp_path, algo=algo, env="Pendulum-v1", demos=str(pendulum_demos_file),
                     n_demos=2, steps=3000)
    assert {p.name for p in out.iterdir()} >= {"config.json", "metrics.csv", "policy.pt",
                                                "final.json"}
    saved = json.loads((out / "final.json").read_text())
    assert saved["episodes"] == 2 and math.isfinite(saved["return_mean"])
    assert len(saved["returns"]) == 2
    rows = read_metrics(out / "metrics.csv")
    # Supervised BC logs epochs, with only the columns that apply to it.
    assert list(rows[0]) == (BC_COLUMNS if algo == "bc" else COLUMNS)
    if algo == "bc":
        assert final["env_steps"] == 0
        assert all(r["env_steps"] == "0" for r in rows)
    else:
        # 3000 steps at 1024 per iteration: 3 iterations, the curve counts every step.
        assert [int(r["env_steps"]) for r in rows] == [1024, 2048, 3072]
        assert final["env_steps"] == 3072
    if algo != "ppo":
        assert "normalized_score" in saved
    if algo == "bc-gail":
        alphas = [float(r["alpha"]) for r in rows]
        assert alphas == pytest.approx([1.0, 0.5 ** 0.1, 0.5 ** 0.2])
        # The BC term lowers the BC loss: measured 1.124 -> 1.075 -> 1.088.
        bc = [float(r["bc_loss"]) for r in rows]
        assert min(bc[1:]) < bc[0] - 0.02, bc
    if algo in ("gail", "bc-gail"):
        # The discriminator learns: its loss falls after the first iteration (measured
        # 4.26 -> 2.44 -> 3.03, both methods). Its accuracy on separable pairs is checked
        # in tests/unit/test_rewards.py; three tiny epochs here are too few for that.
        disc = [float(r["disc_loss"]) for r in rows]
        assert max(disc[1:]) < disc[0] - 0.5, disc
    Agent.load(out / "policy.pt")  # weights only, loads back


@pytest.mark.parametrize("learner", ["ppo", "a2c", "reinforce"])
@pytest.mark.parametrize("algo", ["ppo", "gail", "bc-gail", "bc-pretrain-gail", "red", "sail"])
def test_every_algo_with_every_learner(algo: str, learner: str, tmp_path: Path,
                                       pendulum_demos_file: Path) -> None:
    final, out = run(tmp_path, algo=algo, learner=learner, env="Pendulum-v1",
                     demos=str(pendulum_demos_file), n_demos=2, steps=2048)
    rows = read_metrics(out / "metrics.csv")
    assert [int(r["env_steps"]) for r in rows] == [1024, 2048]
    # The learner reported its losses every iteration (check_finite vets their values).
    assert all(r["policy_loss"] and r["value_loss"] and r["entropy"] for r in rows)
    config = json.loads((out / "config.json").read_text())
    assert config["learner"] == learner
    if learner != "ppo":
        assert config["epochs"] == 1 and rows[0]["approx_kl"] == ""
    assert config["gae_lambda"] == (1.0 if learner == "reinforce" else 0.95)
    if algo == "bc-gail":
        # The BC term lowers the BC loss with each learner (measured: ppo 1.124 -> 1.075,
        # a2c and reinforce 1.167 -> 1.112).
        assert float(rows[1]["bc_loss"]) < float(rows[0]["bc_loss"]) - 0.02
        assert float(rows[0]["alpha"]) == 1.0
    assert math.isfinite(final["return_mean"])


def test_bc_pretrain_gail_starts_from_bc_weights_and_keeps_the_filter(
        tmp_path: Path, pendulum_demos_file: Path) -> None:
    _, out = run(tmp_path, algo="bc-pretrain-gail", env="Pendulum-v1",
                 demos=str(pendulum_demos_file), n_demos=3, steps=2048)
    assert (out / "bc_history.csv").exists()
    saved = torch.load(out / "policy.pt", weights_only=True)["obs_norm"]
    # The filter holds the expert training states' statistics, never the agent's.
    from bcgail.algos.bc import split_train_val
    from bcgail.data.demonstrations import load_demos
    demos = load_demos(pendulum_demos_file).first(3)
    train_rows, _ = split_train_val(3, demos.episode_lengths, 0.3)
    expected = demos.observations[train_rows].astype(np.float64).mean(0)
    np.testing.assert_allclose(saved["mean"].numpy(), expected, rtol=1e-4, atol=1e-6)
    assert saved["frozen"]


@pytest.mark.parametrize("algo", ["bc", "bc-pretrain-gail"])
def test_cloned_discrete_policy_beats_a_random_one_on_cartpole(
        algo: str, tmp_path: Path, cartpole_demos_file: Path) -> None:
    # A random policy averages 25 (100 episodes); these measured 157 to 304 over seeds
    # 0 and 1 (the demonstrator balances for 500).
    final, _ = run(tmp_path, algo=algo, env="CartPole-v1", demos=str(cartpole_demos_file),
                   n_demos=3, steps=2048)
    assert final["return_mean"] >= 100, final["returns"]


@pytest.mark.parametrize("algo", ["gail", "bc-gail", "red", "sail"])
def test_discrete_actions_on_cartpole(algo: str, tmp_path: Path, cartpole_demos_file: Path
                                      ) -> None:
    # 2048 steps are too few for these to leave the near-uniform initial policy (measured:
    # the random policy's 17.5 on the two evaluation seeds): this checks that they train
    # on discrete actions, not that they learn.
    final, out = run(tmp_path, algo=algo, env="CartPole-v1", demos=str(cartpole_demos_file),
                     n_demos=3, steps=2048)
    rows = read_metrics(out / "metrics.csv")
    assert final["env_steps"] == 2048 and len(final["returns"]) == 2
    assert all(r["policy_loss"] and r["reward_mean"] for r in rows)


def test_same_seed_same_curve_and_weights(tmp_path: Path, pendulum_demos_file: Path) -> None:
    kwargs = dict(algo="bc-gail", env="Pendulum-v1", demos=str(pendulum_demos_file), steps=2048)
    final_a, a = run(tmp_path / "a", **kwargs)
    final_b, b = run(tmp_path / "b", **kwargs)
    _, c = run(tmp_path / "c", **{**kwargs, "seed": 1})
    drop = {"steps_per_s", "time_collect", "time_reward", "time_update", "wall_time"}

    def curve(run_dir: Path) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k not in drop}
                for r in read_metrics(run_dir / "metrics.csv")]

    assert curve(a) == curve(b)
    assert curve(a) != curve(c)  # the seed matters
    assert final_a["returns"] == final_b["returns"]
    wa = torch.load(a / "policy.pt", weights_only=True)["policy"]
    wb = torch.load(b / "policy.pt", weights_only=True)["policy"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_truncation_bootstraps_from_the_final_observation() -> None:
    envs = make_vec_env("Pendulum-v1", 2, seed=0)  # time limit 200, never terminates
    agent = Agent.for_spaces(envs.single_observation_space, envs.single_action_space)
    collector = RolloutCollector(envs, agent.normalizer, 200, np.random.default_rng(0), seed=0)
    policy = agent.policy.snapshot()
    rollout = collector.collect(policy)
    assert rollout.truncated[199].all() and not rollout.truncated[:199].any()
    # Within an episode next_values is the next row's value ...
    np.testing.assert_allclose(rollout.next_values[:199], rollout.values[1:], rtol=1e-6)
    # ... and at the time limit it is V(last state), not V(the reset state that follows).
    # Replay each env from its seed with the same actions to get its last state.
    final_obs = []
    for i in range(2):
        env = gym.make("Pendulum-v1")
        obs, _ = env.reset(seed=i)
        for t in range(200):
            obs, *_ = env.step(rollout.env_actions[t, i])
        final_obs.append(obs)
    final_obs = np.stack(final_obs)
    np.testing.assert_allclose(rollout.next_values[199],
                               policy.value(agent.normalize_flat(final_obs)), rtol=1e-5)
    assert not np.allclose(final_obs, collector.obs)
    assert rollout.episode_lengths == [200, 200]


def test_env_workers_give_identical_runs(tmp_path: Path, pendulum_demos_file: Path) -> None:
    kwargs = dict(algo="bc-gail", env="Pendulum-v1", demos=str(pendulum_demos_file), steps=2048)
    final_a, a = run(tmp_path / "a", **kwargs)
    final_b, b = run(tmp_path / "b", **kwargs, env_workers=1)
    keep = ("episode_return", "policy_loss", "bc_loss", "disc_loss", "value_loss")
    rows_a, rows_b = read_metrics(a / "metrics.csv"), read_metrics(b / "metrics.csv")
    assert [[r[k] for k in keep] for r in rows_a] == [[r[k] for k in keep] for r in rows_b]
    assert final_a["returns"] == final_b["returns"]
