"""Making single and vectorised gymnasium environments by id."""

from __future__ import annotations

import gymnasium as gym
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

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


def local_vec_env(env_id: str, n: int, lean: bool = True) -> VectorEnv:
    """``n`` copies stepped in this process: the lean locomotion env where it exists
    (same results, about twice the speed), else gymnasium's ``SyncVectorEnv``."""
    from bcgail.envs.keydoor import KeyDoorVectorEnv, keydoor_size
    from bcgail.envs.locomotion import TASKS, LocomotionVectorEnv

    size = keydoor_size(env_id)
    if size is not None:
        return KeyDoorVectorEnv(n, size)  # batched NumPy grids, no per-env objects
    if lean and env_id in TASKS:
        return LocomotionVectorEnv(env_id, n)
    return SyncVectorEnv([lambda: gym.make(env_id) for _ in range(n)],
                         autoreset_mode=AutoresetMode.SAME_STEP)


def make_vec_env(env_id: str, n: int, seed: int, workers: int = 0,
                 lean: bool = True) -> VectorEnv:
    """``n`` copies of ``env_id``, reset in the same step that ends an episode.

    ``workers = 0`` steps them in this process; ``workers = k > 0`` splits them into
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
    if workers <= 0:
        envs: VectorEnv = local_vec_env(env_id, n, lean)
    else:
        if workers >= n:
            raise UserError(f"--env-workers must be less than --n-envs ({n}), got {workers}")
        from bcgail.envs.parallel import ParallelVectorEnv

        envs = ParallelVectorEnv(env_id, n, workers, lean)
    # Not reset here: the first reset (by the rollout collector) takes the seed.
    envs.action_space.seed(seed)
    return envs
