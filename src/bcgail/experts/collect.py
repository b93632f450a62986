"""Rolling a trained agent out into a :class:`Demonstrations` file."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from bcgail.data.demonstrations import Demonstrations, describe_space
from bcgail.envs import make_env
from bcgail.errors import UserError
from bcgail.evaluation import agent_actor, random_returns, run_episodes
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


def record_demos(env_id: str, act: Callable[[np.ndarray], Any], episodes: int, seed: int,
                 source: dict[str, Any], random_episodes: int = 20) -> Demonstrations:
    """Play ``episodes`` episodes of ``act(obs) -> action`` on ``env_id`` and record them.

    Episode ``k`` resets with seed ``seed + k``. Actions are stored as executed. The
    metadata carries the mean and std return of these episodes (the expert anchor) and of
    ``random_episodes`` episodes of a uniform-random policy (the random anchor).
    """
    if episodes < 1 or random_episodes < 1:
        raise UserError("--episodes and --random-episodes must be positive")
    env = make_env(env_id)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    obs_rows: list[np.ndarray] = []
    act_rows: list[Any] = []

    def record(obs: np.ndarray, action: Any) -> None:
        obs_rows.append(np.asarray(obs, dtype=np.float32))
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
    env.close()
    rand = random_returns(env_id, random_episodes)
    meta["random_return"] = {"mean": rand.mean, "std": rand.std, "episodes": random_episodes}
    actions = np.asarray(act_rows, dtype=np.int64 if discrete else np.float32)
    return Demonstrations(np.stack(obs_rows), actions, np.asarray(result.lengths, np.int64),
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
    return record_demos(env_id, act, episodes, seed,
                        {"kind": "bcgail-expert", "deterministic": deterministic,
                         **(source or {})}, random_episodes)
