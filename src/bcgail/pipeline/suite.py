"""Experiments as data: a suite file names tasks, methods, seeds and settings.

A suite is a TOML file::

    name = "keydoor"
    description = "..."
    seeds = [0, 1, 2]

    [defaults]              # TrainConfig fields for every run (optional)
    eval_episodes = 20

    [[tasks]]
    env = "KeyDoor-8x8-v0"
    steps = 1_000_000       # any TrainConfig field, for this task's runs
    per_method = { reinforce = { steps = 5_000_000 } }  # for one method's runs of it

    [[methods]]
    name = "bc"             # the label in reports and run directories
    algo = "bc-gail"
    alpha = 1.0             # any TrainConfig field, for this method's runs

Every (task, method, seed) is one run, configured by the env's own defaults
(:meth:`TrainConfig.for_env`), then ``defaults``, the task's fields, the method's fields,
the task's ``per_method`` fields for that method and the seed, in that order. Its
directory is ``OUT/<env>/<method>/seed<k>``.

The shipped suites are package data, ``src/bcgail/suites/<name>.toml``; ``bcgail run``
takes their names as well as paths to suite files of your own.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

from bcgail.config import TrainConfig
from bcgail.errors import UserError


def suites_dir() -> Path:
    """The folder of the shipped suites, the package's ``suites/`` (package data).

    Found through :mod:`importlib.resources` like the shipped demos
    (:func:`bcgail.shipped.data_dir`), so that a wheel finds them as a checkout does.
    """
    # A regular install is on disk, so files() is a Path; zipped installs are not
    # supported (see bcgail.shipped).
    return Path(str(resources.files("bcgail") / "suites"))


def shipped_suites() -> list[str]:
    """The names of the shipped suites (what ``bcgail run NAME`` takes), sorted."""
    root = suites_dir()
    return sorted(p.stem for p in root.glob("*.toml")) if root.is_dir() else []


@dataclass(frozen=True)
class RunSpec:
    """One run of a suite."""

    task: str
    method: str
    seed: int
    config: TrainConfig

    @property
    def key(self) -> str:
        """``<env>/<method>/seed<k>``: the run's directory under the suite's output."""
        return run_key(self.task, self.method, self.seed)


def run_key(task: str, method: str, seed: int) -> str:
    """``<env>/<method>/seed<k>``, the one spelling of a run's place in a suite."""
    return f"{task}/{method}/seed{seed}"


def parse_run_key(key: str) -> tuple[str, str, int]:
    """(task, method, seed) of a :func:`run_key`; UserError for anything else."""
    parts = key.split("/")
    if len(parts) != 3 or not parts[2].startswith("seed") or not parts[2][4:].isdigit():
        raise UserError(f"{key!r} is not a run key (<env>/<method>/seed<k>); the suite's "
                        ".suite/suite.json is damaged: rerun `bcgail run` to rewrite it")
    return parts[0], parts[1], int(parts[2][4:])


@dataclass(frozen=True)
class Suite:
    """A parsed, validated suite."""

    name: str
    description: str
    path: Path
    runs: list[RunSpec]


