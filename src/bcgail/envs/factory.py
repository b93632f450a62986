"""Making single and vectorised gymnasium environments by id.

An id may name the module that registers it, ``module:Id-v0``, as ``gym.make`` accepts:
the module is imported first (from the working directory too, as ``python -m`` would).
Keyword arguments for ``gym.make`` (``--env-kwargs``) become a derived registration of
the id (:func:`env_with_kwargs`), so every place that makes the env by id, in this
process and in forked workers, makes it with them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import os
import sys
from typing import Any

import gymnasium as gym
from gymnasium.vector import VectorEnv

from bcgail.envs.local import local_vec_env
from bcgail.envs.parallel import ParallelVectorEnv, check_env_workers
from bcgail.errors import UserError


def import_env_module(env_id: str) -> str:
    """The bare id of ``module:Id-v0`` after importing ``module`` (which registers it);
    an id without a module is returned as it is."""
    if not isinstance(env_id, str):
        raise TypeError(f"an env id is a string such as 'Hopper-v5', not "
                        f"{type(env_id).__name__}; pass an env factory to bcgail.train(env=...)")
    module, sep, bare = env_id.partition(":")
    if not sep:
        return env_id
    if not module or not bare:
        raise UserError(f"--env {env_id!r}: write MODULE:ID, e.g. mypackage.envs:PointReach-v0")
    # A console script's sys.path lacks the working directory; `python -m` and gymnasium
    # users expect a module beside them to import.
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise UserError(f"--env {env_id!r}: cannot import module {module!r} ({exc}); check "
                        "its name and that it is on PYTHONPATH") from None
    return bare


def check_env_id(env_id: str) -> str:
    """The id gymnasium knows ``env_id`` by (``Id`` of ``module:Id``, after importing
    ``module``); :class:`UserError` unless it is registered."""
    bare = import_env_module(env_id)
    try:
        gym.spec(bare)
    except gym.error.Error as exc:
        raise UserError(
            f"unknown environment {env_id!r} ({exc}); pass a registered gymnasium id "
            "such as Hopper-v5, or MODULE:ID for an env your module registers") from None
    return bare


# derived id -> (the id it derives from, the kwargs), to word errors in the user's terms
_DERIVED: dict[str, tuple[str, dict[str, Any]]] = {}


def env_with_kwargs(env_id: str, kwargs: dict[str, Any] | None) -> str:
    """An id that makes ``env_id`` with ``gym.make``'s ``kwargs`` added to its spec's:
    ``env_id`` itself when there are none, else a derived id registered once (its name
    carries a hash of the kwargs, so that the same kwargs give the same id)."""
    bare = check_env_id(env_id)
    if not kwargs:
        return env_id
    try:
        text = json.dumps(kwargs, sort_keys=True)
    except TypeError as exc:
        raise UserError(f"--env-kwargs must be JSON values ({exc})") from None
    digest = hashlib.sha1(f"{bare}{text}".encode()).hexdigest()[:10]
    spec = gym.spec(bare)
    derived = f"bcgail-kwargs/{spec.name}-{digest}-v{spec.version or 0}"
    if derived not in gym.registry:
        # (namespace, name and version follow from the id)
        gym.registry[derived] = dataclasses.replace(spec, id=derived,
                                                    kwargs={**spec.kwargs, **kwargs})
        _DERIVED[derived] = (env_id, dict(kwargs))
    return derived


def make_env(env_id: str, seed: int | None = None) -> gym.Env:
    """One environment; ``seed`` seeds its first reset and its action space."""
    bare = check_env_id(env_id)
    try:
        env = gym.make(bare)
    except (gym.error.Error, ImportError, TypeError) as exc:
        if env_id in _DERIVED:
            base, kwargs = _DERIVED[env_id]
            first = str(exc).split(" was raised from")[0]
            raise UserError(f"cannot make environment {base!r} with --env-kwargs "
                            f"{json.dumps(kwargs)}: {first}; check the keyword names") from None
        raise UserError(f"cannot make environment {env_id!r}: {exc}") from None
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env


def make_vec_env(env_id: str, n: int, seed: int, workers: int = 0,
                 lean: bool = True) -> VectorEnv:
    """``n`` copies of ``env_id``, reset in the same step that ends an episode.

    ``workers = 0`` steps them in this process (:func:`bcgail.envs.local.local_vec_env`);
    ``workers = k`` with ``0 < k < n`` splits them into
    ``k + 1`` blocks, one stepped here while ``k`` subprocesses step the others
    (:class:`bcgail.envs.parallel.ParallelVectorEnv`), which pays when a step of the
    simulator costs more than the pipe round trip, as MuJoCo's does. ``lean`` picks
    :class:`bcgail.envs.locomotion.LocomotionVectorEnv` for the tasks it covers.

    Call ``reset(seed=seed)`` before stepping; env ``i`` then starts from seed ``seed + i``.

    Same-step auto-reset means a step that ends an episode returns the first observation
    of the next one and puts the last one in ``info["final_obs"]``, which the rollout needs
    to bootstrap the value at a time-limit truncation.
    """
    env_id = check_env_id(env_id)
    check_env_workers(workers, n)
    envs: VectorEnv = (local_vec_env(env_id, n, lean) if workers == 0
                       else ParallelVectorEnv(env_id, n, workers, lean))
    # Not reset here: the first reset (by the rollout collector) takes the seed.
    envs.action_space.seed(seed)
    return envs
