"""A lean vector env for gymnasium's planar MuJoCo locomotion tasks.

gymnasium's Hopper-v5 step costs about 250 us on this project's reference machine, of
which the physics (``mj_step``) is about 130 us; the rest is Python: wrappers, the
vector env's per-env bookkeeping and per-step health checks written for one env. This
class keeps gymnasium's own env objects (so models, resets and their seeding are
gymnasium's), steps the physics of each one directly, and computes observations,
rewards and terminations for all envs at once in NumPy.

It reproduces gymnasium's ``SyncVectorEnv`` with same-step auto-reset bit for bit for
the default settings of the tasks in :data:`TASKS` (tested in
``tests/unit/test_locomotion.py``); any other id goes through ``SyncVectorEnv``.
The per-step ``info`` holds only ``final_obs`` / ``_final_obs`` (the last observation of
episodes that ended), not the reward components gymnasium adds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from bcgail.envs.autoreset import final_obs_info


@dataclass(frozen=True)
class LocomotionTask:
    """The default reward and termination settings of one gymnasium v5 task."""

    ctrl_cost_weight: float
    clip_velocity: bool  # observation velocities clipped to [-10, 10]
    healthy_z: tuple[float, float] | None  # None: the task never terminates
    healthy_angle: tuple[float, float] | None
    healthy_state: tuple[float, float] | None  # bounds on state_vector()[2:] (Hopper)
    forward_reward_weight: float = 1.0
    healthy_reward: float = 1.0


TASKS: dict[str, LocomotionTask] = {
    "Hopper-v5": LocomotionTask(1e-3, True, (0.7, float("inf")), (-0.2, 0.2), (-100.0, 100.0)),
    "Walker2d-v5": LocomotionTask(1e-3, True, (0.8, 2.0), (-1.0, 1.0), None),
    "HalfCheetah-v5": LocomotionTask(0.1, False, None, None, None),
}


class LocomotionVectorEnv(VectorEnv):
    """``n`` copies of a task in :data:`TASKS`, auto-reset in the step that ends an episode.

    ``reset(seed=s)`` resets env ``i`` with seed ``s + i``, as ``SyncVectorEnv`` does.
    """

    def __init__(self, env_id: str, n: int) -> None:
        if env_id not in TASKS:
            raise ValueError(f"{env_id} has no lean vector env; use SyncVectorEnv")
        self.task = TASKS[env_id]
        spec = gym.spec(env_id)
        self.max_steps = spec.max_episode_steps
        # The unwrapped envs: their reset() and np_random are gymnasium's own.
        self.envs = [gym.make(env_id).unwrapped for _ in range(n)]
        first = self.envs[0]
        self.frame_skip, self.dt = first.frame_skip, first.dt
        self.num_envs = n
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        self.spec = spec
        self.render_mode = None
        self.closed = False
        self._nq, self._nv = first.model.nq, first.model.nv
        self._qpos = np.zeros((n, self._nq))
        self._qvel = np.zeros((n, self._nv))
        self._elapsed = np.zeros(n, dtype=np.int64)

    def _observe(self) -> np.ndarray:
        vel = np.clip(self._qvel, -10, 10) if self.task.clip_velocity else self._qvel
        return np.concatenate([self._qpos[:, 1:], vel], axis=1)

    def _healthy(self) -> np.ndarray:
        t, q = self.task, self._qpos
        ok = np.ones(self.num_envs, dtype=bool)
        if t.healthy_state is not None:
            state = np.concatenate([q, self._qvel], axis=1)[:, 2:]
            lo, hi = t.healthy_state
            ok &= np.all((lo < state) & (state < hi), axis=1)
        if t.healthy_z is not None:
            ok &= (t.healthy_z[0] < q[:, 1]) & (q[:, 1] < t.healthy_z[1])
        if t.healthy_angle is not None:
            ok &= (t.healthy_angle[0] < q[:, 2]) & (q[:, 2] < t.healthy_angle[1])
        return ok

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Reset every env; env ``i`` gets ``seed + i`` (or fresh entropy when None)."""
        obs = np.zeros((self.num_envs, *self.single_observation_space.shape))
        for i, env in enumerate(self.envs):
            obs[i], _ = env.reset(seed=None if seed is None else seed + i)
        self._elapsed[:] = 0
        return obs, {}

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        """Step every env; ended episodes restart and their last obs go in ``info``."""
        actions = np.asarray(actions)
        x_before = np.empty(self.num_envs)
        for i, env in enumerate(self.envs):
            data = env.data
            x_before[i] = data.qpos[0]
            data.ctrl[:] = actions[i]
            mujoco.mj_step(env.model, data, nstep=self.frame_skip)
            # gymnasium also calls mj_rnePostConstraint here; it only fills force
            # outputs (cfrc_ext, ...) that these tasks' observations never read.
            self._qpos[i] = data.qpos
            self._qvel[i] = data.qvel
        t = self.task
        x_velocity = (self._qpos[:, 0] - x_before) / self.dt
        ctrl_cost = t.ctrl_cost_weight * np.sum(np.square(actions), axis=1)
        obs = self._observe()
        if t.healthy_z is None:
            terminated = np.zeros(self.num_envs, dtype=bool)
            reward = t.forward_reward_weight * x_velocity - ctrl_cost
        else:
            healthy = self._healthy()
            terminated = ~healthy
            reward = (t.forward_reward_weight * x_velocity + healthy * t.healthy_reward
                      - ctrl_cost)
        self._elapsed += 1
        truncated = self._elapsed >= self.max_steps
        ended = np.flatnonzero(terminated | truncated)
        info = final_obs_info({int(i): obs[i].copy() for i in ended}, self.num_envs)
        for i in ended:
            obs[i], _ = self.envs[i].reset()
            self._elapsed[i] = 0
        return obs, reward, terminated, truncated, info

    def close(self, **kwargs: Any) -> None:
        """Close the underlying envs."""
        if not self.closed:
            for env in self.envs:
                env.close()
            self.closed = True
