"""Demonstrations from other tools: a local Minari dataset, an imitation-library trajectory
dataset, and a Stable-Baselines3 expert rolled out into our format.

Each import ends in :func:`bcgail.data.demonstrations.validate` and
:func:`check_fits_env`, so imported data is held to the same rules as our own files.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np

from bcgail.data.demonstrations import (Demonstrations, check_fits_env, describe_space,
                                        validate)
from bcgail.envs import make_env
from bcgail.errors import UserError, install_hint
from bcgail.evaluation import random_returns


def _require(module: str, extra: str) -> ModuleType:
    try:
        return importlib.import_module(module)
    except ImportError:
        raise UserError(f"this importer needs the `{module}` package; install it with "
                        f"{install_hint(extra)}") from None


def from_episodes(episodes: list[dict[str, np.ndarray]], env_id: str, source: dict[str, Any],
                  random_episodes: int = 20) -> Demonstrations:
    """Build validated demonstrations from per-episode arrays.

    Each episode has ``observations`` (``T + 1`` rows: the last state is dropped, as our
    format pairs every state with the action taken in it), ``actions`` (``T`` rows),
    ``rewards`` (``T``, or None when the source has none) and ``terminated`` (bool).
    """
    if not episodes:
        raise UserError(f"{source.get('path', 'the source')} holds no episodes")
    env = make_env(env_id)
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    obs, acts, lengths, returns, terminated = [], [], [], [], []
    have_rewards = all(ep["rewards"] is not None for ep in episodes)
    for i, ep in enumerate(episodes):
        o, a = np.asarray(ep["observations"]), np.asarray(ep["actions"])
        if len(o) != len(a) + 1 or len(a) == 0:
            raise UserError(f"episode {i} has {len(o)} observations for {len(a)} actions; "
                            "expected one more observation than actions (and at least one)")
        want_act = () if discrete else env.action_space.shape
        if o.shape[1:] != env.observation_space.shape or a.reshape(len(a), -1).shape[1:] != \
                (int(np.prod(want_act)),):
            raise UserError(f"episode {i} has observations {o.shape[1:]} and actions "
                            f"{a.shape[1:]}, which do not fit {env_id} "
                            f"({env.observation_space.shape}, {env.action_space}); pass the "
                            "--env the data was recorded on")
        obs.append(o[:-1].astype(np.float32))
        acts.append(a.astype(np.int64).reshape(len(a)) if discrete else
                    a.astype(np.float32).reshape(len(a), *want_act))
        lengths.append(len(a))
        returns.append(float(np.sum(ep["rewards"])) if have_rewards else 0.0)
        terminated.append(bool(ep["terminated"]))
    meta: dict[str, Any] = {
        "format": "bcgail.demos", "version": 1, "env_id": env_id,
        "observation_space": describe_space(env.observation_space),
        "action_space": describe_space(env.action_space), "source": source}
    if have_rewards:
        meta["expert_return"] = {"mean": float(np.mean(returns)), "std": float(np.std(returns)),
                                 "episodes": len(returns)}
        rand = random_returns(env_id, random_episodes)
        meta["random_return"] = {"mean": rand.mean, "std": rand.std, "episodes": random_episodes}
    demos = Demonstrations(np.concatenate(obs), np.concatenate(acts),
                           np.asarray(lengths, np.int64), np.asarray(returns, np.float64),
                           np.asarray(terminated, bool), meta)
    validate(demos, str(source.get("path", "import")))
    check_fits_env(demos, env_id, env.observation_space, env.action_space)
    env.close()
    return demos


def from_minari(source: str, env_id: str | None = None, random_episodes: int = 20
                ) -> Demonstrations:
    """A local Minari dataset, by id (under ``MINARI_DATASETS_PATH`` or ``~/.minari``) or by
    the path of its folder. Nothing is downloaded. ``env_id`` defaults to the dataset's."""
    minari = _require("minari", "minari")
    path = Path(source)
    try:
        if path.is_dir():
            data = path / "data" if (path / "data").is_dir() else path
            dataset = minari.MinariDataset(data)
        else:
            dataset = minari.load_dataset(source, download=False)
        spec = dataset.env_spec
        env_id = env_id or (spec.id if spec is not None else None)
        raw = [{"observations": ep.observations, "actions": ep.actions,
                "rewards": ep.rewards, "terminated": bool(np.asarray(ep.terminations)[-1])}
               for ep in dataset.iterate_episodes()]
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - minari raises many types for bad data
        raise UserError(f"cannot read Minari dataset {source!r} ({type(exc).__name__}: "
                        f"{exc}); pass a local dataset id or folder") from None
    if env_id is None:
        raise UserError(f"Minari dataset {source!r} names no environment; pass --env")
    if any(not isinstance(ep["observations"], np.ndarray) for ep in raw):
        raise UserError(f"Minari dataset {source!r} has dict or tuple observations; only "
                        "flat Box observations are supported")
    return from_episodes(raw, env_id, {"kind": "minari", "path": str(source)}, random_episodes)


