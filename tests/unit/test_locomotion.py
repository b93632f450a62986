"""The lean locomotion vector env reproduces gymnasium's SyncVectorEnv exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from bcgail.envs import make_vec_env
from bcgail.envs.locomotion import TASKS, LocomotionVectorEnv


@pytest.mark.parametrize("env_id", sorted(TASKS))
def test_matches_gymnasium_step_for_step(env_id: str) -> None:
    n, steps = 3, 1100  # past the 1000-step time limit, with terminations on the way
    ours = LocomotionVectorEnv(env_id, n)
    ref = SyncVectorEnv([lambda: gym.make(env_id) for _ in range(n)],
                        autoreset_mode=AutoresetMode.SAME_STEP)
    obs_a, _ = ours.reset(seed=5)
    obs_b, _ = ref.reset(seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(0)
    low, high = ref.single_action_space.low, ref.single_action_space.high
    ended = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        # Mostly small actions so that some episodes reach the time limit.
        scale = 1.0 if t % 200 < 20 else 0.05
        act = (scale * rng.uniform(low, high, size=(n, len(low)))).astype(np.float32)
        a, b = ours.step(act), ref.step(act)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        assert a[0].dtype == b[0].dtype and a[1].dtype == b[1].dtype
        if "_final_obs" in b[4]:
            np.testing.assert_array_equal(a[4]["_final_obs"], b[4]["_final_obs"])
            for i in np.flatnonzero(b[4]["_final_obs"]):
                np.testing.assert_array_equal(a[4]["final_obs"][i], b[4]["final_obs"][i])
        else:
            assert a[4] == {}
        ended["terminated"] += int(b[2].sum())
        ended["truncated"] += int(b[3].sum())
    if TASKS[env_id].healthy_z is not None:
        assert ended["terminated"] > 0
    else:
        assert ended["truncated"] == n
    ours.close()
    ref.close()


def test_make_vec_env_uses_it_for_supported_tasks_only() -> None:
    assert isinstance(make_vec_env("Hopper-v5", 2, seed=0), LocomotionVectorEnv)
    assert isinstance(make_vec_env("Pendulum-v1", 2, seed=0), SyncVectorEnv)
    assert isinstance(make_vec_env("Hopper-v5", 2, seed=0, lean=False), SyncVectorEnv)
