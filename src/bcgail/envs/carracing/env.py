"""A fast CarRacing from pixels: gymnasium's CarRacing-v3 world, drawn at 96x96 in NumPy.

Same track generation (:mod:`bcgail.envs.carracing.track`), Box2D physics (gymnasium's own
``Car``, the same world, tiles and step sizes), rewards and terminations as gymnasium's
CarRacing-v3 with its defaults (continuous actions ``(steer, gas, brake)``, no domain
randomisation, a lap done when every tile is visited); the frame is drawn straight at
96x96 by :mod:`bcgail.envs.carracing.render` instead of at 1000x800 and shrunk.

- Observation: the last 4 frames, gray uint8, ``(4, 96, 96)``, oldest first. At an
  episode's start the older slots are zero (as the stacking of the pytorch-a2c-ppo-acktr
  scripts the paper's authors used).
- Reward: ``+1000 / N`` per tile first visited, ``-0.1`` per step; ``-100`` (and the end)
  when the car leaves the playfield.
- Ends: ``terminated`` when every tile has been visited or the car left the field;
  ``truncated`` after 1,000 steps.

:class:`CarRacingVectorEnv` steps ``n`` worlds (Box2D, one at a time) and draws all their
frames in one batched NumPy pass, auto-resetting in the step that ends an episode (the
last observation goes to ``info["final_obs"]``). :class:`CarRacingFastEnv` is the
single-env gymnasium ``Env``, registered as ``CarRacingFast-v0``; ``render()`` in
``rgb_array`` mode gives the current 96x96 frame in colour.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bcgail.errors import install_hint

try:
    import Box2D
    from Box2D.b2 import contactListener, fixtureDef, polygonShape
except ImportError as exc:  # the optional extra is missing: say how to get it
    raise ImportError(f"CarRacingFast-v0 needs Box2D: {install_hint('carracing')}") from exc
from gymnasium.envs.box2d.car_dynamics import Car
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from bcgail.envs.autoreset import final_obs_info
from bcgail.envs.carracing.registry import MAX_STEPS
from bcgail.envs.carracing.render import (STATE, CarPose, FrameRenderer, RoadScene, road_scene,
                                          track_scene)
from bcgail.envs.carracing.track import PLAYFIELD, Track, sample_track

FPS = 50
FRAME_STACK = 4
LAP_COMPLETE_PERCENT = 0.95


class _Tile:
    """What a tile's Box2D body carries: its index, its friction (read by gymnasium's
    ``Car.step``) and whether a wheel has visited it."""

    __slots__ = ("idx", "road_friction", "visited")

    def __init__(self, idx: int) -> None:
        self.idx, self.road_friction, self.visited = idx, 1.0, False


class _TileContacts(contactListener):
    """Tile visits and friction, as gymnasium's ``FrictionDetector`` keeps them."""

    def __init__(self, sim: RaceSim) -> None:
        contactListener.__init__(self)
        self.sim = sim

    def BeginContact(self, contact: Any) -> None:  # noqa: N802 - Box2D's name
        """A fixture starts touching another."""
        self._touch(contact, True)

    def EndContact(self, contact: Any) -> None:  # noqa: N802 - Box2D's name
        """A fixture stops touching another."""
        self._touch(contact, False)

    def _touch(self, contact: Any, begin: bool) -> None:
        if self.sim.destroying:
            return  # bodies being destroyed: their user data is already gone
        a, b = contact.fixtureA.body.userData, contact.fixtureB.body.userData
        tile, other = (a, b) if isinstance(a, _Tile) else (b, a)
        if not isinstance(tile, _Tile):
            return
        sim = self.sim
        sim.touched[tile.idx] = True  # any contact (hull too) greys the tile for good
        if other is None or not hasattr(other, "tiles"):
            return  # only wheels count visits and feel the road's friction
        if not begin:
            other.tiles.remove(tile)
            return
        other.tiles.add(tile)
        if not tile.visited:
            tile.visited = True
            sim.reward += 1000.0 / sim.track.n_tiles
            sim.visited += 1
            if tile.idx == 0 and sim.visited / sim.track.n_tiles > LAP_COMPLETE_PERCENT:
                sim.new_lap = True


