"""Envs split across worker processes step exactly as in this process, final observations
included; the workers-divide-envs rule is checked in one place."""

from __future__ import annotations

import re

import numpy as np
import pytest

from bcgail.envs.autoreset import ended_obs, final_obs_info
from bcgail.envs.local import local_vec_env
from bcgail.envs.parallel import ParallelVectorEnv, check_env_workers
from bcgail.errors import UserError


def test_blocks_in_workers_step_like_one_local_env() -> None:
    local, split = local_vec_env("Pendulum-v1", 3), ParallelVectorEnv("Pendulum-v1", 3, 1)
    try:
        np.testing.assert_array_equal(local.reset(seed=4)[0], split.reset(seed=4)[0])
        rng = np.random.default_rng(0)
        ends = 0
        for _ in range(201):  # Pendulum's time limit is 200: every env ends once
            actions = rng.uniform(-2, 2, size=(3, 1)).astype(np.float32)
            a, b = local.step(actions), split.step(actions)
            for x, y in zip(a[:4], b[:4]):
                np.testing.assert_array_equal(x, y)
            last_a, last_b = ended_obs(a[4]), ended_obs(b[4])
            assert last_a.keys() == last_b.keys()
            for i in last_a:
                np.testing.assert_array_equal(last_a[i], last_b[i])
            ends += len(last_b)
        assert ends == 3
    finally:
        local.close()
        split.close()


def test_final_obs_info_round_trips() -> None:
    assert final_obs_info({}, 4) == {} and ended_obs({}) == {}
    info = final_obs_info({2: np.ones(3)}, 4)
    assert info["_final_obs"].tolist() == [False, False, True, False]
    assert list(ended_obs(info)) == [2] and info["final_obs"][0] is None


@pytest.mark.parametrize("workers, fragment", [(-1, "0 or more"), (4, "less than --n-envs (4)")])
def test_workers_must_leave_this_process_a_block(workers: int, fragment: str) -> None:
    check_env_workers(3, 4)  # the most a 4-env run can use
    with pytest.raises(UserError, match=re.escape(fragment)):
        check_env_workers(workers, 4)
