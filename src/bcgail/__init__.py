"""bcgail: GAIL augmented with behaviour cloning for sample-efficient imitation learning.

The public API (``docs/python-api.md``)::

    import bcgail
    run = bcgail.train(bcgail.TrainConfig.for_env("Hopper-v5", algo="bc-gail"))
    policy = bcgail.load_policy(run.directory)
    action, _ = policy.predict(obs, deterministic=True)

Names are imported on first use, so that ``import bcgail`` (and the CLI's start) stays
cheap: torch and the envs load only when a name that needs them is asked for.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from bcgail.version import __version__

# public name -> the module that defines it
_EXPORTS = {
    "TrainConfig": "bcgail.config",
    "train": "bcgail.api",
    "Run": "bcgail.api",
    "Policy": "bcgail.api",
    "Callback": "bcgail.api",
    "load_policy": "bcgail.api",
    "evaluate": "bcgail.api",
    "run_suite": "bcgail.api",
    "report": "bcgail.api",
    "Demonstrations": "bcgail.data.demonstrations",
    "EvalResult": "bcgail.evaluation",
    "RewardModel": "bcgail.rewards.base",
    "Pairs": "bcgail.rewards.base",
    "UserError": "bcgail.errors",
    "NumericalError": "bcgail.errors",
}
__all__ = ["Callback", "Demonstrations", "EvalResult", "NumericalError", "Pairs", "Policy",
           "RewardModel", "Run", "TrainConfig", "UserError", "__version__", "evaluate",
           "load_policy", "report", "run_suite", "train"]

if TYPE_CHECKING:
    from bcgail.api import (Callback, Policy, Run, evaluate, load_policy, report, run_suite,
                            train)
    from bcgail.config import TrainConfig
    from bcgail.data.demonstrations import Demonstrations
    from bcgail.errors import NumericalError, UserError
    from bcgail.evaluation import EvalResult
    from bcgail.rewards.base import Pairs, RewardModel


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'bcgail' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
