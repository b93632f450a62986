"""Continuing a finished run to a longer budget (``--continue-from``).

A run trained with ``--lr-horizon H`` and ``--steps S < H`` is the prefix of the run with
``--steps H``: the learning rate, alpha, the discriminator's warm-up and the filter's
freeze all count iterations from 0, and nothing else depends on the budget. So the longer
run need not start again from step 0: it goes on from the shorter one's last checkpoint,
like a run resumed after an interruption (its envs restart from fresh episodes, the
learning state is exact). That is how ``carracing`` builds on ``carracing-lite`` and
``paper-mujoco`` on ``mujoco-lite``.

A supervised BC run takes no env steps: a longer budget leaves it unchanged, so it is
copied whole, evaluation included.

The source directory is only read. The new run records where it came from under
``provenance.continued_from`` in its ``config.json``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from bcgail.algos.registry import method_for
from bcgail.utils.atomic import write_json_atomic
from bcgail.checkpoint import CHECKPOINT, load_checkpoint
from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.overrides import PROVENANCE_KEY, provenance, read_config_file

# What may differ between a run and the run it continues.
BUDGET_KEYS = ("steps", "lr_horizon")
# Copied for a loop method (the checkpoint last, see below); everything a finished run
# has besides these (policy.pt, final.json) belongs to the shorter run only.
# (``.npz``: the packed tables of a run saved to a report's archive.)
LOOP_FILES = ("metrics.csv", "bc_history.csv", "metrics.npz", "bc_history.npz")
SUPERVISED_FILES = (*LOOP_FILES, "policy.pt", "final.json")


def differences(saved: dict[str, Any], config: TrainConfig) -> list[str]:
    """Why a run of config ``saved`` cannot be continued as ``config`` (empty: it can).

    Every setting but the budget must match; a loop method's learning-rate horizon (in
    iterations) must be the same on both sides, and the new budget must be larger.
    """
    saved = {k: v for k, v in saved.items() if k != PROVENANCE_KEY}
    wanted = config.to_dict()
    defaults = TrainConfig().to_dict()  # a setting newer than the saved run: its default
    problems = [f"{k} ({saved.get(k, defaults.get(k))!r} there, {wanted.get(k)!r} here)"
                for k in config.differences(saved) if k not in BUDGET_KEYS]
    if problems:
        return problems
    if method_for(config.algo).supervised:
        return []  # BC's epochs, not the env budget, decide its training
    before = TrainConfig.from_dict({**defaults, **saved})
    if before.lr_iterations != config.lr_iterations:
        problems.append(f"the learning-rate horizon ({before.lr_iterations} iterations there, "
                        f"{config.lr_iterations} here: train the shorter run with "
                        f"--lr-horizon {config.steps})")
    if before.iterations >= config.iterations:
        problems.append(f"the budget (--steps {config.steps} makes {config.iterations} "
                        f"iterations of {config.batch_size} steps, no more than the "
                        f"{before.iterations} it ran)")
    return problems


def check_source(src: Path, config: TrainConfig) -> None:
    """Refuse a source that is not a finished, compatible run. Reads only."""
    if not (src / "final.json").is_file():
        raise UserError(f"--continue-from {src} holds no finished run (no final.json); finish "
                        "it with its own command first")
    saved = read_config_file(src, "--continue-from")
    problems = differences(saved, config)
    if problems:
        raise UserError(f"--continue-from {src} cannot be continued by this run; it differs "
                        f"in {'; '.join(problems)}")
    if not method_for(config.algo).supervised:
        if not (src / CHECKPOINT).is_file():
            raise UserError(f"--continue-from {src} has no {CHECKPOINT} to go on from; "
                            "rerun it from scratch")
        load_checkpoint(src / CHECKPOINT)  # a damaged one is refused before anything is written


def continue_into(src: Path, out: Path, config: TrainConfig) -> bool:
    """Seed the new, empty run directory ``out`` (locked by the caller) from ``src``,
    which :func:`check_source` has accepted (:func:`bcgail.pipeline.training.prepare` does).

    Returns True when the run is complete already (a supervised run, copied whole), False
    when it is to be resumed from the copied checkpoint.
    """
    supervised = method_for(config.algo).supervised
    # config.json first: a copy cut short then resumes from no checkpoint, which starts
    # the longer run from step 0 (dropping the copied rows), never a mixed directory.
    origin = {"run": str(src), "env_steps": _env_steps(src),
              "provenance": _recorded(src, PROVENANCE_KEY)}
    write_json_atomic(out / "config.json",
                      {**config.to_dict(),
                       PROVENANCE_KEY: {**provenance(), "continued_from": origin}})
    for name in SUPERVISED_FILES if supervised else LOOP_FILES:
        if (src / name).is_file():
            shutil.copy2(src / name, out / name)
    if (src / "tensorboard").is_dir():
        shutil.copytree(src / "tensorboard", out / "tensorboard", dirs_exist_ok=True)
    if not supervised:
        partial = out / f"{CHECKPOINT}.copying"
        shutil.copy2(src / CHECKPOINT, partial)
        partial.replace(out / CHECKPOINT)  # last and atomic: its presence means a full copy
    return supervised


def _env_steps(run: Path) -> int | None:
    """The env steps a finished run trained for, from its ``final.json``."""
    value = _recorded(run, "env_steps", "final.json")
    return int(value) if value is not None else None


def _recorded(run: Path, key: str, name: str = "config.json") -> Any:
    """``key`` of a run's JSON file ``name``; None when the file or the key is missing."""
    try:
        return json.loads((run / name).read_text()).get(key)
    except (OSError, json.JSONDecodeError, AttributeError):
        return None


def suite_counterpart(root: Path, key: str, config: TrainConfig
                      ) -> tuple[Path | None, str | None]:
    """The run ``key`` of the shorter suite in ``root`` that a suite run continues.

    ``(run, None)`` to continue it; ``(None, None)`` when ``root`` has no such run (it
    starts from step 0); ``(None, problem)`` when it has one that cannot be continued.
    Compares the suite configs (``root/.suite/KEY.json``, before defaults are resolved)
    with ``config``, as the runner holds it; reads only.
    """
    run = root / key
    if not run.exists():
        return None, None
    if not (run / "final.json").is_file():
        return None, f"{run} is unfinished: finish that suite first"
    saved_path = root / ".suite" / f"{key}.json"
    try:
        saved = json.loads(saved_path.read_text())
    except (OSError, json.JSONDecodeError):
        return None, f"{saved_path} is missing or unreadable"
    problems = differences(saved, config)
    if problems:
        return None, f"{run} differs in {'; '.join(problems)}"
    if not method_for(config.algo).supervised and not (run / CHECKPOINT).is_file():
        return None, (f"{run} has no {CHECKPOINT} (an archived copy keeps none): continue "
                      "from the suite's own --out")
    return run, None
