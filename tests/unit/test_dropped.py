"""disc_obs_drop: the reward model sees the chosen observation columns as zeros."""

import numpy as np
import pytest

from bcgail.config import parse_columns
from bcgail.errors import UserError
from bcgail.rewards.base import Pairs
from bcgail.rewards.dropped import DroppedObservations


class Recorder:
    def __init__(self) -> None:
        self.seen: list[Pairs] = []

    def update(self, policy, expert, iteration):  # type: ignore[no-untyped-def]
        self.seen += [policy, expert]
        return {}

    def reward(self, policy, env_rewards):  # type: ignore[no-untyped-def]
        return policy.obs.sum(1).astype(np.float32)

    def state_dict(self) -> dict:
        return {"k": 1}

    def load_state_dict(self, state: dict) -> None:
        pass


def test_columns_read_zero_and_the_caller_keeps_its_arrays() -> None:
    obs = np.arange(12, dtype=np.float32).reshape(2, 6)
    policy = Pairs(obs, np.zeros((2, 1), np.float32), raw_obs=obs + 100)
    expert = Pairs(obs.copy(), np.zeros((2, 1), np.float32))
    inner = Recorder()
    model = DroppedObservations(inner, parse_columns("1:3,5"))
    model.update(policy, expert, 0)
    got = inner.seen[0]
    assert got.obs.tolist() == [[0, 0, 0, 3, 4, 0], [6, 0, 0, 9, 10, 0]]
    assert got.raw_obs[:, 1:3].sum() == 0 and got.raw_obs[0, 0] == 100
    assert obs[0, 1] == 1  # not changed in place
    # the same expert object in, the same masked object out (the model's cache holds)
    model.update(policy, expert, 1)
    assert inner.seen[3] is inner.seen[1]
    assert model.reward(policy, np.zeros(2)).tolist() == [7.0, 25.0]
    assert model.state_dict() == {"k": 1}


def test_bad_column_specs_are_refused() -> None:
    assert parse_columns("27:") == [slice(27, None)]
    for spec in ("a:b", "5:3", "-1:"):
        with pytest.raises(UserError):
            parse_columns(spec)
    with pytest.raises(UserError, match="outside"):
        parse_columns("100:120", width=105)
