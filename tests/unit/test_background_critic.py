"""The critic trained in a second process (bcgail.rewards.background, parallel_critic)."""

from __future__ import annotations

import copy
import csv

import numpy as np
import pytest
import torch

from bcgail.pipeline import training
from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.rewards.background import SEED_OFFSET, BackgroundRewardModel
from bcgail.rewards.base import Pairs
from bcgail.rewards.gail import DiscriminatorConfig
from bcgail.rewards.log_d import LogDReward
from tests.unit.test_lookup_encoder import grids


@pytest.fixture(autouse=True)
def one_thread():
    # As a run sets it: a worker forked from a process with a torch thread pool can hang.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def critic() -> LogDReward:
    torch.manual_seed(0)
    return LogDReward(64, 6, True, DiscriminatorConfig(hidden=16, batch_size=64,
                                                       warmup_iterations=0, epochs=2),
                      torch.Generator().manual_seed(5), obs_categories=9, grid=(8, 8),
                      action_head=True, lookup=True)


def pairs(n: int, seed: int) -> Pairs:
    x = grids(n, 8, seed=seed).numpy()
    return Pairs(x, np.random.default_rng(seed).integers(0, 6, n), x)


def test_the_worker_scores_then_updates_as_the_model_would_in_process() -> None:
    local = critic()
    background = BackgroundRewardModel(copy.deepcopy(local), seed=3)
    try:
        local.generator.manual_seed(3 + SEED_OFFSET)  # the worker's own stream
        expert = pairs(256, 9)
        for k in range(3):
            policy, env_rewards = pairs(256, k), np.zeros(256, np.float32)
            got = background.reward_then_update(policy, env_rewards, expert, k)
            # scored by the critic as it stood before this rollout's update
            np.testing.assert_array_equal(got, local.reward(policy, env_rewards))
            assert background.finish_update() == local.update(policy, expert, k)
        state = background.state_dict()
        for key, value in local.state_dict()["net"].items():
            assert torch.equal(state["model"]["net"][key], value), key
        assert torch.equal(state["generator"], local.generator.get_state())

        # A checkpoint restored in the worker: the worker goes on from it exactly.
        other = BackgroundRewardModel(critic(), seed=11)
        try:
            other.load_state_dict(state)
            policy = pairs(256, 7)
            zeros = np.zeros(256, np.float32)
            a = background.reward_then_update(policy, zeros, expert, 3)
            b = other.reward_then_update(policy, zeros, expert, 3)
            np.testing.assert_array_equal(a, b)
            assert background.finish_update() == other.finish_update()
        finally:
            other.close()
    finally:
        background.close()
    background.close()  # idempotent


def test_the_workers_errors_reach_the_run_and_misuse_is_refused() -> None:
    torch.set_num_threads(2)
    with pytest.raises(ValueError, match="set_num_threads"):
        BackgroundRewardModel(critic(), seed=0)
    torch.set_num_threads(1)
    background = BackgroundRewardModel(critic(), seed=0)
    try:
        with pytest.raises(RuntimeError, match="through reward_then_update"):
            background.update(pairs(64, 0), pairs(64, 1), 0)
        with pytest.raises(RuntimeError, match="no update is running"):
            background.finish_update()
        # A policy batch of the wrong width fails in the worker; the run sees why.
        bad = Pairs(np.zeros((64, 5), np.float32), np.zeros(64, np.int64))
        with pytest.raises(RuntimeError, match="worker process failed"):
            background.reward_then_update(bad, np.zeros(64, np.float32), pairs(64, 1), 0)
    finally:
        background.close()


def test_parallel_critic_needs_the_before_timing_and_a_critic(tmp_path) -> None:
    with pytest.raises(UserError, match="needs --set disc_reward_timing=before"):
        TrainConfig.for_env("KeyDoor-8x8-v0", algo="gail", parallel_critic=True).validate()
    config = TrainConfig.for_env("KeyDoor-8x8-v0", algo="reinforce", parallel_critic=True,
                                 disc_reward_timing="before")
    with pytest.raises(UserError, match="has none"):
        training.prepare(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def metrics(path) -> list[dict[str, str]]:
    rows = list(csv.DictReader(open(path / "metrics.csv")))
    for row in rows:
        for key in [k for k in row if k.startswith("time_") or k in ("wall_time",
                                                                      "steps_per_s")]:
            del row[key]
    return rows


def test_a_parallel_critic_run_is_reproducible(tmp_path) -> None:
    # Strictly ordered requests: the same seed gives the same run, to the bit.
    runs = []
    for name in ("a", "b"):
        config = TrainConfig.for_env("KeyDoorRef-8x8-v0", algo="bc-gail", steps=4 * 256,
                                     n_envs=8, eval_episodes=2, disc_reward_timing="before",
                                     parallel_critic=True, n_demos=20)
        final = training.run(training.prepare(config, tmp_path / name), tensorboard=False)
        runs.append(metrics(tmp_path / name))
        assert final["env_steps"] == 1024
    assert runs[0] == runs[1] and len(runs[0]) == 4
    assert all(float(r["disc_loss"]) > 0 and r["critic_gap"] for r in runs[0])
