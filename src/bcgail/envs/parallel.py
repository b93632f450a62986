"""Envs split into blocks: one stepped by this process, the others by worker processes.

gymnasium's ``AsyncVectorEnv`` gives every env its own process, and its main process
waits while they step. Here the ``n`` envs are split into ``workers + 1`` contiguous
blocks; each step sends the workers their actions, steps the first block in this process
meanwhile, then collects the workers' results. On a machine with two cores,
``workers = 1`` keeps both cores stepping physics for one pipe round trip per step.
Same-step auto-reset, like :func:`bcgail.envs.make_vec_env`; env ``i`` is seeded
``seed + i`` whichever block holds it, so results equal in-process stepping exactly.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from bcgail.envs.autoreset import ended_obs, final_obs_info
from bcgail.envs.local import local_vec_env
from bcgail.errors import UserError


def check_env_workers(workers: int, n_envs: int) -> None:
    """Raise :class:`UserError` unless ``0 <= workers < n_envs``: this process steps a
    block of envs too, so ``n_envs`` envs fill at most ``n_envs - 1`` workers."""
    if workers < 0:
        raise UserError(f"--env-workers must be 0 or more, got {workers}")
    if workers >= n_envs:
        raise UserError(f"--env-workers must be less than --n-envs ({n_envs}): this process "
                        f"steps a block of envs too; got {workers}")


def _worker(conn: Connection, env_id: str, n: int, lean: bool) -> None:
    envs = local_vec_env(env_id, n, lean)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":
                obs, rew, term, trunc, info = envs.step(arg)
                conn.send((obs, rew, term, trunc, ended_obs(info)))
            elif cmd == "reset":
                conn.send(envs.reset(seed=arg)[0])
            elif cmd == "close":
                break
    finally:
        envs.close()
        conn.close()


class ParallelVectorEnv(VectorEnv):
    """``n`` envs in ``workers + 1`` blocks (sizes differ by at most one)."""

    def __init__(self, env_id: str, n: int, workers: int, lean: bool = True) -> None:
        check_env_workers(workers, n)
        if workers == 0:
            raise ValueError("a ParallelVectorEnv needs a worker; use local_vec_env for none")
        sizes = [len(b) for b in np.array_split(np.arange(n), workers + 1)]
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int).tolist()
        self.sizes = sizes
        self.local = local_vec_env(env_id, sizes[0], lean)
        self.single_observation_space = self.local.single_observation_space
        self.single_action_space = self.local.single_action_space
        self.num_envs = n
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        ctx = mp.get_context("fork")
        self._conns: list[Connection] = []
        self._procs = []
        for size in sizes[1:]:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, env_id, size, lean), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Reset every env; env ``i`` gets ``seed + i`` as in ``SyncVectorEnv``."""
        for start, conn in zip(self.starts[1:], self._conns):
            conn.send(("reset", None if seed is None else seed + start))
        first = self.local.reset(seed=seed)[0]
        return np.concatenate([first, *(conn.recv() for conn in self._conns)]), {}

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        """Step every env; ``info["final_obs"]`` holds the last observation of ended ones."""
        for start, size, conn in zip(self.starts[1:], self.sizes[1:], self._conns):
            conn.send(("step", actions[start:start + size]))
        obs, rew, term, trunc, info = self.local.step(actions[:self.sizes[0]])
        parts = [(obs, rew, term, trunc, ended_obs(info))]
        parts += [conn.recv() for conn in self._conns]
        last = {start + i: o for start, p in zip(self.starts, parts) for i, o in p[4].items()}
        out_info = final_obs_info(last, self.num_envs)
        return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
                np.concatenate([p[2] for p in parts]), np.concatenate([p[3] for p in parts]),
                out_info)

    def close(self, **kwargs: Any) -> None:
        """Stop the workers and close the local block."""
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
        self.local.close()
