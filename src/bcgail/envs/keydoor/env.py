"""The Key-Door grid world (MazeBase-like), batched in NumPy.

An ``N x N`` grid is split into two rooms by a wall, vertical or horizontal, at a random
row or column; one random cell of the wall is a locked door. The agent and the key start
in one room and the goal lies in the other, all at random cells, new every episode. The
agent must pick up the key, open the door and step onto the goal.

- Actions (``Discrete(6)``): 0 up, 1 down, 2 left, 3 right, 4 pick up (the key, when
  standing on it), 5 toggle (opens the locked door when standing next to it, 4-neighbour,
  holding the key). Moves into the grid's edge, a wall or a locked door do nothing.
- Observation: the fully observed grid of object ids (:data:`OBJECTS`), ``int8``
  ``(N, N)``. The agent's cell shows the agent (with or without the key, or standing on
  the key) instead of what lies under it, so the grid still determines the state.
- Reward 1 on stepping onto the goal, which ends the episode (``terminated``); 0 otherwise.
- Time limit: ``8 * N`` steps (``truncated``). An optimal episode needs at most about
  ``6 * N`` (two room crossings for the key and the door, one for the goal), so the limit
  never cuts an expert short.

Two options give the reference task of Sukhbaatar et al. 2018 (tesatory/hsp), which the
paper's grid world extends: ``door_opens_on_pickup=True`` opens the door the moment the
key is picked up (no toggle needed; toggle then does nothing), and ``max_steps_factor=10``
sets the limit to ``10 * N`` (80 steps at 8x8). ``KeyDoorRef-8x8-v0``, ``-10x10-``,
``-12x12-`` register both; any combination is ``gym.make("KeyDoor-v0", size=N,
door_opens_on_pickup=..., max_steps_factor=...)``.

:class:`KeyDoorVectorEnv` steps ``n`` grids in one batched NumPy step behind gymnasium's
``VectorEnv`` API, auto-resetting in the step that ends an episode (the last observation
goes to ``info["final_obs"]``). :class:`KeyDoorEnv` is the single-env gymnasium ``Env``,
registered as ``KeyDoor-8x8-v0``, ``KeyDoor-10x10-v0``, ``KeyDoor-12x12-v0`` and
``KeyDoor-v0`` (any ``size >= 6`` through ``gym.make("KeyDoor-v0", size=N)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from bcgail.envs.autoreset import final_obs_info

# Object ids of the observation grid.
EMPTY, WALL, DOOR_LOCKED, DOOR_OPEN, KEY, GOAL, AGENT, AGENT_WITH_KEY, AGENT_ON_KEY = range(9)
OBJECTS = ("empty", "wall", "door_locked", "door_open", "key", "goal", "agent",
           "agent_with_key", "agent_on_key")
UP, DOWN, LEFT, RIGHT, PICKUP, TOGGLE = range(6)
ACTIONS = ("up", "down", "left", "right", "pickup", "toggle")
MOVES = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
MIN_SIZE = 6
# Episode step limit in units of the grid size: ours; the reference task uses 10.
MAX_STEPS_FACTOR = 8
REFERENCE_MAX_STEPS_FACTOR = 10


def max_steps_for(size: int, factor: int = MAX_STEPS_FACTOR) -> int:
    """The episode step limit of a ``size x size`` grid: ``factor * size``."""
    return factor * size


@dataclass
class KeyDoorState:
    """The full state of ``n`` grids (``(n,)`` arrays; ``layout`` is ``(n, N, N)``).

    ``layout`` holds walls and the door (locked or open); the key, the goal and the agent
    are drawn on top of it. ``key`` is ``(-1, -1)`` once picked up.
    """

    layout: np.ndarray
    agent: np.ndarray  # (n, 2) row, column
    key: np.ndarray  # (n, 2)
    goal: np.ndarray  # (n, 2)
    door: np.ndarray  # (n, 2)
    has_key: np.ndarray  # (n,) bool
    steps: np.ndarray  # (n,) int64

    @classmethod
    def empty(cls, n: int, size: int) -> KeyDoorState:
        """``n`` blank grids, to be filled by :func:`sample_episode`."""
        z = np.zeros((n, 2), dtype=np.int64)
        return cls(np.zeros((n, size, size), dtype=np.int8), z.copy(), z.copy(), z.copy(),
                   z.copy(), np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64))

    def copy(self) -> KeyDoorState:
        """A deep copy."""
        return KeyDoorState(*(np.array(getattr(self, f)) for f in
                              ("layout", "agent", "key", "goal", "door", "has_key", "steps")))


def sample_episode(state: KeyDoorState, i: int, rng: np.random.Generator) -> None:
    """Draw a new random episode into grid ``i`` of ``state``."""
    size = state.layout.shape[1]
    layout = np.zeros((size, size), dtype=np.int8)
    wall = int(rng.integers(2, size - 2))  # both rooms at least two cells wide
    door = int(rng.integers(size))
    layout[:, wall] = WALL
    layout[door, wall] = DOOR_LOCKED
    cols_left, cols_right = np.arange(wall), np.arange(wall + 1, size)
    start_cols, goal_cols = (cols_left, cols_right) if rng.integers(2) == 0 else \
        (cols_right, cols_left)
    # Two distinct cells of the start room (agent, key), one of the goal room.
    picks = rng.choice(size * len(start_cols), size=2, replace=False)
    agent = (picks[0] // len(start_cols), start_cols[picks[0] % len(start_cols)])
    key = (picks[1] // len(start_cols), start_cols[picks[1] % len(start_cols)])
    g = int(rng.integers(size * len(goal_cols)))
    goal = (g // len(goal_cols), goal_cols[g % len(goal_cols)])
    cells = np.array([agent, key, goal, (door, wall)], dtype=np.int64)
    if rng.integers(2) == 1:  # a horizontal wall: transpose the whole episode
        layout, cells = layout.T.copy(), cells[:, ::-1]
    state.layout[i] = layout
    state.agent[i], state.key[i], state.goal[i], state.door[i] = cells
    state.has_key[i] = False
    state.steps[i] = 0


def render(state: KeyDoorState, rows: np.ndarray | None = None) -> np.ndarray:
    """The int8 observation grids of ``state``: ``(n, N, N)``, or ``(len(rows), N, N)``
    for the grids ``rows`` only."""
    rows = np.arange(len(state.agent)) if rows is None else np.asarray(rows)
    out = np.arange(len(rows))
    obs = state.layout[rows]  # fancy indexing: a copy
    key, goal, agent = state.key[rows], state.goal[rows], state.agent[rows]
    with_key = key[:, 0] >= 0
    obs[out[with_key], key[with_key, 0], key[with_key, 1]] = KEY
    obs[out, goal[:, 0], goal[:, 1]] = GOAL
    on_key = np.all(agent == key, axis=1)
    code = np.where(state.has_key[rows], AGENT_WITH_KEY,
                    np.where(on_key, AGENT_ON_KEY, AGENT))
    obs[out, agent[:, 0], agent[:, 1]] = code
    return obs


def transition(state: KeyDoorState, actions: np.ndarray, door_opens_on_pickup: bool = False
               ) -> np.ndarray:
    """Apply ``actions`` to every grid in place; return whether each reached the goal.

    ``door_opens_on_pickup``: picking up the key also opens the door (the reference task).
    """
    n, size = len(state.agent), state.layout.shape[1]
    rows = np.arange(n)
    actions = np.asarray(actions, dtype=np.int64)
    moving = actions < 4
    target = state.agent + MOVES[np.minimum(actions, 3)]
    inside = np.all((target >= 0) & (target < size), axis=1)
    t = np.clip(target, 0, size - 1)
    cell = state.layout[rows, t[:, 0], t[:, 1]]
    free = inside & ((cell == EMPTY) | (cell == DOOR_OPEN))
    go = moving & free
    state.agent[go] = target[go]
    pick = (actions == PICKUP) & ~state.has_key & np.all(state.agent == state.key, axis=1)
    state.has_key[pick] = True
    state.key[pick] = -1
    if door_opens_on_pickup:
        idx = rows[pick]
        state.layout[idx, state.door[idx, 0], state.door[idx, 1]] = DOOR_OPEN
    near_door = np.abs(state.agent - state.door).sum(axis=1) == 1
    locked = state.layout[rows, state.door[:, 0], state.door[:, 1]] == DOOR_LOCKED
    toggle = (actions == TOGGLE) & state.has_key & near_door & locked
    idx = rows[toggle]
    state.layout[idx, state.door[idx, 0], state.door[idx, 1]] = DOOR_OPEN
    state.steps += 1
    return np.all(state.agent == state.goal, axis=1)


def check_size(size: int) -> int:
    """``size`` as an int, or ValueError when the grid would be too small for two rooms."""
    if int(size) != size or size < MIN_SIZE:
        raise ValueError(f"Key-Door grid size must be an integer >= {MIN_SIZE}, got {size}")
    return int(size)


def check_max_steps(size: int, max_steps: int | None, factor: int) -> int:
    """The step limit from an explicit ``max_steps`` or ``factor * size``; ValueError for
    a non-positive value or for both given (they would contradict each other)."""
    if int(factor) != factor or factor < 1:
        raise ValueError(f"Key-Door max_steps_factor must be a positive integer, got {factor}")
    if max_steps is None:
        return max_steps_for(size, int(factor))
    if factor != MAX_STEPS_FACTOR:
        raise ValueError("pass either max_steps or max_steps_factor, not both")
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"Key-Door max_steps must be a positive integer, got {max_steps}")
    return int(max_steps)


def _spaces(size: int) -> tuple[spaces.Box, spaces.Discrete]:
    obs = spaces.Box(0, len(OBJECTS) - 1, shape=(size, size), dtype=np.int8)
    return obs, spaces.Discrete(len(ACTIONS))


class KeyDoorVectorEnv(VectorEnv):
    """``n`` Key-Door grids stepped together; same-step auto-reset.

    ``reset(seed=s)`` gives env ``i`` its own generator seeded ``s + i`` (as
    ``SyncVectorEnv`` seeds its envs), which also draws that env's later episodes.
    ``door_opens_on_pickup`` and ``max_steps_factor`` as in the module docstring.
    """

    def __init__(self, n: int, size: int = 8, max_steps: int | None = None,
                 door_opens_on_pickup: bool = False,
                 max_steps_factor: int = MAX_STEPS_FACTOR) -> None:
        self.size = check_size(size)
        self.max_steps = check_max_steps(self.size, max_steps, max_steps_factor)
        self.door_opens_on_pickup = bool(door_opens_on_pickup)
        self.num_envs = n
        self.single_observation_space, self.single_action_space = _spaces(self.size)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        self.render_mode = None
        self.closed = False
        self.state = KeyDoorState.empty(n, self.size)
        self.rngs = [np.random.default_rng() for _ in range(n)]

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Start a new episode in every env."""
        if seed is not None:
            self.rngs = [np.random.default_rng(seed + i) for i in range(self.num_envs)]
        for i, rng in enumerate(self.rngs):
            sample_episode(self.state, i, rng)
        return render(self.state), {}

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        """One step of every env; ended episodes restart at once."""
        reached = transition(self.state, actions, self.door_opens_on_pickup)
        obs = render(self.state)
        reward = reached.astype(np.float64)
        truncated = ~reached & (self.state.steps >= self.max_steps)
        done = reached | truncated
        ended = np.flatnonzero(done)
        info = final_obs_info({int(i): obs[i].copy() for i in ended}, self.num_envs)
        if len(ended):
            for i in ended:
                sample_episode(self.state, i, self.rngs[i])
            obs[ended] = render(self.state, ended)  # only the grids that restarted
        return obs, reward, reached, truncated, info


