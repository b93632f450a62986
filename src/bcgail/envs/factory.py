"""Making single and vectorised gymnasium environments by id."""

from __future__ import annotations

import gymnasium as gym
from gymnasium.vector import VectorEnv

from bcgail.envs.local import local_vec_env
from bcgail.envs.parallel import ParallelVectorEnv, check_env_workers
from bcgail.errors import UserError


def check_env_id(env_id: str) -> None:
    """Raise :class:`UserError` unless ``env_id`` is a registered gymnasium id."""
    try:
        gym.spec(env_id)
    except gym.error.Error as exc:
        raise UserError(
            f"unknown environment {env_id!r} ({exc}); pass a registered gymnasium id "
            "such as Hopper-v5") from None


def make_env(env_id: str, seed: int | None = None) -> gym.Env:
    """One environment; ``seed`` seeds its first reset and its action space."""
    check_env_id(env_id)
    try:
        env = gym.make(env_id)
    except (gym.error.Error, ImportError) as exc:
        raise UserError(f"cannot make environment {env_id!r}: {exc}") from None
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env


def make_vec_env(env_id: str, n: int, seed: int, workers: int = 0,
                 lean: bool = True) -> VectorEnv:
    """``n`` copies of ``env_id``, reset in the same step that ends an episode.

    ``workers = 0`` steps them in this process (:func:`bcgail.envs.local.local_vec_env`);
    ``workers = k`` with ``0 < k < n`` splits them into
    ``k + 1`` blocks, one stepped here while ``k`` subprocesses step the others
    (:class:`bcgail.envs.parallel.ParallelVectorEnv`), which pays when a step of the
    simulator costs more than the pipe round trip, as MuJoCo's does. ``lean`` picks
    :class:`bcgail.envs.locomotion.LocomotionVectorEnv` for the tasks it covers.

    Call ``reset(seed=seed)`` before stepping; env ``i`` then starts from seed ``seed + i``.

    Same-step auto-reset means a step that ends an episode returns the first observation
    of the next one and puts the last one in ``info["final_obs"]``, which the rollout needs
    to bootstrap the value at a time-limit truncation.
    """
    check_env_id(env_id)
    check_env_workers(workers, n)
    envs: VectorEnv = (local_vec_env(env_id, n, lean) if workers == 0
                       else ParallelVectorEnv(env_id, n, workers, lean))
    # Not reset here: the first reset (by the rollout collector) takes the seed.
    envs.action_space.seed(seed)
    return envs