class RaceSim:
    """One CarRacing world: the Box2D world, one track's tiles, the car and the reward."""

    def __init__(self) -> None:
        self.listener = _TileContacts(self)
        self.world = Box2D.b2World((0, 0), contactListener=self.listener)
        self.bodies: list[Any] = []
        self.car: Car | None = None
        self.track: Track | None = None
        self.scene: RoadScene | None = None  # the track's edges, drawn every step
        self.touched = np.zeros(0, bool)
        self.reward = self.prev_reward = 0.0
        self.visited = 0
        self.new_lap = False
        self.t = 0.0
        self.steps = 0
        self.destroying = False

    def reset(self, rng: np.random.Generator) -> None:
        """Remove the old track and car; build a new track from ``rng``; take the first
        (action-less) step, as gymnasium's ``reset`` does."""
        self.destroying = True
        for body in self.bodies:
            self.world.DestroyBody(body)
        if self.car is not None:
            self.car.destroy()
        self.destroying = False
        self.track = sample_track(rng)
        self.scene = track_scene(self.track)
        self.touched = np.zeros(self.track.n_tiles, bool)
        self.reward = self.prev_reward = 0.0
        self.visited = 0
        self.new_lap = False
        self.t = 0.0
        self.steps = 0
        fd = fixtureDef(shape=polygonShape(vertices=[(0, 0), (1, 0), (1, -1), (0, -1)]))
        self.bodies = []
        for i, quad in enumerate(self.track.tiles):
            fd.shape.vertices = [tuple(p) for p in quad]
            body = self.world.CreateStaticBody(fixtures=fd)
            body.userData = _Tile(i)
            body.fixtures[0].sensor = True
            self.bodies.append(body)
        beta, x, y = self.track.points[0, 1:4]
        self.car = Car(self.world, float(beta), float(x), float(y))
        self._physics()

    def _physics(self) -> None:
        self.car.step(1.0 / FPS)
        self.world.Step(1.0 / FPS, 6 * 30, 2 * 30)
        self.t += 1.0 / FPS

    def step(self, action: np.ndarray) -> tuple[float, bool]:
        """Apply ``(steer, gas, brake)`` for one step; the step's reward and whether the
        episode terminated (lap done or off the field)."""
        a = np.asarray(action, np.float64)
        car = self.car
        car.steer(-a[0])
        car.gas(a[1])
        car.brake(a[2])
        self._physics()
        self.steps += 1
        self.reward -= 0.1
        car.fuel_spent = 0.0
        reward = self.reward - self.prev_reward
        self.prev_reward = self.reward
        terminated = self.visited == self.track.n_tiles or self.new_lap
        x, y = car.hull.position
        if abs(x) > PLAYFIELD or abs(y) > PLAYFIELD:
            terminated, reward = True, -100.0
        return reward, terminated

    def pose_into(self, pose: CarPose, i: int) -> None:
        """Write what the frame shows of this car into row ``i`` of ``pose``."""
        car = self.car
        hull = car.hull
        p = hull.position
        pose.hull[i] = (p[0], p[1], hull.angle)
        for k, w in enumerate(car.wheels):
            q = w.position
            pose.wheels[i, k] = (q[0], q[1], w.angle)
            pose.phase[i, k] = w.phase
            pose.omega[i, k] = w.omega
        v = hull.linearVelocity
        pose.speed[i] = np.sqrt(v[0] * v[0] + v[1] * v[1])
        pose.steer[i] = car.wheels[0].joint.angle
        pose.yaw_rate[i] = hull.angularVelocity
        pose.t[i] = self.t
        pose.reward[i] = self.reward


def empty_pose(n: int) -> CarPose:
    """A :class:`CarPose` of ``n`` cars to be filled by :meth:`RaceSim.pose_into`."""
    return CarPose(hull=np.zeros((n, 3)), wheels=np.zeros((n, 4, 3)), phase=np.zeros((n, 4)),
                   speed=np.zeros(n), omega=np.zeros((n, 4)), steer=np.zeros(n),
                   yaw_rate=np.zeros(n), t=np.zeros(n), reward=np.zeros(n))


def observation_space() -> spaces.Box:
    """The stacked gray frames: ``(4, 96, 96)`` uint8."""
    return spaces.Box(0, 255, shape=(FRAME_STACK, STATE, STATE), dtype=np.uint8)


def action_space() -> spaces.Box:
    """gymnasium CarRacing-v3's continuous actions: steer in [-1, 1], gas and brake in
    [0, 1]."""
    return spaces.Box(np.array([-1, 0, 0], np.float32), np.array([1, 1, 1], np.float32))


