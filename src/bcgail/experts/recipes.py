"""Demonstrations shipped as a recipe: rebuilt on first use, checked, then cached.

CarRacingFast-v0's 20 expert laps are 17,743 grey 96x96 frames, 18 MB even compressed:
too big to keep in the repository. Their expert is a deterministic script and each
episode's track comes from its seed, so what ships instead is ``<env id>/demos.recipe.json``
in the data folder: the file's metadata (anchors included), and each episode's length,
return and SHA-256 of its frames and actions. The first run that needs the demos plays the
expert again (about a minute on two cores), compares every episode with the recipe, and
keeps the file in bcgail's cache folder (:func:`bcgail.shipped.cache_dir`); later runs read
it from there. A rebuild that differs (another Box2D build may integrate differently; the
renderer's trigonometry comes from the C library, :mod:`bcgail.envs.portable_math`, so that
a CPU's vector maths does not) is refused with the episode that differs, and nothing is
kept: training on other demonstrations under the shipped name would make results silently
incomparable.

The random anchors are taken from the recipe, not measured again: they are the numbers
the original file recorded, and rebuilding them would double the time for nothing that
the demonstrations depend on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from bcgail.data.demonstrations import FORMAT, VERSION, Demonstrations, save_demos
from bcgail.errors import UserError

RECIPE_FORMAT = "bcgail.demos-recipe"
RECIPE_VERSION = 1
RECIPE_NAME = "demos.recipe.json"
# Metadata a rebuild does not measure again (see the module docstring).
ANCHORS = ("random_return", "random_gaussian_return", "expert_return_sampled")


def episode_digests(demos: Demonstrations) -> list[str]:
    """SHA-256 of each episode's stored observations (the newest frame of each stack, for
    frame-stacked demos) followed by its actions."""
    # The newest frame of each stack is what a file stores; the stacks themselves are
    # checked where they are saved (save_demos), not again here.
    stored = (demos.observations[:, -1] if demos.metadata.get("frame_stack") is not None
              else demos.observations)
    digests, start = [], 0
    for n in demos.episode_lengths.tolist():
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(stored[start:start + n]).tobytes())
        h.update(np.ascontiguousarray(demos.actions[start:start + n]).tobytes())
        digests.append(h.hexdigest())
        start += n
    return digests


def make_recipe(demos: Demonstrations, replay: str | None = None) -> dict[str, Any]:
    """The recipe of ``demos``: enough to rebuild and check them. A planner's demos are
    rebuilt by playing the planner again; any other expert's by replaying its recorded
    actions, kept in the file ``replay`` beside the recipe (:func:`save_replay`)."""
    source = demos.metadata.get("source", {})
    if replay is None and (source.get("kind") != "planner"
                           or source.get("planner") not in PLANNERS):
        raise UserError(f"only demos of a planner ({', '.join(PLANNERS)}) can be rebuilt "
                        f"from a recipe without a replay file, not {source}")
    meta = {k: v for k, v in demos.metadata.items() if k not in ("format", "version")}
    episodes = [{"length": n, "return": r, "terminated": t, "sha256": d}
                for n, r, t, d in zip(demos.episode_lengths.tolist(),
                                      demos.episode_returns.tolist(),
                                      demos.episode_terminated.tolist(), episode_digests(demos))]
    recipe = {"format": RECIPE_FORMAT, "version": RECIPE_VERSION, "metadata": meta,
              "episodes": episodes}
    return recipe if replay is None else {**recipe, "replay": replay}


def save_replay(demos: Demonstrations, path: Path) -> None:
    """The actions a replay recipe plays again (compressed; the frames come from the env)."""
    np.savez_compressed(path, actions=demos.actions)


def read_recipe(path: Path) -> dict[str, Any]:
    """A recipe file's contents; :class:`UserError` when it is not one."""
    try:
        recipe = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"cannot read the demonstrations recipe {path} ({exc}); restore it "
                        "from the bcgail package") from None
    ok = (isinstance(recipe, dict) and recipe.get("format") == RECIPE_FORMAT
          and recipe.get("version") == RECIPE_VERSION
          and isinstance(recipe.get("metadata"), dict) and isinstance(recipe.get("episodes"), list)
          and len(recipe["episodes"]) > 0)
    if not ok:
        raise UserError(f"{path} is not a version-{RECIPE_VERSION} demonstrations recipe; "
                        "restore it from the bcgail package")
    return recipe


def build(recipe: dict[str, Any], folder: Path | None = None) -> Demonstrations:
    """Play the recipe's planner on its seeds, or replay its recorded actions (the file
    its ``replay`` names, in ``folder``), and return the demos, checked against the recipe
    episode by episode; :class:`UserError` (naming the first difference) if they differ."""
    meta = recipe["metadata"]
    env_id, source = meta["env_id"], meta["source"]
    if recipe.get("replay") is not None:
        demos = _replay(env_id, recipe, Path(folder or ".") / recipe["replay"])
        again = f"`bcgail demos collect --expert {source.get('expert')} --env {env_id} --out FILE`"
    else:
        planner = PLANNERS.get(source.get("planner", ""))
        if source.get("kind") != "planner" or planner is None:
            raise UserError(f"the {env_id} recipe names no planner bcgail has ({source}); "
                            "restore the recipe from the bcgail package")
        demos = planner(env_id, len(recipe["episodes"]), int(source["seed"]))
        again = f"`bcgail demos collect --planner {source['planner']} --env {env_id} --out FILE`"
    problem = _difference(demos, recipe)
    if problem:
        raise UserError(f"the {env_id} demonstrations rebuilt here differ from the shipped "
                        f"recipe ({problem}), so they are not kept; record your own with "
                        f"{again} and pass --demos FILE")
    anchors = {k: meta[k] for k in ANCHORS if k in meta}
    return dataclasses.replace(demos, metadata={**demos.metadata, **anchors})