def from_imitation(path: str, env_id: str, random_episodes: int = 20) -> Demonstrations:
    """Trajectories saved by the imitation library (``imitation.data.serialize.save``: a
    HuggingFace ``datasets`` folder with one row per trajectory, columns ``obs`` (T + 1),
    ``acts`` (T), ``terminal``, optionally ``rews``; ``infos`` are jsonpickle strings and are
    never decoded, since decoding them could run code). Old pickle files are refused."""
    p = Path(path)
    if p.is_file():
        raise UserError(f"{path} is a file; imitation's pickled trajectory files can run code "
                        "when loaded and are not read. Re-save them with imitation >= 1.0 "
                        "(imitation.data.serialize.save) and pass that folder")
    if not p.is_dir():
        raise UserError(f"{path} does not exist; pass the folder written by "
                        "imitation.data.serialize.save")
    datasets = _require("datasets", "imitation")
    try:
        table = datasets.load_from_disk(str(p))
        columns = set(table.column_names)
        missing = {"obs", "acts", "terminal"} - columns
        if missing:
            raise UserError(f"{path} has no columns {sorted(missing)}; is it an imitation "
                            "trajectory dataset?")
        table = table.select_columns([c for c in ("obs", "acts", "terminal", "rews")
                                      if c in columns]).with_format("numpy")
        raw = [{"observations": np.stack(row["obs"]) if row["obs"].dtype == object
                else row["obs"],
                "actions": np.stack(row["acts"]) if row["acts"].dtype == object else row["acts"],
                "rewards": row["rews"] if "rews" in columns else None,
                "terminated": bool(row["terminal"])} for row in table]
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - datasets raises many types for bad folders
        raise UserError(f"cannot read imitation trajectories {path} ({type(exc).__name__}: "
                        f"{exc}); pass a folder written by imitation.data.serialize.save"
                        ) from None
    return from_episodes(raw, env_id, {"kind": "imitation", "path": str(path)}, random_episodes)


SB3_ALGOS = ("PPO", "SAC", "A2C", "TD3", "DDPG", "DQN")


def sb3_actor(path: str, algo: str, env: gym.Env, deterministic: bool = True
              ):  # type: ignore[no-untyped-def]
    """``act(obs)`` from a Stable-Baselines3 ``.zip``.

    SB3 stores parts of a model with cloudpickle, so loading a zip runs code from it:
    import only files you trust. (Our own files never do this.)
    """
    if algo not in SB3_ALGOS:
        raise UserError(f"unknown --algo {algo!r} for --sb3; choose one of {', '.join(SB3_ALGOS)}")
    if not Path(path).is_file():
        raise UserError(f"--sb3 {path} is not a file; pass a model saved by model.save()")
    sb3 = _require("stable_baselines3", "sb3")
    try:
        model = getattr(sb3, algo).load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - any corrupt zip ends here
        raise UserError(f"cannot load {path} as an SB3 {algo} model ({type(exc).__name__}: "
                        f"{exc}); check --algo and the file") from None
    if model.observation_space.shape != env.observation_space.shape:
        raise UserError(f"the SB3 model observes {model.observation_space} but the env gives "
                        f"{env.observation_space}; pass the env it was trained on")

    def act(obs: np.ndarray) -> Any:
        action, _ = model.predict(obs, deterministic=deterministic)
        if isinstance(env.action_space, gym.spaces.Discrete):
            return int(action)
        return np.clip(action, env.action_space.low, env.action_space.high).astype(np.float32)

    return act
