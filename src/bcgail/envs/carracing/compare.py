"""How CarRacingFast-v0's frames differ from gymnasium's CarRacing-v3's on the same track.

Both envs are reset with the same seed (so the same track) and given the same actions;
the physics is the same, so the car follows the same path, and each of gymnasium's
96x96 RGB states is turned gray as the fast env's frames are
(:func:`~bcgail.envs.carracing.render.to_gray`) and compared with the fast env's newest
frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from bcgail.envs.carracing.env import CarRacingVectorEnv
from bcgail.envs.carracing.render import BAR_TOP, to_gray


@dataclass(frozen=True)
class FrameDiff:
    """Absolute gray-level differences (0-255) over the compared frames."""

    mean: float  # over every pixel of every frame
    max: float  # the largest anywhere (the reward digits, drawn in another font)
    mean_scene: float  # above the bottom bar only
    max_scene: float
    p99_scene: float  # 99th percentile above the bottom bar
    steps: int
    same_path: bool  # the car's position matched gymnasium's at every step


def driving_actions(steps: int) -> np.ndarray:
    """A fixed action sequence that drives along, turns both ways and brakes."""
    t = np.arange(steps)
    steer = 0.5 * np.sin(t / 20)
    gas = np.where(t % 40 < 30, 0.6, 0.0)
    brake = np.where(t % 40 < 30, 0.0, 0.3)
    return np.stack([steer, gas, brake], axis=1).astype(np.float32)


def compare_frames(seed: int, steps: int = 200) -> FrameDiff:
    """Play :func:`driving_actions` in both envs from ``seed``; the frame differences."""
    ref = gym.make("CarRacing-v3")
    fast = CarRacingVectorEnv(1)
    ref_obs, _ = ref.reset(seed=seed)
    fast_obs, _ = fast.reset(seed=seed)
    diffs = [np.abs(to_gray(ref_obs).astype(int) - fast_obs[0, -1].astype(int))]
    same = True
    for a in driving_actions(steps):
        ref_obs, _, ref_term, ref_trunc, _ = ref.step(a)
        fast_obs, _, term, trunc, _ = fast.step(a[None])
        p, q = ref.unwrapped.car.hull.position, fast.sims[0].car.hull.position
        same &= bool(p[0] == q[0] and p[1] == q[1])
        if ref_term or ref_trunc or term[0] or trunc[0]:
            break  # the fast env has already started its next episode
        diffs.append(np.abs(to_gray(ref_obs).astype(int) - fast_obs[0, -1].astype(int)))
    ref.close()
    d = np.stack(diffs)
    scene = d[:, :BAR_TOP]
    return FrameDiff(mean=float(d.mean()), max=float(d.max()), mean_scene=float(scene.mean()),
                     max_scene=float(scene.max()), p99_scene=float(np.percentile(scene, 99)),
                     steps=len(diffs), same_path=same)
