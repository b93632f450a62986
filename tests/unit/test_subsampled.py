"""disc_demo_subsample: the reward model learns from every k-th expert pair."""

import numpy as np
import pytest

from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.rewards.base import Pairs
from bcgail.rewards.subsampled import SubsampledExpert, subsample_rows


class Recorder:
    def __init__(self) -> None:
        self.seen: list = []

    def update(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
        self.seen += [policy, expert]
        return {}

    def reward(self, policy, env_rewards):  # type: ignore[no-untyped-def]
        return env_rewards


def test_rows_are_every_kth_of_each_episode_from_its_own_offset() -> None:
    lengths = np.array([1000, 1000, 1000, 1000])
    rows = subsample_rows(lengths, 20, np.random.default_rng(0))
    assert len(rows) == 200  # the authors' 4 x 1000 / 20: one minibatch of 128 an epoch
    starts = np.array([0, 1000, 2000, 3000])
    for start in starts:
        mine = rows[(rows >= start) & (rows < start + 1000)] - start
        assert len(mine) == 50 and mine[0] < 20 and set(np.diff(mine)) == {20}
    offsets = [rows[(rows >= s) & (rows < s + 1000)][0] - s for s in starts]
    assert len(set(offsets)) > 1  # drawn per episode
    # the same generator state, the same rows (a resumed run keeps its pairs)
    assert (subsample_rows(lengths, 20, np.random.default_rng(0)) == rows).all()
    # a short episode keeps what lies past its offset
    short = subsample_rows(np.array([3, 10]), 5, np.random.default_rng(1))
    assert all(r < 3 or 3 <= r < 13 for r in short)


def test_the_model_sees_the_subset_and_the_same_object_while_the_expert_is() -> None:
    obs = np.arange(20, dtype=np.float32).reshape(10, 2)
    expert = Pairs(obs, obs[:, :1] * 10, raw_obs=obs + 100)
    policy = Pairs(obs[:3], obs[:3, :1])
    inner = Recorder()
    model = SubsampledExpert(inner, np.array([1, 4, 7]))
    model.update(policy, expert, 0)
    got = inner.seen[1]
    assert got.obs.tolist() == [[2, 3], [8, 9], [14, 15]]
    assert got.actions[:, 0].tolist() == [20, 80, 140]
    assert got.raw_obs[0].tolist() == [102, 103] and got.next_obs is None
    assert inner.seen[0] is policy  # the policy's pairs pass untouched
    model.update(policy, expert, 1)
    assert inner.seen[3] is got
    model.update(policy, Pairs(obs + 1, obs[:, :1]), 2)
    assert inner.seen[5] is not got and inner.seen[5].obs[0].tolist() == [3, 4]


def test_zero_is_refused() -> None:
    with pytest.raises(UserError, match="disc_demo_subsample"):
        TrainConfig(disc_demo_subsample=0).validate()
