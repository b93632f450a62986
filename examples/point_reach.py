"""A tiny continuous-control task of your own, registered as ``PointReach-v0`` on import.

A point in the plane moves by its action (clipped to [-1, 1] per axis, scaled by 0.1) and
is rewarded by minus its distance to the origin; an episode lasts 50 steps.
``bcgail train --env point_reach:PointReach-v0`` imports this module, as ``gym.make`` does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class PointReach(gym.Env):
    """Reach the origin from a random start in [-1, 1]^2."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, speed: float = 0.1, render_mode: str | None = None) -> None:
        self.speed, self.render_mode = speed, render_mode
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.pos = np.zeros(2, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return self.pos.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.pos = (self.pos + self.speed * np.clip(action, -1, 1)).astype(np.float32)
        return self.pos.copy(), -float(np.linalg.norm(self.pos)), False, False, {}

    def render(self) -> np.ndarray:
        frame = np.full((64, 64, 3), 255, np.uint8)
        x, y = (np.clip(self.pos, -1, 1) * 28 + 32).astype(int)
        frame[y - 2:y + 3, x - 2:x + 3] = (200, 30, 30)
        frame[31:34, 31:34] = (0, 0, 0)
        return frame


def expert_action(obs: np.ndarray) -> np.ndarray:
    """The scripted expert: head straight for the origin at full speed."""
    return np.clip(-obs / 0.1, -1, 1).astype(np.float32)


gym.register("PointReach-v0", entry_point=PointReach, max_episode_steps=50)
