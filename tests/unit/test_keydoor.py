"""The Key-Door grid world: dynamics, the batched env, gymnasium conformance, the A* expert."""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import bcgail.envs  # noqa: F401 - registers the ids
from bcgail.envs import make_vec_env
from bcgail.envs.keydoor.env import (AGENT, AGENT_ON_KEY, AGENT_WITH_KEY, DOOR_LOCKED, DOOR_OPEN,
                                 DOWN, GOAL, KEY, PICKUP, RIGHT, TOGGLE, UP, WALL,
                                 KeyDoorState, KeyDoorVectorEnv, max_steps_for, render,
                                 sample_episode, transition)
from bcgail.envs.keydoor.astar import AStarExpert


def hand_grid() -> KeyDoorState:
    """A 6x6 grid, vertical wall at column 3, door at row 2; agent (0, 0), key (0, 1),
    goal (5, 5)."""
    s = KeyDoorState.empty(1, 6)
    s.layout[0, :, 3] = WALL
    s.layout[0, 2, 3] = DOOR_LOCKED
    s.agent[0], s.key[0], s.goal[0], s.door[0] = (0, 0), (0, 1), (5, 5), (2, 3)
    return s


def test_hand_played_episode() -> None:
    s = hand_grid()
    assert render(s)[0, 0, 0] == AGENT and render(s)[0, 0, 1] == KEY
    transition(s, np.array([UP]))  # into the edge: nothing happens
    assert tuple(s.agent[0]) == (0, 0)
    transition(s, np.array([PICKUP]))  # not on the key
    assert not s.has_key[0]
    transition(s, np.array([RIGHT]))
    assert render(s)[0, 0, 1] == AGENT_ON_KEY
    transition(s, np.array([PICKUP]))
    assert s.has_key[0] and render(s)[0, 0, 1] == AGENT_WITH_KEY and (render(s) == KEY).sum() == 0
    for a in (DOWN, DOWN, RIGHT):
        transition(s, np.array([a]))
    assert tuple(s.agent[0]) == (2, 2)
    transition(s, np.array([RIGHT]))  # the door is locked
    assert tuple(s.agent[0]) == (2, 2)
    transition(s, np.array([TOGGLE]))
    assert s.layout[0, 2, 3] == DOOR_OPEN
    reached = False
    for a in (RIGHT, RIGHT, RIGHT, DOWN, DOWN, DOWN):
        reached = bool(transition(s, np.array([a]))[0])
    assert reached and tuple(s.agent[0]) == (5, 5)


def test_toggle_needs_the_key_and_adjacency() -> None:
    s = hand_grid()
    s.agent[0] = (2, 2)
    transition(s, np.array([TOGGLE]))
    assert s.layout[0, 2, 3] == DOOR_LOCKED  # no key
    s.has_key[0], s.key[0] = True, (-1, -1)
    s.agent[0] = (1, 1)
    transition(s, np.array([TOGGLE]))
    assert s.layout[0, 2, 3] == DOOR_LOCKED  # not next to the door


@pytest.mark.parametrize("size", [6, 8, 12])
def test_random_episodes_are_well_formed(size: int) -> None:
    s = KeyDoorState.empty(1, size)
    rng = np.random.default_rng(size)
    for _ in range(200):
        sample_episode(s, 0, rng)
        obs = render(s)[0]
        assert (obs == GOAL).sum() == 1 and (obs == KEY).sum() == 1
        assert (obs == AGENT).sum() == 1 and (obs == DOOR_LOCKED).sum() == 1
        assert (obs == WALL).sum() == size - 1
        # The wall is one full row or column, rooms at least two cells wide.
        rows, cols = np.nonzero((obs == WALL) | (obs == DOOR_LOCKED))
        line = cols if len(set(cols)) == 1 else rows
        assert len(set(line)) == 1 and 2 <= line[0] <= size - 3
        # Agent and key share a room, the goal is in the other.
        axis = 1 if len(set(cols)) == 1 else 0
        side = [np.sign(p[axis] - line[0]) for p in (s.agent[0], s.key[0], s.goal[0])]
        assert side[0] == side[1] == -side[2] != 0


def test_single_env_passes_gymnasium_check_env() -> None:
    for env_id in ("KeyDoor-8x8-v0", "KeyDoor-10x10-v0", "KeyDoor-12x12-v0"):
        check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    env = gym.make("KeyDoor-v0", size=7)
    assert env.observation_space.shape == (7, 7)
    with pytest.raises(ValueError, match=">= 6"):
        gym.make("KeyDoor-v0", size=5)


