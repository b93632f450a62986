"""Envs stepped in a few worker processes, each owning a block of them.

gymnasium's ``AsyncVectorEnv`` gives every env its own process; on a machine with two
cores eight MuJoCo envs are better served by two workers of four, so that each pipe
round trip carries a block of steps. Same-step auto-reset, like :func:`make_vec_env`.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv


def _worker(conn: Connection, env_id: str, n: int, lean: bool) -> None:
    from bcgail.envs.factory import local_vec_env

    envs = local_vec_env(env_id, n, lean)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":
                obs, rew, term, trunc, info = envs.step(arg)
                final = None
                if "_final_obs" in info:
                    final = {int(i): info["final_obs"][i]
                             for i in np.flatnonzero(info["_final_obs"])}
                conn.send((obs, rew, term, trunc, final))
            elif cmd == "reset":
                conn.send(envs.reset(seed=arg)[0])
            elif cmd == "close":
                break
    finally:
        envs.close()
        conn.close()


class ParallelVectorEnv(VectorEnv):
    """``n`` envs split over ``workers`` processes (``n`` a multiple of ``workers``)."""

    def __init__(self, env_id: str, n: int, workers: int, lean: bool = True) -> None:
        probe = gym.make(env_id)
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        probe.close()
        self.num_envs, self.per = n, n // workers
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        ctx = mp.get_context("fork")
        self._conns: list[Connection] = []
        self._procs = []
        for _ in range(workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, env_id, self.per, lean), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Reset every env; env ``i`` gets ``seed + i`` as in ``SyncVectorEnv``."""
        for k, conn in enumerate(self._conns):
            conn.send(("reset", None if seed is None else seed + k * self.per))
        return np.concatenate([conn.recv() for conn in self._conns]), {}

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        """Step every env; ``info["final_obs"]`` holds the last observation of ended ones."""
        for k, conn in enumerate(self._conns):
            conn.send(("step", actions[k * self.per:(k + 1) * self.per]))
        parts = [conn.recv() for conn in self._conns]
        obs = np.concatenate([p[0] for p in parts])
        rew = np.concatenate([p[1] for p in parts])
        term = np.concatenate([p[2] for p in parts])
        trunc = np.concatenate([p[3] for p in parts])
        info: dict[str, Any] = {}
        if any(p[4] for p in parts):
            final = np.empty(self.num_envs, dtype=object)
            mask = np.zeros(self.num_envs, bool)
            for k, p in enumerate(parts):
                for i, o in (p[4] or {}).items():
                    final[k * self.per + i], mask[k * self.per + i] = o, True
            info = {"final_obs": final, "_final_obs": mask}
        return obs, rew, term, trunc, info

    def close(self, **kwargs: Any) -> None:
        """Stop the workers."""
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
