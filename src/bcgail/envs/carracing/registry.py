"""The fast CarRacing's gymnasium id, registered without loading Box2D (which only
``gym.make`` of the id, or the vector env, needs: ``pip install 'bcgail[carracing]'``)."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "CarRacingFast-v0"
MAX_STEPS = 1000
ENTRY_POINT = "bcgail.envs.carracing.env:CarRacingFastEnv"


def is_carracing_fast(env_id: str) -> bool:
    """Whether ``env_id`` is registered as the fast CarRacing env."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return False
    return spec.entry_point == ENTRY_POINT


def register() -> None:
    """Register ``CarRacingFast-v0`` with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point=ENTRY_POINT, max_episode_steps=MAX_STEPS,
                     reward_threshold=900)