def built_demos(recipe_path: Path, cache: Path) -> Path:
    """The demos file of the recipe at ``recipe_path``, kept at ``cache``: built there first
    if it is missing or does not match the recipe (a build of an older recipe)."""
    recipe = read_recipe(recipe_path)
    if cache.is_file() and _cached_matches(cache, recipe):
        return cache
    env_id, n = recipe["metadata"]["env_id"], len(recipe["episodes"])
    expert = ("recorded actions replayed" if recipe.get("replay") is not None
              else f"the {recipe['metadata']['source'].get('planner')} expert")
    print(f"building the shipped {env_id} demonstrations from {recipe_path.name}: {n} "
          f"episodes of {expert} (about a minute; once, then kept in {cache})", flush=True)
    demos = build(recipe, recipe_path.parent)
    # Two runs starting together may both build; each writes the same bytes atomically.
    try:
        save_demos(demos, cache)
    except OSError as exc:  # UserError (a full disk) passes through as it is
        raise UserError(f"cannot keep the built {env_id} demonstrations at {cache} ({exc}); "
                        f"set BCGAIL_CACHE to a writable folder") from None
    print(f"built and checked {n} episodes ({int(demos.episode_lengths.sum()):,} "
          f"transitions): {cache}", flush=True)
    return cache


def _difference(demos: Demonstrations, recipe: dict[str, Any]) -> str | None:
    """The first way ``demos`` differ from ``recipe``, in words, or None."""
    want = recipe["episodes"]
    if demos.n_episodes != len(want):
        return f"{demos.n_episodes} episodes, the recipe has {len(want)}"
    digests = episode_digests(demos)
    for k, ep in enumerate(want):
        length, ret = int(demos.episode_lengths[k]), float(demos.episode_returns[k])
        if length != ep["length"] or ret != ep["return"]:
            return (f"episode {k}: {length} steps, return {ret:.4f}; recorded {ep['length']} "
                    f"steps, {ep['return']:.4f}")
        if bool(demos.episode_terminated[k]) != ep["terminated"] or digests[k] != ep["sha256"]:
            return f"episode {k}: other frames or actions than recorded"
    meta = {k: v for k, v in recipe["metadata"].items() if k not in ANCHORS}
    for key in sorted(set(meta) | set(demos.metadata)):
        if demos.metadata.get(key) != meta.get(key):
            return f"metadata {key}: {demos.metadata.get(key)!r}, recorded {meta.get(key)!r}"
    return None


def _cached_matches(path: Path, recipe: dict[str, Any]) -> bool:
    """Whether the cached file is this recipe's build: the same metadata, lengths and
    returns (read without loading the frames)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            lengths = npz["episode_lengths"].tolist()
            returns = npz["episode_returns"].tolist()
            meta = json.loads(str(npz["metadata"]))
    except Exception:  # noqa: BLE001 - a damaged cache is rebuilt, whatever the damage
        return False
    want = recipe["episodes"]
    return (meta == {"format": FORMAT, "version": VERSION, **recipe["metadata"]}
            and lengths == [ep["length"] for ep in want]
            and returns == [ep["return"] for ep in want])


def _replay(env_id: str, recipe: dict[str, Any], path: Path) -> Demonstrations:
    """The recipe's episodes with its recorded actions played again on their seeds: the
    env draws the frames (no network runs, so no CPU's float rounding can change an
    action)."""
    from bcgail.experts.collect import record_episodes

    try:
        with np.load(path, allow_pickle=False) as npz:
            actions = npz["actions"]
    except (OSError, KeyError, ValueError) as exc:
        raise UserError(f"cannot read the recipe's actions {path} ({exc}); restore it from "
                        "the bcgail package") from None
    source = {k: v for k, v in recipe["metadata"]["source"].items() if k != "seed"}
    rows = iter(actions)
    # Past the recorded actions (a rebuild whose episode runs longer) it idles; the
    # lengths then differ and the check refuses the build.
    idle = np.zeros(actions.shape[1:], actions.dtype)
    return record_episodes(env_id, lambda obs: next(rows, idle), len(recipe["episodes"]),
                           int(recipe["metadata"]["source"]["seed"]), source)


def _pursuit(env_id: str, episodes: int, seed: int) -> Demonstrations:
    from bcgail.experts.collect import record_episodes
    from bcgail.experts.pursuit import pursuit_actor

    return record_episodes(env_id, None, episodes, seed,
                           {"kind": "planner", "planner": "pursuit"}, bind=pursuit_actor)


def _astar(env_id: str, episodes: int, seed: int) -> Demonstrations:
    from bcgail.envs.keydoor.astar import AStarExpert
    from bcgail.experts.collect import record_episodes

    return record_episodes(env_id, AStarExpert.for_env(env_id), episodes, seed,
                           {"kind": "planner", "planner": "astar"})


# The deterministic experts a recipe can name, as `bcgail demos collect --planner` does.
PLANNERS = {"pursuit": _pursuit, "astar": _astar}

