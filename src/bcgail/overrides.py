"""Settings from outside the flags: ``--set key=value`` for any :class:`TrainConfig` field,
``--config FILE`` to rerun a saved ``config.json``, and the provenance a run records.

Everything here is built from ``dataclasses.fields(TrainConfig)``, so a field added to the
config is settable without touching this module. No torch import: a typo must fail fast.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
import subprocess
import typing
from pathlib import Path
from typing import Any

from bcgail.config import TrainConfig
from bcgail.errors import UserError

# config.json keys that describe where a run came from, not how it runs: resuming,
# --config and suite checks compare and rebuild configs without them.
PROVENANCE_KEY = "provenance"

_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}
_NONE = {"none", "null"}


def closest(name: str, choices: typing.Iterable[str]) -> str | None:
    """The choice nearest to ``name`` (difflib), or None if none is near."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return close[0] if close else None


def _field_types() -> dict[str, str]:
    # Annotations are strings (``from __future__ import annotations``); resolve them to
    # real types so that ``int | None`` and ``bool`` can be told apart.
    hints = typing.get_type_hints(TrainConfig)
    return {f.name: hints[f.name] for f in dataclasses.fields(TrainConfig)}


def _convert(key: str, text: str, kind: Any) -> Any:
    """``text`` as a value of the field type ``kind``, or :class:`UserError`."""
    args = () if typing.get_origin(kind) in (tuple, dict) else typing.get_args(kind)
    optional = type(None) in args
    base = next((a for a in args if a is not type(None)), kind) if args else kind
    low = text.strip().lower()
    if optional and low in _NONE:
        return None
    where = f"--set {key}={text}"
    if base is bool:
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise UserError(f"{where}: {key} is true or false, not {text!r}")
    if base is int:
        try:
            # 1e6 is a common way to write a step count; it must still be a whole number.
            value = float(text) if "e" in low else int(text)
        except ValueError:
            raise UserError(f"{where}: {key} is an integer, not {text!r}"
                            + ("; or none" if optional else "")) from None
        if isinstance(value, float) and not value.is_integer():
            raise UserError(f"{where}: {key} is an integer, not {text!r}")
        return int(value)
    origin = typing.get_origin(base)
    if origin is tuple:
        try:
            return tuple(int(x) for x in text.split(",") if x.strip())
        except ValueError:
            raise UserError(f"{where}: {key} is comma-separated integers, e.g. 64,64") from None
    if origin is dict:
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = None
        if not isinstance(value, dict):
            raise UserError(f"{where}: {key} is a JSON object, e.g. "
                            "'{\"ctrl_cost_weight\": 0.1}'") from None
        return value
    if base is float:
        try:
            value = float(text)
        except ValueError:
            raise UserError(f"{where}: {key} is a number, not {text!r}"
                            + ("; or none" if optional else "")) from None
        if not math.isfinite(value):
            raise UserError(f"{where}: {key} must be finite, not {text!r}")
        return value
    return text


def field_name(key: str) -> str:
    """The TrainConfig field ``key`` names (``disc-lr`` and ``disc_lr`` alike), or a
    :class:`UserError` that suggests the closest field."""
    name = key.strip().replace("-", "_")
    names = [f.name for f in dataclasses.fields(TrainConfig)]
    if name in names:
        return name
    near = closest(name, names)
    hint = f"did you mean {near!r}? " if near else ""
    raise UserError(f"--set: unknown setting {key!r}; {hint}`bcgail train --help-settings` "
                    "lists them all")


def parse_sets(items: typing.Sequence[str]) -> dict[str, Any]:
    """``["gamma=0.98", "disc_lr=1e-4"]`` -> typed field values; later items win.

    Values are checked for type here and for range by :meth:`TrainConfig.validate`, as
    the flags' are.
    """
    types = _field_types()
    values: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise UserError(f"--set {item!r}: write KEY=VALUE, e.g. --set gamma=0.98")
        name = field_name(key)
        values[name] = _convert(name, text.strip(), types[name])
    return values


