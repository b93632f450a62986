"""Rolling a trained agent out into a :class:`Demonstrations` file."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from bcgail.data.demonstrations import Demonstrations, describe_space, stack_frames
from bcgail.envs import make_env
from bcgail.errors import UserError
from bcgail.evaluation import agent_actor, gaussian_random_returns, random_returns, run_episodes
from bcgail.nets.agent import Agent


def load_expert(expert_dir: str | Path) -> tuple[Agent, dict[str, Any]]:
    """The agent and config of a run directory (``bcgail expert train`` or ``train``)."""
    expert_dir = Path(expert_dir)
    if not expert_dir.is_dir():
        raise UserError(f"{expert_dir} is not a directory; pass the --out of "
                        "`bcgail expert train` or `bcgail train`")
    config_path = expert_dir / "config.json"
    try:
        config = json.loads(config_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"cannot read {config_path} ({exc}); pass a directory written by "
                        "`bcgail expert train` or `bcgail train`") from None
    return Agent.load(expert_dir / "policy.pt"), config


def record_demos(env_id: str, act: Callable[[np.ndarray], Any] | None, episodes: int,
                 seed: int, source: dict[str, Any], random_episodes: int = 20,
                 bind: Callable[[gym.Env], Callable[[np.ndarray], Any]] | None = None
                 ) -> Demonstrations:
    """Play ``episodes`` episodes of ``act(obs) -> action`` on ``env_id`` and record them.

    A scripted expert that reads the env's state passes ``bind(env) -> act`` instead of
    ``act``. On frame-stacked pixel envs (uint8 ``(k, H, W)`` observations) only each
    observation's newest frame is kept while recording, and the stacks are rebuilt at the
    end (metadata ``frame_stack``; see :mod:`bcgail.data.demonstrations`).

    Episode ``k`` resets with seed ``seed + k``. Actions are stored as executed. The
    metadata carries the mean and std return of these episodes (the expert anchor), of
    ``random_episodes`` episodes of a uniform-random policy (the random anchor of our
    normalised score) and as many of the untrained Gaussian policy (the random anchor of
    the paper's Table 1, ``random_gaussian_return``).
    """
    if episodes < 1 or random_episodes < 1:
        raise UserError("--episodes and --random-episodes must be positive")
    demos = record_episodes(env_id, act, episodes, seed, source, bind)
    rand = random_returns(env_id, random_episodes)
    meta = {**demos.metadata,
            "random_return": {"mean": rand.mean, "std": rand.std, "episodes": random_episodes}}
    # The untrained policy of pixel envs is the (small) CNN agent's.
    gauss = gaussian_random_returns(env_id, random_episodes)
    meta["random_gaussian_return"] = {"mean": gauss.mean, "std": gauss.std,
                                      "episodes": random_episodes}
    return dataclasses.replace(demos, metadata=meta)


def record_episodes(env_id: str, act: Callable[[np.ndarray], Any] | None, episodes: int,
                    seed: int, source: dict[str, Any],
                    bind: Callable[[gym.Env], Callable[[np.ndarray], Any]] | None = None
                    ) -> Demonstrations:
    """The expert's episodes alone, as :func:`record_demos` records them, without the random
    anchors (whose episodes take about as long again on a pixel env); episode ``k`` resets
    with seed ``seed + k``."""
    if episodes < 1:
        raise UserError("--episodes must be positive")
    env = make_env(env_id)
    if bind is not None:
        act = bind(env)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    space = env.observation_space
    stack = (space.shape[0] if isinstance(space, gym.spaces.Box) and space.dtype == np.uint8
             and len(space.shape) == 3 else None)
    obs_rows: list[np.ndarray] = []
    act_rows: list[Any] = []

    def record(obs: np.ndarray, action: Any) -> None:
        # A frame stack repeats each frame k times: keep the newest frame only.
        obs_rows.append(np.array(obs[-1]) if stack else np.asarray(obs, dtype=np.float32))
        act_rows.append(int(action) if discrete else
                        np.asarray(action, np.float32).reshape(env.action_space.shape))

    result, terminated = run_episodes(env, act, episodes, seed, record)
    meta = {
        "env_id": env_id,
        "observation_space": describe_space(env.observation_space),
        "action_space": describe_space(env.action_space),
        "source": {"seed": seed, **source},
        "expert_return": {"mean": result.mean, "std": result.std, "episodes": episodes},
    }
    if stack:
        meta["frame_stack"] = int(stack)
    env.close()
    actions = np.asarray(act_rows, dtype=np.int64 if discrete else np.float32)
    lengths = np.asarray(result.lengths, np.int64)
    observations = (stack_frames(np.stack(obs_rows), lengths, stack) if stack
                    else np.stack(obs_rows))
    return Demonstrations(observations, actions, lengths,
                          np.asarray(result.returns, np.float64),
                          np.asarray(terminated, bool), meta)


def collect_demos(agent: Agent, env_id: str, episodes: int, seed: int = 0,
                  deterministic: bool = True, random_episodes: int = 20,
                  source: dict[str, Any] | None = None) -> Demonstrations:
    """Roll one of our agents out for ``episodes`` whole episodes (mean actions by default,
    the usual choice for demonstrations)."""
    env = make_env(env_id)
    if agent.obs_shape != tuple(env.observation_space.shape):
        raise UserError(f"the expert observes shape {agent.obs_shape} but {env_id} gives "
                        f"{env.observation_space.shape}; pass the env the expert was trained on")
    act = agent_actor(agent, env, np.random.default_rng(seed), deterministic)
    demos = record_demos(env_id, act, episodes, seed,
                         {"kind": "bcgail-expert", "deterministic": deterministic,
                          **(source or {})}, random_episodes)
    return with_sampled_expert_anchor(demos, agent, episodes) if deterministic else demos


def with_sampled_expert_anchor(demos: Demonstrations, agent: Agent,
                               episodes: int | None = None) -> Demonstrations:
    """``demos`` recorded with mean actions, with the expert's return under sampled actions
    added to the metadata (``expert_return_sampled``: the same starts, episode ``k`` seeded
    ``seed + k``) and nothing else changed.

    The paper's expert row is the return of its demonstrations, which the authors most
    likely recorded with sampled actions, and its imitators are scored with sampled
    actions: against that anchor, ours are scored the same way.
    """
    meta = demos.metadata
    env_id, seed = meta["env_id"], int(meta.get("source", {}).get("seed", 0))
    episodes = demos.n_episodes if episodes is None else episodes
    env = make_env(env_id)
    act = agent_actor(agent, env, np.random.default_rng(seed), False)
    result, _ = run_episodes(env, act, episodes, seed)
    env.close()
    return dataclasses.replace(demos, metadata={**meta, "expert_return_sampled": {
        "mean": result.mean, "std": result.std, "episodes": episodes}})


def with_gaussian_anchor(demos: Demonstrations, episodes: int = 20) -> Demonstrations:
    """``demos`` with the untrained-policy anchor (``random_gaussian_return``) added to its
    metadata and nothing else changed, for files recorded before that anchor existed."""
    gauss = gaussian_random_returns(demos.metadata["env_id"], episodes)
    meta = {**demos.metadata, "random_gaussian_return": {
        "mean": gauss.mean, "std": gauss.std, "episodes": episodes}}
    return dataclasses.replace(demos, metadata=meta)