def _step_beside_singles(vec: KeyDoorVectorEnv, singles: list, expert: list, seed: int,
                         steps: int, rng: np.random.Generator) -> dict[str, int]:
    """Step ``vec`` and the single envs alike (the first two by ``expert``, the others at
    random), checking rewards, ends, final observations and resets; count the ends."""
    n = len(singles)
    obs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(env.reset(seed=seed + i)[0], obs[i])
    ended = {"terminated": 0, "truncated": 0, "solved_by_expert": 0}
    for _ in range(steps):
        # Experts in some envs (episodes that succeed), random actions in others (time-outs).
        act = np.array([expert[i](obs[i]) if i < 2 else rng.integers(6) for i in range(n)])
        obs, rew, term, trunc, info = vec.step(act)
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(int(act[i]))
            assert (r, te, tr) == (rew[i], term[i], trunc[i])
            if te or tr:
                np.testing.assert_array_equal(info["final_obs"][i], o)
                o, _ = env.reset()
            np.testing.assert_array_equal(o, obs[i])
        ended["terminated"] += int(term.sum())
        ended["truncated"] += int(trunc.sum())
        ended["solved_by_expert"] += int(term[:2].sum())
    return ended


def test_vector_env_matches_single_envs_and_auto_resets() -> None:
    n, size = 5, 6
    assert isinstance(make_vec_env("KeyDoor-12x12-v0", n, seed=0), KeyDoorVectorEnv)
    vec = KeyDoorVectorEnv(n, size)
    singles = [gym.make("KeyDoor-v0", size=size).unwrapped for _ in range(n)]
    ended = _step_beside_singles(vec, singles, [AStarExpert() for _ in range(n)], 3, 300,
                                 np.random.default_rng(0))
    assert ended["terminated"] > 10 and ended["truncated"] > 3
    assert max_steps_for(size) == 48


@pytest.mark.parametrize("size", [6, 8, 10, 12])
def test_astar_solves_every_episode(size: int) -> None:
    env = gym.make("KeyDoor-v0", size=size)
    expert = AStarExpert()
    for ep in range(300):
        obs, _ = env.reset(seed=ep)
        for _ in range(max_steps_for(size)):
            obs, reward, terminated, truncated, _ = env.step(expert(obs))
            if terminated or truncated:
                break
        assert terminated and reward == 1.0, f"episode {ep} not solved"


def bfs_length(state: KeyDoorState, door_opens_on_pickup: bool = False) -> int:
    """Shortest number of actions to the goal, by breadth-first search that uses the env's
    own transition function as the model (independent of the planner's)."""
    def key(s: KeyDoorState) -> tuple:
        return (tuple(s.agent[0]), bool(s.has_key[0]), int(s.layout[0][tuple(s.door[0])]))

    seen = {key(state)}
    queue = deque([(state, 0)])
    while queue:
        s, depth = queue.popleft()
        for a in range(6):
            nxt = s.copy()
            if transition(nxt, np.array([a]), door_opens_on_pickup)[0]:
                return depth + 1
            k = key(nxt)
            if k not in seen:
                seen.add(k)
                queue.append((nxt, depth + 1))
    raise AssertionError("unsolvable")


@pytest.mark.parametrize("size", [6, 7])
def test_astar_paths_are_as_short_as_brute_force_bfs(size: int) -> None:
    env = gym.make("KeyDoor-v0", size=size).unwrapped
    for ep in range(60):
        obs, _ = env.reset(seed=1000 + ep)
        shortest = bfs_length(env.state.copy())
        expert, steps, terminated = AStarExpert(), 0, False
        while not terminated:
            obs, _, terminated, truncated, _ = env.step(expert(obs))
            steps += 1
            assert not truncated
        assert steps == shortest


def test_door_opens_on_pickup_needs_no_toggle() -> None:
    s = hand_grid()
    transition(s, np.array([RIGHT]), door_opens_on_pickup=True)
    assert s.layout[0, 2, 3] == DOOR_LOCKED  # standing on the key is not enough
    transition(s, np.array([PICKUP]), door_opens_on_pickup=True)
    assert s.has_key[0] and s.layout[0, 2, 3] == DOOR_OPEN and render(s)[0, 2, 3] == DOOR_OPEN
    reached = False
    for a in (DOWN, DOWN, RIGHT, RIGHT, RIGHT, RIGHT, DOWN, DOWN, DOWN):
        reached = bool(transition(s, np.array([a]), door_opens_on_pickup=True)[0])
    assert reached and tuple(s.agent[0]) == (5, 5)
    # Our task keeps the door locked after the pickup.
    s = hand_grid()
    for a in (RIGHT, PICKUP):
        transition(s, np.array([a]))
    assert s.has_key[0] and s.layout[0, 2, 3] == DOOR_LOCKED