class KeyDoorEnv(gym.Env):
    """One Key-Door grid as a gymnasium ``Env`` (see the module docstring)."""

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, size: int = 8, max_steps: int | None = None,
                 render_mode: str | None = None, door_opens_on_pickup: bool = False,
                 max_steps_factor: int = MAX_STEPS_FACTOR) -> None:
        self.size = check_size(size)
        self.max_steps = check_max_steps(self.size, max_steps, max_steps_factor)
        self.door_opens_on_pickup = bool(door_opens_on_pickup)
        self.observation_space, self.action_space = _spaces(self.size)
        self.render_mode = render_mode
        self.state = KeyDoorState.empty(1, self.size)

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Draw a new episode from the env's generator (seeded when ``seed`` is given)."""
        super().reset(seed=seed)
        sample_episode(self.state, 0, self.np_random)
        return render(self.state)[0], {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply one action."""
        reached = bool(transition(self.state, np.array([action]),
                                  self.door_opens_on_pickup)[0])
        truncated = not reached and int(self.state.steps[0]) >= self.max_steps
        return render(self.state)[0], float(reached), reached, truncated, {}

    def render(self) -> str | None:  # type: ignore[override]
        """The grid as text (``ansi``): ``#`` wall, ``D``/``d`` door locked/open, ``k`` key,
        ``G`` goal, ``A`` agent (``a`` with the key, ``@`` on the key)."""
        if self.render_mode != "ansi":
            return None
        chars = ".#Ddk" "GAa@"
        return "\n".join("".join(chars[v] for v in row) for row in render(self.state)[0])


def keydoor_kwargs(env_id: str) -> dict[str, Any] | None:
    """The task options of a registered Key-Door id (``size``, ``door_opens_on_pickup``,
    ``max_steps_factor``, with their defaults filled in), or None for any other id."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return None
    if spec.entry_point != f"{__name__}:KeyDoorEnv":
        return None
    kwargs = {"size": 8, "door_opens_on_pickup": False, "max_steps_factor": MAX_STEPS_FACTOR}
    unknown = sorted(set(spec.kwargs) - set(kwargs) - {"max_steps", "render_mode"})
    if unknown:
        raise ValueError(f"{env_id}: unknown Key-Door options {unknown}")
    kwargs.update({k: v for k, v in spec.kwargs.items() if k in kwargs})
    return kwargs


def keydoor_size(env_id: str) -> int | None:
    """The grid size of a registered Key-Door id, or None for any other id."""
    kwargs = keydoor_kwargs(env_id)
    return None if kwargs is None else int(kwargs["size"])


def register() -> None:
    """Register the Key-Door ids with gymnasium (idempotent)."""
    for size in (8, 10, 12):
        name = f"KeyDoor-{size}x{size}-v0"
        if name not in gym.registry:
            gym.register(name, entry_point=f"{__name__}:KeyDoorEnv", kwargs={"size": size})
        # The reference task (tesatory/hsp): the key opens the door, limit 10 N.
        name = f"KeyDoorRef-{size}x{size}-v0"
        if name not in gym.registry:
            gym.register(name, entry_point=f"{__name__}:KeyDoorEnv",
                         kwargs={"size": size, "door_opens_on_pickup": True,
                                 "max_steps_factor": REFERENCE_MAX_STEPS_FACTOR})
    if "KeyDoor-v0" not in gym.registry:
        gym.register("KeyDoor-v0", entry_point=f"{__name__}:KeyDoorEnv", kwargs={"size": 8})