def resolve_suite_path(name_or_path: str) -> Path:
    """A suite file path, or the path of the shipped suite of that name
    (:func:`shipped_suites`); a file of that name wins over a shipped suite."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = suites_dir() / f"{name_or_path}.toml"
    # Only a bare name picks a shipped suite: "x/tiny" is a path that does not exist.
    if path.name == name_or_path and shipped.is_file():
        return shipped
    raise UserError(f"no suite file {name_or_path!r}; pass a .toml path or the name of a "
                    f"shipped suite: {', '.join(shipped_suites()) or '(none shipped)'}")


def _fields(table: dict[str, Any], where: str, allowed: set[str]) -> dict[str, Any]:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise UserError(f"{where}: unknown settings {unknown}; use TrainConfig field names "
                        "(the `bcgail train` flags with _ for -)")
    return dict(table)


def _per_method(task: dict[str, Any], labels: set[str], where: str,
                allowed: set[str]) -> dict[str, dict[str, Any]]:
    """A task's ``per_method`` table: method name -> TrainConfig fields for that method's
    runs of this task; unknown method names and fields are refused."""
    table = task.get("per_method", {})
    if not isinstance(table, dict) or not all(isinstance(v, dict) for v in table.values()):
        raise UserError(f"{where}: per_method must map method names to tables of settings, "
                        "e.g. per_method = { reinforce = { steps = 5_000_000 } }")
    unknown = sorted(set(table) - labels)
    if unknown:
        raise UserError(f"{where}: per_method names unknown methods {unknown}; the suite's "
                        f"methods are {sorted(labels)}")
    return {name: _fields(fields_, f"{where} per_method {name}", allowed)
            for name, fields_ in table.items()}


def load_suite(name_or_path: str) -> Suite:
    """Parse and validate a suite; every run's config is checked before anything runs."""
    path = resolve_suite_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"cannot read suite {path} ({exc}); fix the TOML") from None
    top = {"name", "description", "seeds", "defaults", "tasks", "methods"}
    unknown = sorted(set(data) - top)
    if unknown:
        raise UserError(f"{path}: unknown top-level keys {unknown}; expected {sorted(top)}")
    config_names = {f.name for f in fields(TrainConfig)} - {"env", "seed"}
    seeds = data.get("seeds", [0])
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and s >= 0 for s in seeds)):
        raise UserError(f"{path}: seeds must be a non-empty list of non-negative integers")
    defaults = _fields(data.get("defaults", {}), f"{path} [defaults]", config_names)
    tasks, methods = data.get("tasks", []), data.get("methods", [])
    if not tasks or not methods:
        raise UserError(f"{path}: a suite needs at least one [[tasks]] and one [[methods]]")
    runs: list[RunSpec] = []
    labels: set[str] = set()
    for m in methods:
        if "name" not in m or "algo" not in m:
            raise UserError(f"{path}: every [[methods]] entry needs a name and an algo")
        if m["name"] in labels:
            raise UserError(f"{path}: method name {m['name']!r} appears twice")
        labels.add(m["name"])
    for t in tasks:
        if "env" not in t:
            raise UserError(f"{path}: every [[tasks]] entry needs an env")
        task_fields = _fields({k: v for k, v in t.items() if k not in ("env", "per_method")},
                              f"{path} task {t['env']}", config_names)
        per_method = _per_method(t, labels, f"{path} task {t['env']}", config_names)
        for m in methods:
            method_fields = _fields({k: v for k, v in m.items() if k != "name"},
                                    f"{path} method {m['name']}", config_names)
            for seed in seeds:
                # Later layers override earlier ones: defaults, task, method, the task's
                # settings for this method (a budget that only one method needs), seed.
                merged = {**defaults, **task_fields, **method_fields,
                          **per_method.get(m["name"], {}), "seed": seed}
                try:
                    config = TrainConfig.for_env(t["env"], **merged)
                except TypeError as exc:
                    raise UserError(f"{path}: {exc}") from None
                validate_run(config, f"{path}: {t['env']} / {m['name']}")
                runs.append(RunSpec(t["env"], m["name"], seed, config))
    # Seed-major order: a suite stopped half-way has every (task, method) at seed 0 first.
    order = {seed: i for i, seed in enumerate(seeds)}
    runs.sort(key=lambda r: order[r.seed])
    return Suite(str(data.get("name", path.stem)), str(data.get("description", "")), path,
                 runs)


def select_runs(suite: Suite, tasks: list[str] | None, methods: list[str] | None,
                seeds: list[int] | None = None) -> Suite:
    """The suite cut down to the named tasks, methods and seeds (None keeps all), for
    running a grid in stages into one output directory; unknown ones are refused."""
    for kind, wanted, have in (("task", tasks, [r.task for r in suite.runs]),
                               ("method", methods, [r.method for r in suite.runs]),
                               ("seed", seeds, [r.seed for r in suite.runs])):
        unknown = sorted(set(wanted or ()) - set(have))
        if unknown:
            raise UserError(f"suite {suite.name} has no {kind} "
                            f"{', '.join(map(str, unknown))}; choose from "
                            f"{', '.join(map(str, dict.fromkeys(have)))}")
    runs = [r for r in suite.runs if (tasks is None or r.task in tasks)
            and (methods is None or r.method in methods)
            and (seeds is None or r.seed in seeds)]
    return dataclasses.replace(suite, runs=runs)


def validate_run(config: TrainConfig, where: str) -> None:
    """The checks :func:`bcgail.pipeline.training.prepare` makes that need no files or envs: the
    config's ranges and the method's rules (:func:`bcgail.algos.registry.resolve`)."""
    from bcgail.algos.registry import resolve
    from bcgail.envs import check_env_id

    try:
        resolve(config)
        check_env_id(config.env)
    except UserError as exc:
        raise UserError(f"{where}: {exc}") from None
