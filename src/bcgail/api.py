"""The Python API: train, load, evaluate and run experiments from your own code.

The CLI is built on the same functions (``bcgail train`` calls :mod:`bcgail.pipeline.training`
through the same ``prepare`` and ``run`` that :func:`train` calls). Bad arguments raise
:class:`bcgail.UserError` (a ``ValueError``) with the message the CLI prints after
``error:``, and a wrong argument type raises ``TypeError`` naming what is accepted.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from bcgail.config import TrainConfig
from bcgail.data.demonstrations import Demonstrations
from bcgail.errors import UserError
from bcgail.evaluation import EvalResult

# What ``train(env=...)`` takes.
EnvLike = str | Callable[[], gym.Env] | gym.vector.VectorEnv
# What ``train(demos=...)`` takes: a file, demonstrations, or arrays by name.
DemosLike = str | Path | Demonstrations | Mapping[str, Any]


@runtime_checkable
class Callback(Protocol):
    """What :func:`train` calls while it runs; define any of the methods (a plain
    function passed as a callback is called as ``on_iteration``)."""

    def on_iteration(self, row: dict[str, Any]) -> None:
        """One iteration's (or supervised BC epoch's) metrics, as in ``metrics.csv``."""

    def on_evaluation(self, row: dict[str, Any]) -> None:
        """An evaluation during training (``eval_every``): iteration, env_steps and
        ``eval_return``, ``eval_return_std`` (and ``eval_score`` with anchors)."""


@dataclass
class Run:
    """A training run's directory and what it produced.

    ``final`` is ``final.json`` (the final evaluation: ``return_mean``, ``returns``,
    ``normalized_score`` where the demos carry anchors, ``steps_per_s``...); ``metrics``
    the rows of ``metrics.csv`` with numbers as floats (empty cells as None);
    ``evaluations`` the rows that carry an evaluation during training.
    """

    directory: Path
    config: TrainConfig
    final: dict[str, Any]
    metrics: list[dict[str, float | None]] = field(default_factory=list)
    net: Callable[[int, int], Any] | None = None

    @property
    def evaluations(self) -> list[dict[str, float | None]]:
        """The metrics rows with an ``eval_return`` (``eval_every``)."""
        return [r for r in self.metrics if r.get("eval_return") is not None]

    @property
    def policy(self) -> Policy:
        """The trained policy (``policy.pt``)."""
        return load_policy(self.directory, net=self.net)

    @property
    def best_policy(self) -> Policy | None:
        """The best policy of the evaluations during training, or None without them."""
        path = self.directory / "policy_best.pt"
        return load_policy(self.directory, net=self.net, file=path.name) if path.is_file() \
            else None

    @classmethod
    def load(cls, directory: str | Path, net: Callable[[int, int], Any] | None = None) -> Run:
        """A finished run from its directory (the ``--out`` of ``bcgail train``)."""
        from bcgail.metrics import has_table, read_metrics
        from bcgail.overrides import PROVENANCE_KEY

        directory = Path(directory)
        final_path = directory / "final.json"
        if not final_path.is_file():
            raise UserError(f"{directory} holds no finished run (no final.json); pass the "
                            "--out of a finished `bcgail train`")
        config = json.loads((directory / "config.json").read_text())
        config.pop(PROVENANCE_KEY, None)
        rows = read_metrics(directory / "metrics.csv") if has_table(directory / "metrics.csv") \
            else []
        return cls(directory, TrainConfig.from_dict(config), json.loads(final_path.read_text()),
                   [{k: _number(v) for k, v in row.items()} for row in rows], net)


def _number(text: str) -> float | None:
    if text in ("", None):
        return None
    try:
        return float(text)
    except ValueError:
        return None


class Policy:
    """A trained policy that acts the way Stable-Baselines3's ``predict`` does.

    ``predict(obs)`` takes one observation or a batch of them (raw, as the env gives
    them: the run's observation filter is applied here) and returns ``(actions, None)``;
    Box actions are clipped to the env's bounds, as the training envs received them.
    """

    def __init__(self, agent: Any, config: dict[str, Any] | None = None) -> None:
        self.agent, self.config = agent, dict(config or {})
        self._snapshot = agent.policy.snapshot()
        self._rng = np.random.default_rng(0)

    @property
    def observation_shape(self) -> tuple[int, ...]:
        """The shape of one observation."""
        return tuple(self.agent.obs_shape)

    @property
    def module(self) -> Any:
        """The underlying ``torch.nn.Module`` (an :class:`bcgail.nets.policy.ActorCritic`)."""
        return self.agent.policy

    def seed(self, seed: int) -> None:
        """Seed the sampling of actions (``deterministic=False``)."""
        self._rng = np.random.default_rng(seed)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, None]:
        """Actions for ``observation`` (one, or a batch along the first axis) and None
        (no recurrent state), as ``stable_baselines3``'s ``predict``; ``deterministic``:
        the mean (Box) or most likely (Discrete) action instead of a sample."""
        obs = np.asarray(observation)
        shape = self.observation_shape
        single = obs.shape == shape
        if not single and obs.shape[1:] != shape:
            raise UserError(f"predict: observations of shape {obs.shape} fit neither one "
                            f"observation {shape} nor a batch (N, *{shape})")
        batch = obs[None] if single else obs
        action, _ = self._snapshot.act(self.agent.normalize_flat(batch), self._rng,
                                       deterministic)
        if not self._snapshot.discrete and self.agent.action_bounds is not None:
            low, high = self.agent.action_bounds
            action = np.clip(action, low, high).astype(np.float32)
        return (action[0] if single else action), None

    def __call__(self, observation: Any) -> Any:
        """One action for one observation (sampled): ``act(obs)`` for a gymnasium loop."""
        action, _ = self.predict(observation)
        return int(action) if self._snapshot.discrete else action


def load_policy(run_dir: str | Path, net: Callable[[int, int], Any] | None = None,
                file: str = "policy.pt") -> Policy:
    """The policy of a run or expert directory (``policy.pt``; ``file="policy_best.pt"``
    for the best of the evaluations during training). ``net``: the factory a custom
    network was trained with."""
    from bcgail.nets.agent import Agent

    if not isinstance(run_dir, (str, Path)):
        raise TypeError(f"load_policy takes a run directory (str or Path), not "
                        f"{type(run_dir).__name__}")
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} is not a directory; pass the --out of `bcgail train`")
    config_path = run_dir / "config.json"
    config = json.loads(config_path.read_text()) if config_path.is_file() else {}
    agent = Agent.load(run_dir / file, net=net)
    if agent.action_bounds is None and not agent.policy.discrete and config.get("env"):
        # A policy saved before the bounds were recorded: its env has them.
        from bcgail.envs import make_env

        env = make_env(config["env"])
        agent.action_bounds = (np.asarray(env.action_space.low, np.float32),
                               np.asarray(env.action_space.high, np.float32))
        env.close()
    return Policy(agent, config)


def evaluate(policy: Policy | Any, env: str | Callable[[], gym.Env] | gym.Env,
             episodes: int = 20, seed: int = 10_000, deterministic: bool = False
             ) -> EvalResult:
    """Play ``episodes`` whole episodes of ``policy`` (a :class:`Policy`, or any object
    with SB3's ``predict``) in ``env`` (an id, a factory or an env instance); episode
    ``k`` resets with seed ``seed + k``. Returns their returns and lengths."""
    from bcgail.envs import make_env
    from bcgail.evaluation import run_episodes

    if not hasattr(policy, "predict"):
        raise TypeError(f"evaluate takes a bcgail.Policy (or an object with predict(obs)), "
                        f"not {type(policy).__name__}")
    if episodes < 1:
        raise UserError(f"episodes must be positive, got {episodes}")
    own = not isinstance(env, gym.Env)
    if isinstance(env, str):
        made = make_env(env)
    elif callable(env) and not isinstance(env, gym.Env):
        made = env()
    elif isinstance(env, gym.Env):
        made = env
    else:
        raise TypeError(f"evaluate's env is an env id, an env factory or a gymnasium.Env, "
                        f"not {type(env).__name__}")
    if isinstance(policy, Policy):
        policy.seed(seed)
    discrete = isinstance(made.action_space, gym.spaces.Discrete)

    def act(obs: np.ndarray) -> Any:
        action, _ = policy.predict(obs, deterministic=deterministic)
        return int(action) if discrete else np.asarray(action, np.float32)

    result, _ = run_episodes(made, act, episodes, seed)
    if own:
        made.close()
    return result


_FACTORY_IDS: dict[int, str] = {}


def _register_factory(factory: Callable[[], gym.Env]) -> str:
    """A gymnasium id for an env factory (registered once per factory object), so that
    everything that makes envs by id makes this one."""
    key = id(factory)
    if key in _FACTORY_IDS:
        return _FACTORY_IDS[key]
    name = re.sub(r"[^A-Za-z0-9_]", "_", getattr(factory, "__name__", "") or "env").strip("_")
    name = name or "env"
    base, k = name, 1
    while f"bcgail-user/{name}-v0" in gym.registry:
        k += 1
        name = f"{base}{k}"
    env_id = f"bcgail-user/{name}-v0"
    gym.register(env_id, entry_point=factory)
    _FACTORY_IDS[key] = env_id
    return env_id


def _env_arguments(env: EnvLike | None) -> tuple[str | None, Any]:
    """(the id the run's config names, the vector env to train in or None)."""
    if env is None or isinstance(env, str):
        return env, None
    if isinstance(env, gym.vector.VectorEnv):
        from gymnasium.vector import AutoresetMode

        fns = getattr(env, "env_fns", None)
        if not fns:
            raise TypeError("a vector env for train() must be a gymnasium SyncVectorEnv or "
                            "AsyncVectorEnv (its env_fns make the evaluation env); or pass "
                            "an env factory")
        if env.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
            raise UserError("the vector env must reset in the step that ends an episode: "
                            "create it with autoreset_mode=gymnasium.vector.AutoresetMode."
                            "SAME_STEP, or pass an env factory")
        return _register_factory(fns[0]), env
    if isinstance(env, gym.Env):
        raise TypeError("train() needs to make fresh envs: pass an env id, a factory (a "
                        "function returning a gymnasium.Env, e.g. lambda: gym.make(...)) or a "
                        f"gymnasium vector env, not a {type(env).__name__} instance")
    if callable(env):
        return _register_factory(env), None
    raise TypeError(f"env is an env id (str), an env factory or a gymnasium vector env, not "
                    f"{type(env).__name__}")


def _demos_argument(demos: DemosLike | None, env_id: str) -> tuple[str | None,
                                                                   Demonstrations | None]:
    """(a demos path for the config, in-memory demos) from what train() was given."""
    if demos is None:
        return None, None
    if isinstance(demos, (str, Path)):
        return str(demos), None
    if isinstance(demos, Mapping):
        allowed = {"observations", "actions", "episode_lengths", "episode_returns",
                   "episode_terminated", "expert_return", "random_return"}
        unknown = sorted(set(demos) - allowed)
        if unknown or not {"observations", "actions"} <= set(demos):
            optional = sorted(allowed - {"observations", "actions"})
            raise TypeError(f"demos arrays are a mapping with observations and actions (and "
                            f"optionally {', '.join(optional)}); got keys {sorted(demos)}")
        demos = Demonstrations.from_arrays(**demos, env_id=env_id)
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos is a file path, a bcgail.Demonstrations or a mapping of "
                        f"arrays, not {type(demos).__name__}")
    if not demos.metadata.get("env_id"):
        demos.metadata["env_id"] = env_id
    return None, demos


def _callbacks(callbacks: Sequence[Any] | Callable[..., Any] | None
               ) -> tuple[list[Callable[[dict[str, Any]], None]],
                          list[Callable[[dict[str, Any]], None]]]:
    if callbacks is None:
        return [], []
    if callable(callbacks) or not isinstance(callbacks, Sequence):
        callbacks = [callbacks]
    on_iteration, on_evaluation = [], []
    for cb in callbacks:
        if hasattr(cb, "on_iteration") or hasattr(cb, "on_evaluation"):
            if hasattr(cb, "on_iteration"):
                on_iteration.append(cb.on_iteration)
            if hasattr(cb, "on_evaluation"):
                on_evaluation.append(cb.on_evaluation)
        elif callable(cb):
            on_iteration.append(cb)
        else:
            raise TypeError(f"a callback is a function of the metrics row or an object with "
                            f"on_iteration / on_evaluation, not {type(cb).__name__}")
    return on_iteration, on_evaluation


def _check_reward_model(model: Any) -> None:
    needed = ("update", "reward", "state_dict", "load_state_dict")
    missing = [m for m in needed if not callable(getattr(model, m, None))]
    if missing:
        raise TypeError(f"reward_model must follow bcgail.RewardModel ({', '.join(needed)}); "
                        f"{type(model).__name__} lacks {', '.join(missing)}")


def train(config: TrainConfig | None = None, *, env: EnvLike | None = None,
          demos: DemosLike | None = None,
          callbacks: Sequence[Any] | Callable[..., Any] | None = None,
          out: str | Path | None = None, reward_model: Any = None,
          net: Callable[[int, int], Any] | None = None, tensorboard: bool = True,
          **settings: Any) -> Run:
    """Train a policy and return its :class:`Run`.

    Args:
        config: the run's settings; None for ``TrainConfig.for_env(env, **settings)``.
        env: an env id (``"Hopper-v5"``, ``"mymodule:MyEnv-v0"``), a factory returning a
            ``gymnasium.Env``, or a gymnasium vector env with same-step auto-reset (its
            ``num_envs`` sets ``n_envs``); default: ``config.env``.
        demos: a demonstrations ``.npz`` path, a :class:`Demonstrations`, or a mapping of
            arrays for :meth:`Demonstrations.from_arrays`; default: ``config.demos`` or the
            demos shipped for the env.
        callbacks: functions of each metrics row, or :class:`Callback` objects.
        out: the run directory (default ``runs/ALGO-ENV-seedS``); a rerun with the same
            config resumes an unfinished run there.
        reward_model: an object of the :class:`bcgail.RewardModel` protocol used in place
            of the method's own (the discriminator for gail and bc-gail).
        net: ``net(in_dim, out_dim) -> nn.Module`` for the policy's and the value's
            networks instead of the MLPs (load the policy with the same factory).
        tensorboard: write TensorBoard events beside ``metrics.csv``.
        settings: with ``config=None``, any :class:`TrainConfig` field (``algo``,
            ``steps``...), on top of the env's defaults.
    """
    from bcgail.pipeline import training

    if config is not None and not isinstance(config, TrainConfig):
        raise TypeError(f"config is a bcgail.TrainConfig, not {type(config).__name__}")
    if config is not None and settings:
        raise TypeError(f"pass settings in the TrainConfig or as keywords, not both "
                        f"({', '.join(sorted(settings))})")
    env_id, vec_env = _env_arguments(env)
    if config is None:
        names = set(TrainConfig.__dataclass_fields__)
        unknown = sorted(set(settings) - names)
        if unknown:
            raise TypeError(f"train() got unknown settings {unknown}; see TrainConfig's fields")
        config = TrainConfig.for_env(env_id or settings.pop("env", TrainConfig.env),
                                     **settings)
    elif env_id is not None:
        config = TrainConfig.from_dict({**config.to_dict(), "env": env_id})
    else:
        config = TrainConfig.from_dict(config.to_dict())  # the caller's stays untouched
    if vec_env is not None:
        config.n_envs = int(vec_env.num_envs)
    config.validate()
    demos_path, demos_obj = _demos_argument(demos, config.env)
    if demos_path is not None:
        config.demos = demos_path
    if reward_model is not None:
        _check_reward_model(reward_model)
    if net is not None and not callable(net):
        raise TypeError(f"net is a factory net(in_dim, out_dim) -> nn.Module, not "
                        f"{type(net).__name__}")
    on_iteration, on_evaluation = _callbacks(callbacks)
    out = Path(out) if out is not None else Path(
        f"runs/{config.algo}-{config.env.replace('/', '_').replace(':', '_')}-seed{config.seed}")
    prep = training.prepare(config, out, demos=demos_obj, vec_env=vec_env,
                            reward_model=reward_model, net=net)

    def iteration(row: dict[str, Any]) -> None:
        for cb in on_iteration:
            cb(row)

    def evaluation(row: dict[str, Any]) -> None:
        for cb in on_evaluation:
            cb(row)

    training.run(prep, iteration, tensorboard=tensorboard, on_evaluation=evaluation)
    return Run.load(out, net=net)


def run_suite(suite: str | Path, out: str | Path, workers: int = 1, backend: str = "local",
              tasks: Sequence[str] | None = None, methods: Sequence[str] | None = None,
              seeds: Sequence[int] | None = None) -> list[Any]:
    """Run a suite (a ``.toml`` file or a shipped suite's name) into ``out``, as
    ``bcgail run`` does; resumable. Returns each run's final state."""
    from bcgail.pipeline.runner import run_suite as run_all
    from bcgail.pipeline.suite import load_suite, select_runs

    chosen = select_runs(load_suite(str(suite)), list(tasks) if tasks else None,
                         list(methods) if methods else None, list(seeds) if seeds else None)
    return run_all(chosen, Path(out), workers, backend, None)


def report(dirs: str | Path | Sequence[str | Path], out: str | Path | None = None,
           **options: Any) -> Path:
    """Write ``report.md`` and the figures of one or more suite directories (as ``bcgail
    report``); returns the report's path."""
    from bcgail.pipeline.reporting import write_report

    paths = [Path(dirs)] if isinstance(dirs, (str, Path)) else [Path(d) for d in dirs]
    return Path(write_report(paths, Path(out) if out is not None else None, **options))
