"""The Key-Door expert: A* over (position, has_key, door_open), read off the observation.

Every action costs 1, so A* with the Manhattan distance to the goal (admissible and
consistent: one action moves the agent by at most one cell) returns a shortest action
sequence. The planner needs the fully observed grid and which task it is in: in the
reference task (``door_opens_on_pickup``) picking up the key also opens the door, which
an observation taken before the pickup does not show.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from bcgail.envs.keydoor.env import (AGENT, AGENT_ON_KEY, AGENT_WITH_KEY, DOOR_LOCKED, DOOR_OPEN,
                                 GOAL, KEY, MOVES, PICKUP, TOGGLE, WALL)

Cell = tuple[int, int]
Node = tuple[int, int, bool, bool]  # row, column, has_key, door_open


@dataclass(frozen=True)
class GridProblem:
    """What the planner reads from one observation."""

    size: int
    walls: frozenset[Cell]
    door: Cell
    goal: Cell
    key: Cell | None  # None once picked up
    start: Node
    door_opens_on_pickup: bool = False

    @classmethod
    def from_obs(cls, obs: np.ndarray, door_opens_on_pickup: bool = False) -> GridProblem:
        """Parse a Key-Door observation grid (of the task ``door_opens_on_pickup`` names)."""
        obs = np.asarray(obs)
        size = obs.shape[0]
        agent_cells = np.argwhere(np.isin(obs, (AGENT, AGENT_WITH_KEY, AGENT_ON_KEY)))
        if len(agent_cells) != 1:
            raise ValueError("observation must show exactly one agent")
        agent = (int(agent_cells[0][0]), int(agent_cells[0][1]))
        code = int(obs[agent])
        keys = np.argwhere(obs == KEY)
        key = agent if code == AGENT_ON_KEY else (
            (int(keys[0][0]), int(keys[0][1])) if len(keys) else None)
        doors = np.argwhere((obs == DOOR_LOCKED) | (obs == DOOR_OPEN))
        # No door visible: the agent stands in the (necessarily open) doorway.
        door = (int(doors[0][0]), int(doors[0][1])) if len(doors) else agent
        door_open = not len(doors) or obs[door] == DOOR_OPEN
        goals = np.argwhere(obs == GOAL)
        if len(goals) != 1:
            raise ValueError("observation must show exactly one goal")
        walls = frozenset((int(r), int(c)) for r, c in np.argwhere(obs == WALL))
        return cls(size, walls, door, (int(goals[0][0]), int(goals[0][1])), key,
                   (agent[0], agent[1], code == AGENT_WITH_KEY, bool(door_open)),
                   door_opens_on_pickup)

    def successors(self, node: Node) -> list[tuple[int, Node]]:
        """``(action, next node)`` for every action that changes the state."""
        r, c, has_key, door_open = node
        out = []
        for a, (dr, dc) in enumerate(MOVES):
            nr, nc = r + int(dr), c + int(dc)
            if not (0 <= nr < self.size and 0 <= nc < self.size):
                continue
            if (nr, nc) in self.walls or ((nr, nc) == self.door and not door_open):
                continue
            out.append((a, (nr, nc, has_key, door_open)))
        if not has_key and self.key == (r, c):
            out.append((PICKUP, (r, c, True, door_open or self.door_opens_on_pickup)))
        if has_key and not door_open and abs(r - self.door[0]) + abs(c - self.door[1]) == 1:
            out.append((TOGGLE, (r, c, has_key, True)))
        return out


def plan(problem: GridProblem) -> list[tuple[Node, int]]:
    """A shortest sequence of ``(node before, action)`` from the start to the goal.

    Raises ValueError if the goal cannot be reached (never, for a valid Key-Door grid).
    """
    goal = problem.goal

    def h(node: Node) -> int:
        return abs(node[0] - goal[0]) + abs(node[1] - goal[1])

    start = problem.start
    came: dict[Node, tuple[Node, int] | None] = {start: None}
    cost = {start: 0}
    frontier = [(h(start), 0, 0, start)]  # (f, tie-break, g, node)
    tie = 0
    while frontier:
        _, _, g, node = heapq.heappop(frontier)
        if g > cost[node]:
            continue  # a stale entry
        if (node[0], node[1]) == goal:
            path = []
            while came[node] is not None:
                prev, action = came[node]  # type: ignore[misc]
                path.append((prev, action))
                node = prev
            return path[::-1]
        for action, nxt in problem.successors(node):
            if g + 1 < cost.get(nxt, 1 << 30):
                cost[nxt], came[nxt] = g + 1, (node, action)
                tie += 1
                heapq.heappush(frontier, (g + 1 + h(nxt), tie, g + 1, nxt))
    raise ValueError("the goal is unreachable from this grid")


class AStarExpert:
    """A policy ``obs -> action`` that follows an optimal plan, replanning whenever the
    observed state is not the one the current plan expects (a new episode, or a caller
    that deviated).

    Args:
        door_opens_on_pickup: plan for the reference task, where the key opens the door.
    """

    def __init__(self, door_opens_on_pickup: bool = False) -> None:
        self.door_opens_on_pickup = door_opens_on_pickup
        self._plan: list[tuple[Node, int]] = []
        self._layout: tuple | None = None

    @classmethod
    def for_env(cls, env_id: str) -> AStarExpert:
        """The expert for the task of a registered Key-Door id; ValueError for another id."""
        from bcgail.envs.keydoor.env import keydoor_kwargs

        kwargs = keydoor_kwargs(env_id)
        if kwargs is None:
            raise ValueError(f"{env_id} is not a Key-Door id")
        return cls(bool(kwargs["door_opens_on_pickup"]))

    def __call__(self, obs: np.ndarray) -> int:
        """The next action of an optimal plan from ``obs``."""
        problem = GridProblem.from_obs(obs, self.door_opens_on_pickup)
        layout = (problem.walls, problem.door, problem.goal)
        # The layout part holds the door's cell, not its state: a door opened by the plan
        # (toggle, or the pickup in the reference task) is what the plan expects.
        if not self._plan or self._plan[0][0] != problem.start or layout != self._layout:
            self._plan, self._layout = plan(problem), layout
        _, action = self._plan.pop(0)
        return int(action)
