"""Experts and demonstrations that ship inside the package, under ``bcgail/assets/<env id>/``.

They are package data, found through :mod:`importlib.resources`, so an editable checkout,
``pip install .`` and a wheel all see the same files. ``BCGAIL_DATA`` names another folder
of the same layout and, when set, replaces the shipped one (say, for experts of your own).

Demonstrations too big to ship as a file ship as a recipe (``<env id>/demos.recipe.json``,
:mod:`bcgail.experts.recipes`): the first run that needs them rebuilds them into the cache
folder, ``$BCGAIL_CACHE`` or else ``$XDG_CACHE_HOME/bcgail`` (``~/.cache/bcgail``).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

DATA_ENV = "BCGAIL_DATA"
CACHE_ENV = "BCGAIL_CACHE"


def data_dir() -> Path:
    """The folder the shipped experts and demos are read from.

    ``$BCGAIL_DATA`` when set, else the package's ``assets/`` folder. Read on every call,
    not at import, so that a test or a long-lived process may change the variable.
    """
    override = os.environ.get(DATA_ENV)
    if override:
        return Path(override)
    # A regular install (wheel, sdist, editable) is on disk: files() is then a Path. A
    # zipped install is not supported, because np.load and torch.load need real files.
    return Path(str(resources.files("bcgail") / "assets"))


def cache_dir() -> Path:
    """Where demonstrations built from a recipe are kept: ``$BCGAIL_CACHE`` when set, else
    ``bcgail`` under ``$XDG_CACHE_HOME`` (default ``~/.cache``). Read on every call."""
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "bcgail"


def shipped_demos(env_id: str) -> Path | None:
    """The shipped demonstrations file for ``env_id``, or None if there is none.

    A file in the data folder wins; else a recipe there is built into :func:`cache_dir` the
    first time (about a minute for CarRacingFast-v0; a rebuild that does not match the
    recipe is refused with :class:`~bcgail.errors.UserError`)."""
    folder = data_dir() / env_id
    path = folder / "demos.npz"
    if path.is_file():
        return path
    from bcgail.experts.recipes import RECIPE_NAME, built_demos

    recipe = folder / RECIPE_NAME
    if recipe.is_file():
        return built_demos(recipe, cache_dir() / env_id / "demos.npz")
    return None


def shipped_envs() -> list[str]:
    """The env ids that have shipped demonstrations (a file or a recipe), sorted."""
    from bcgail.experts.recipes import RECIPE_NAME

    root = data_dir()
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir()
                  if (p / "demos.npz").is_file() or (p / RECIPE_NAME).is_file())


def missing_demos_message(env_id: str) -> str:
    """Why there are no default demonstrations for ``env_id``, and what to do instead.

    Names the folder that was searched (and whether ``BCGAIL_DATA`` chose it), so that a
    wrong override or an install without the data is told apart from an env that simply
    has none.
    """
    root = data_dir()
    where = f"{root} (from ${DATA_ENV})" if os.environ.get(DATA_ENV) else str(root)
    fix = "pass --demos FILE (make one with `bcgail demos collect`)"
    if not root.is_dir():
        return f"no default demonstrations for {env_id}: the data folder {where} does not " \
               f"exist; {fix}" + (f", or unset {DATA_ENV}" if os.environ.get(DATA_ENV) else "")
    have = shipped_envs()
    return (f"no demonstrations for {env_id} in {where} (expected {env_id}/demos.npz or "
            f"{env_id}/demos.recipe.json; "
            f"there are: {', '.join(have) or 'none'}); {fix}")