def test_reference_ids_and_step_limit_options() -> None:
    from bcgail.config import TrainConfig
    from bcgail.envs.keydoor.env import keydoor_kwargs, keydoor_size

    assert KeyDoorVectorEnv(2, 8).max_steps == 64 and max_steps_for(8, 10) == 80
    assert KeyDoorVectorEnv(2, 8, max_steps_factor=10).max_steps == 80
    assert gym.make("KeyDoor-v0", size=12, max_steps_factor=10).unwrapped.max_steps == 120
    assert keydoor_kwargs("KeyDoorRef-12x12-v0") == {
        "size": 12, "door_opens_on_pickup": True, "max_steps_factor": 10}
    assert keydoor_kwargs("KeyDoor-8x8-v0") == {
        "size": 8, "door_opens_on_pickup": False, "max_steps_factor": 8}
    assert keydoor_kwargs("Hopper-v5") is None and keydoor_size("KeyDoorRef-10x10-v0") == 10
    vec = make_vec_env("KeyDoorRef-8x8-v0", 3, seed=0)
    assert isinstance(vec, KeyDoorVectorEnv)
    assert vec.door_opens_on_pickup and vec.max_steps == 80
    # The grid's defaults apply to the reference ids too.
    config = TrainConfig.for_env("KeyDoorRef-8x8-v0", algo="gail")
    assert config.encoder == "ego-mlp" and config.critic == "logd"
    assert config.disc_action_input == "head"
    # A do-nothing action (pick up, off the key) runs into the limit at exactly 10 N.
    env = gym.make("KeyDoorRef-8x8-v0")
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(PICKUP if steps else UP)
        steps += 1
        assert not terminated
    assert steps == 80
    for bad in ({"max_steps_factor": 0}, {"max_steps_factor": 2.5},
                {"max_steps": 50, "max_steps_factor": 10}):
        with pytest.raises(ValueError, match="max_steps"):
            KeyDoorVectorEnv(1, 8, **bad)


def test_reference_vector_env_matches_single_envs() -> None:
    n = 4
    vec = make_vec_env("KeyDoorRef-8x8-v0", n, seed=0)
    singles = [gym.make("KeyDoorRef-8x8-v0").unwrapped for _ in range(n)]
    expert = [AStarExpert(door_opens_on_pickup=True) for _ in range(n)]
    ended = _step_beside_singles(vec, singles, expert, 5, 200, np.random.default_rng(1))
    assert ended["solved_by_expert"] > 5


@pytest.mark.parametrize("size", [6, 8, 10, 12])
def test_astar_solves_the_reference_task_without_toggling(size: int) -> None:
    env = gym.make("KeyDoor-v0", size=size, door_opens_on_pickup=True, max_steps_factor=10)
    expert = AStarExpert(door_opens_on_pickup=True)
    for ep in range(150):
        obs, _ = env.reset(seed=ep)
        actions = []
        for _ in range(max_steps_for(size, 10)):
            actions.append(expert(obs))
            obs, reward, terminated, truncated, _ = env.step(actions[-1])
            if terminated or truncated:
                break
        assert terminated and reward == 1.0, f"episode {ep} not solved"
        assert TOGGLE not in actions and actions.count(PICKUP) == 1


@pytest.mark.parametrize("size", [6, 7])
def test_astar_reference_paths_are_as_short_as_brute_force_bfs(size: int) -> None:
    env = gym.make("KeyDoor-v0", size=size, door_opens_on_pickup=True).unwrapped
    saved = 0
    for ep in range(60):
        obs, _ = env.reset(seed=2000 + ep)
        shortest = bfs_length(env.state.copy(), door_opens_on_pickup=True)
        # One action fewer than our task's shortest path: no toggle.
        saved += bfs_length(env.state.copy()) - shortest
        expert, steps, terminated = AStarExpert.for_env("KeyDoorRef-8x8-v0"), 0, False
        while not terminated:
            obs, _, terminated, truncated, _ = env.step(expert(obs))
            steps += 1
            assert not truncated
        assert steps == shortest
    assert saved >= 60
