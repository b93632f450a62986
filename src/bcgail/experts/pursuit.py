"""A scripted CarRacing driver: pure pursuit on the track's centre line with speed control.

It reads the env's internal state (the track's centre points and the car's pose and
velocity), not the pixels:

- Steering (pure pursuit): aim at the centre point a lookahead distance ahead of the
  nearest one, the lookahead growing with speed; the front wheels' target angle is the
  pure-pursuit angle ``atan(2 L sin(alpha) / d)`` for the car's wheelbase ``L``, the
  target's bearing ``alpha`` and distance ``d``.
- Speed: a target speed from how much the road turns over a braking distance ahead
  (straight: ``v_max``; sharper: slower), reached with full gas below it, coasting just
  above it and braking well above it. Gas is cut while steering hard, since the car is
  rear-wheel driven and spins out otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from bcgail.envs import portable_math as pm
from bcgail.envs.carracing.track import TRACK_DETAIL_STEP

# Front to rear axle of gymnasium's car (wheels at y = +80 and -82, times SIZE 0.02).
WHEELBASE = (80 + 82) * 0.02


@dataclass
class PursuitSettings:
    """The controller's gains (a random search over 40 settings, scored on the tracks of
    seeds 1000-1009; docs/envs/carracing.md reports held-out tracks)."""

    lookahead_base: float = 5.8  # metres
    lookahead_per_speed: float = 0.37  # extra metres per m/s
    steer_gain: float = 0.9
    v_max: float = 148.0  # m/s on a straight (more than the car reaches)
    v_min: float = 35.0
    turn_slowdown: float = 105.0  # m/s less per radian of turn ahead
    brake_window: float = 0.82  # seconds of travel scanned for turns
    brake_margin: float = 4.9  # brake when this much too fast
    hard_steer: float = 0.54  # |steer| above which gas is cut


class PursuitDriver:
    """Drives one CarRacing world (:class:`~bcgail.envs.carracing.env.RaceSim`)."""

    def __init__(self, settings: PursuitSettings | None = None) -> None:
        self.settings = settings or PursuitSettings()
        self.track_id: int | None = None
        self.index = 0

    def action(self, sim: object) -> np.ndarray:
        """``(steer, gas, brake)`` for the world's current state."""
        s = self.settings
        track = sim.track  # type: ignore[attr-defined]
        car = sim.car  # type: ignore[attr-defined]
        pts = track.points[:, 2:4]
        n = len(pts)
        if self.track_id != id(track):  # a new episode: start from the start line
            self.track_id, self.index = id(track), 0
        hull = car.hull
        px, py = hull.position
        vx, vy = hull.linearVelocity
        speed = math.hypot(vx, vy)
        # The nearest centre point, searched a little behind and ahead of the last one
        # so that a track passing close to itself does not make the driver jump.
        window = (self.index + np.arange(-5, 40)) % n
        d = pts[window] - (px, py)
        self.index = int(window[np.argmin(np.einsum("ij,ij->i", d, d))])
        ahead = s.lookahead_base + s.lookahead_per_speed * speed
        tx, ty = pts[(self.index + max(1, round(ahead / TRACK_DETAIL_STEP))) % n]
        heading = hull.angle
        fx, fy = -math.sin(heading), math.cos(heading)
        dx, dy = tx - px, ty - py
        alpha = math.atan2(fx * dy - fy * dx, fx * dx + fy * dy)  # > 0: target to the left
        dist = max(math.hypot(dx, dy), 1e-6)
        wheel = math.atan(2 * WHEELBASE * math.sin(alpha) / dist)
        # The env steers the wheels towards -steer: a left turn is a negative command.
        steer = float(np.clip(-s.steer_gain * wheel / 0.4, -1, 1))
        # The largest heading change between here and each point within the window ahead.
        span = max(2, round(max(speed, 10.0) * s.brake_window / TRACK_DETAIL_STEP))
        beta = track.points[(self.index + np.arange(span)) % n, 1]
        turn = np.abs(pm.wrapped_angle(beta - beta[0])).max()
        target = max(s.v_min, s.v_max - s.turn_slowdown * turn)
        gas = 1.0 if speed < target and abs(steer) < s.hard_steer else 0.0
        brake = 0.8 if speed > target + s.brake_margin else 0.0
        return np.array([steer, gas, brake], np.float32)


def pursuit_actor(env: gym.Env, settings: PursuitSettings | None = None
                  ) -> Callable[[np.ndarray], np.ndarray]:
    """``act(obs)`` for a CarRacingFast-v0 env (its observation is ignored: the driver
    reads the env's world)."""
    base = env.unwrapped
    if not hasattr(base, "sim"):
        raise TypeError(f"the pursuit driver needs CarRacingFast-v0, got {env}")
    driver = PursuitDriver(settings)
    return lambda obs: driver.action(base.sim)
