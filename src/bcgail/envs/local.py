"""Vectorised envs stepped in this process, by id: what each block of
:class:`bcgail.envs.parallel.ParallelVectorEnv` and an unsplit run step."""

from __future__ import annotations

import gymnasium as gym
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

from bcgail.envs.carracing.registry import is_carracing_fast
from bcgail.envs.keydoor.env import KeyDoorVectorEnv, keydoor_kwargs


def local_vec_env(env_id: str, n: int, lean: bool = True) -> VectorEnv:
    """``n`` copies stepped in this process: the lean locomotion env where it exists
    (same results, about twice the speed), else gymnasium's ``SyncVectorEnv``."""
    # Imported here: it loads MuJoCo, which grid-world and classic-control runs never need.
    from bcgail.envs.locomotion import TASKS, LocomotionVectorEnv

    keydoor = keydoor_kwargs(env_id)
    if keydoor is not None:
        # Batched NumPy grids, no per-env objects; the id's task options carry over.
        return KeyDoorVectorEnv(n, **keydoor)
    if is_carracing_fast(env_id):
        from bcgail.envs.carracing.env import CarRacingVectorEnv  # loads Box2D

        return CarRacingVectorEnv(n)  # all frames drawn in one NumPy pass
    if lean and env_id in TASKS:
        return LocomotionVectorEnv(env_id, n)
    return SyncVectorEnv([lambda: gym.make(env_id) for _ in range(n)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