def settable_fields() -> list[str]:
    """``name (type; default)`` of every TrainConfig field, one per line, for help."""
    defaults = TrainConfig()
    out = []
    for name, kind in _field_types().items():
        origin = typing.get_origin(kind)
        if origin is tuple:
            label = "comma-separated integers"
        elif origin is dict:
            label = "JSON object"
        else:
            label = " | ".join("none" if a is type(None) else a.__name__
                               for a in typing.get_args(kind)) or kind.__name__
        value = getattr(defaults, name)
        if isinstance(value, tuple):
            value = ",".join(map(str, value))
        out.append(f"{name} ({label}; {'none' if value is None else value})")
    return out


def read_config_file(path: str | Path, flag: str = "--config") -> dict[str, Any]:
    """The settings of a saved ``config.json`` (provenance dropped), checked against the
    fields of :class:`TrainConfig`; :class:`UserError` for a file that is not one, its
    message led by ``flag``, the option that named the file."""
    path = Path(path)
    if path.is_dir():
        path = path / "config.json"  # a run directory: its config
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise UserError(f"{flag}: cannot read {path} ({exc.strerror}); pass the "
                        "config.json of a run (or the run directory)") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{flag}: {path} is not JSON ({exc.msg} at line {exc.lineno}); "
                        "pass the config.json of a run") from None
    if not isinstance(data, dict):
        raise UserError(f"{flag}: {path} holds no settings object; pass a run's config.json")
    data.pop(PROVENANCE_KEY, None)
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    for key in data:
        if key not in names:
            near = closest(key, names)
            hint = f" (did you mean {near!r}?)" if near else ""
            raise UserError(f"{flag}: {path} has unknown setting {key!r}{hint}; remove it, "
                            "or use the bcgail version that wrote the file")
    return data


def git_commit(where: Path) -> tuple[str, bool] | None:
    """(commit, dirty) of the git checkout that holds ``where``, or None outside one."""
    try:
        top = subprocess.run(["git", "-C", str(where), "rev-parse", "--show-toplevel", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        if top.returncode != 0:
            return None
        root, commit = top.stdout.split()[:2]
        # Only our own checkout counts: an installed copy inside someone else's repository
        # (a venv inside a project) must not record that project's commit.
        if not (Path(root) / "src" / "bcgail").is_dir():
            return None
        status = subprocess.run(["git", "-C", root, "status", "--porcelain",
                                 "--untracked-files=no"], capture_output=True, text=True,
                                timeout=10)
        return commit, bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError, ValueError):
        return None


def provenance() -> dict[str, Any]:
    """What a run records of the code that ran it: bcgail's version and, when run from a
    git checkout, its commit and whether it had uncommitted changes."""
    from bcgail.version import __version__

    record: dict[str, Any] = {"bcgail_version": __version__}
    found = git_commit(Path(__file__).resolve().parent)
    if found is not None:
        record["git_commit"], record["git_dirty"] = found
    return record


def version_line() -> str:
    """``bcgail 0.1.0 (git abc1234, uncommitted changes)`` for ``bcgail --version``."""
    p = provenance()
    line = f"bcgail {p['bcgail_version']}"
    if "git_commit" in p:
        line += f" (git {p['git_commit'][:12]}{', uncommitted changes' if p['git_dirty'] else ''})"
    return line


def name_set_flags(message: str, flags: typing.Container[str], sets: typing.Iterable[str]
                   ) -> str:
    """A validation message that names ``--some-field`` (written for the flags) rewritten
    to ``--set some_field`` when that field was given by ``--set`` or has no flag."""
    given = set(sets)

    def fix(match: re.Match[str]) -> str:
        flag = match.group(0)
        name = flag[2:].replace("-", "_")
        if flag in flags and name not in given:
            return flag
        return f"--set {name}" if name in {f.name for f in dataclasses.fields(TrainConfig)} \
            else flag

    return re.sub(r"--[a-z][a-z0-9-]*", fix, message)