class CarRacingWorlds:
    """``n`` worlds, their generators and their frames: what both envs share."""

    def __init__(self, n: int, gray: bool = True) -> None:
        self.sims = [RaceSim() for _ in range(n)]
        self.rngs = [seeding.np_random()[0] for _ in range(n)]
        self.renderer = FrameRenderer(gray)
        self.pose = empty_pose(n)
        self.scene: RoadScene | None = None

    def seed(self, seed: int | None) -> None:
        """Env ``i`` draws its tracks from gymnasium's generator for ``seed + i``."""
        if seed is not None:
            self.rngs = [seeding.np_random(seed + i)[0] for i in range(len(self.sims))]

    def reset(self, envs: list[int] | np.ndarray) -> None:
        """New tracks for ``envs``; the joint scene is rebuilt."""
        for i in envs:
            self.sims[i].reset(self.rngs[i])
        self.scene = road_scene([s.scene for s in self.sims])

    def frames(self) -> np.ndarray:
        """The current frame of every env."""
        for i, sim in enumerate(self.sims):
            sim.pose_into(self.pose, i)
        touched = np.concatenate([s.touched for s in self.sims])
        return self.renderer.render(self.scene, self.pose, touched)


class CarRacingVectorEnv(VectorEnv):
    """``n`` fast CarRacing envs stepped together; same-step auto-reset.

    ``reset(seed=s)`` gives env ``i`` gymnasium's generator for seed ``s + i`` (as
    ``SyncVectorEnv`` seeds its envs: env ``i``'s first track is CarRacing-v3's for that
    seed), which also draws that env's later tracks.
    """

    def __init__(self, n: int, max_steps: int = MAX_STEPS) -> None:
        self.num_envs = n
        self.max_steps = int(max_steps)
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        self.render_mode = None
        self.closed = False
        self.worlds = CarRacingWorlds(n)
        self.stack = np.zeros((n, FRAME_STACK, STATE, STATE), np.uint8)

    @property
    def sims(self) -> list[RaceSim]:
        """The worlds (for scripted experts that read the track and the car)."""
        return self.worlds.sims

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Start a new episode in every env."""
        self.worlds.seed(seed)
        self.worlds.reset(range(self.num_envs))
        self.stack[:] = 0
        self.stack[:, -1] = self.worlds.frames()
        return self.stack.copy(), {}

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        """One step of every env; ended episodes restart at once."""
        actions = np.asarray(actions)
        reward = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, bool)
        for i, sim in enumerate(self.worlds.sims):
            reward[i], terminated[i] = sim.step(actions[i])
        steps = np.array([s.steps for s in self.worlds.sims])
        truncated = ~terminated & (steps >= self.max_steps)
        self.stack[:, :-1] = self.stack[:, 1:]
        self.stack[:, -1] = self.worlds.frames()
        ended = np.flatnonzero(terminated | truncated)
        info = final_obs_info({int(i): self.stack[i].copy() for i in ended}, self.num_envs)
        if len(ended):
            self.worlds.reset(ended)
            first = self.worlds.frames()  # drawn for all, kept for the restarted ones
            self.stack[ended] = 0
            self.stack[ended, -1] = first[ended]
        return self.stack.copy(), reward, terminated, truncated, info


class CarRacingFastEnv(gym.Env):
    """One fast CarRacing env as a gymnasium ``Env`` (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(self, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.render_mode = render_mode
        self.worlds = CarRacingWorlds(1)
        self.colour = FrameRenderer(gray=False) if render_mode else None
        self.stack = np.zeros((FRAME_STACK, STATE, STATE), np.uint8)

    @property
    def sim(self) -> RaceSim:
        """The world (for scripted experts that read the track and the car)."""
        return self.worlds.sims[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """A new track from the env's generator (seeded when ``seed`` is given)."""
        super().reset(seed=seed)
        self.worlds.rngs = [self.np_random]
        self.worlds.reset([0])
        self.stack[:] = 0
        self.stack[-1] = self.worlds.frames()[0]
        return self.stack.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply one ``(steer, gas, brake)`` action."""
        reward, terminated = self.sim.step(action)
        self.stack[:-1] = self.stack[1:]
        self.stack[-1] = self.worlds.frames()[0]
        return self.stack.copy(), float(reward), bool(terminated), False, {}

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The current frame in colour, ``(96, 96, 3)`` uint8 (``rgb_array`` mode)."""
        if self.colour is None:
            return None
        w = self.worlds
        touched = w.sims[0].touched
        return self.colour.render(w.scene, w.pose, touched)[0]
