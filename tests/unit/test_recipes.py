"""Demonstrations shipped as a recipe: rebuilt on first use, checked against the recipe
episode by episode, cached, and refused when a rebuild differs. The pursuit driver's 20
CarRacingFast-v0 laps, the env's default demos until the distilled expert's replaced them,
are kept as ``pursuit.recipe.json``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import bcgail
from bcgail.data.demonstrations import load_demos
from bcgail.experts.recipes import RECIPE_NAME, episode_digests, read_recipe
from bcgail.errors import UserError
from bcgail.shipped import shipped_demos, shipped_envs
from tests.conftest import assert_clean_error, bcgail as run_cli

ID = "CarRacingFast-v0"
ASSETS = Path(bcgail.__file__).parent / "assets"
SEED8 = 8  # the shortest of the 20 laps (725 steps)


def carracing_recipe() -> dict:
    return read_recipe(ASSETS / ID / "pursuit.recipe.json")


def one_lap_recipe(data: Path) -> dict:
    """A recipe of the shipped lap on seed 8 alone, written under ``data`` (a BCGAIL_DATA
    folder)."""
    recipe = carracing_recipe()
    lap = recipe["episodes"][SEED8]
    meta = {**recipe["metadata"], "source": {**recipe["metadata"]["source"], "seed": SEED8},
            "expert_return": {"mean": lap["return"], "std": 0.0, "episodes": 1}}
    small = {**recipe, "metadata": meta, "episodes": [lap]}
    (data / ID).mkdir(parents=True)
    (data / ID / RECIPE_NAME).write_text(json.dumps(small))
    return small


def test_no_shipped_file_is_over_10_mb() -> None:
    big = [str(p.relative_to(ASSETS)) for p in ASSETS.rglob("*")
           if p.is_file() and p.stat().st_size > 10_000_000]
    assert big == []


def test_carracing_ships_the_distilled_expert_s_demos_as_a_replay_and_the_expert(
        tmp_path: Path, monkeypatch) -> None:
    from bcgail.experts.collect import load_expert

    assert not (ASSETS / ID / "demos.npz").exists()
    assert read_recipe(ASSETS / ID / RECIPE_NAME)["replay"] == "demos.actions.npz"
    monkeypatch.setenv("BCGAIL_CACHE", str(tmp_path / "cache"))
    demos = load_demos(shipped_demos(ID))  # the recorded actions played again, checked
    meta = demos.metadata
    assert meta["source"]["kind"] == "bcgail-expert" and meta["source"]["deterministic"]
    assert meta["source"]["expert"].endswith(f"assets/{ID}/expert")
    assert len(demos.episode_lengths) == 20 and meta["frame_stack"] == 4
    assert meta["expert_return"]["mean"] >= 800  # the bar; the paper's expert: 740
    assert meta["expert_return_sampled"]["mean"] < meta["expert_return"]["mean"]
    _, config = load_expert(ASSETS / ID / "expert")
    assert config["env"] == ID and config["algo"] == "dagger-pursuit"


def test_carracing_keeps_a_recipe_of_20_pursuit_laps() -> None:
    recipe = carracing_recipe()
    meta = recipe["metadata"]
    assert meta["source"] == {"kind": "planner", "planner": "pursuit", "seed": 0}
    assert meta["frame_stack"] == 4 and meta["observation_space"]["shape"] == [4, 96, 96]
    assert len(recipe["episodes"]) == 20
    assert sum(ep["length"] for ep in recipe["episodes"]) == 17_743
    assert meta["expert_return"]["mean"] == pytest.approx(901.8, abs=0.05)
    assert meta["random_return"]["mean"] == pytest.approx(-30.8, abs=0.05)
    assert meta["random_gaussian_return"]["mean"] == pytest.approx(-54.9, abs=0.05)
    assert ID in shipped_envs()


def test_a_recipe_is_built_once_checked_and_cached(tmp_path: Path, monkeypatch,
                                                    capsys) -> None:
    recipe = one_lap_recipe(tmp_path / "data")
    monkeypatch.setenv("BCGAIL_DATA", str(tmp_path / "data"))
    monkeypatch.setenv("BCGAIL_CACHE", str(tmp_path / "cache"))
    stale = tmp_path / "cache" / ID / "demos.npz"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"PK\x03\x04 an older build")
    path = shipped_demos(ID)
    assert path == stale and "building the shipped" in capsys.readouterr().out
    demos = load_demos(path)
    assert demos.episode_lengths.tolist() == [725]
    assert episode_digests(demos) == [recipe["episodes"][0]["sha256"]]
    assert demos.episode_returns[0] == pytest.approx(927.5, abs=0.05)
    assert demos.observations.shape == (725, 4, 96, 96)
    # The anchors are the recipe's, not measured again.
    assert demos.metadata["random_gaussian_return"] == recipe["metadata"]["random_gaussian_return"]
    stamp = path.stat().st_mtime_ns
    assert shipped_demos(ID) == path and path.stat().st_mtime_ns == stamp
    assert capsys.readouterr().out == ""  # the second use builds nothing


def test_a_rebuild_unlike_its_recipe_is_refused_and_not_kept(tmp_path: Path) -> None:
    recipe = one_lap_recipe(tmp_path / "data")
    recipe["episodes"][0]["sha256"] = "0" * 64
    (tmp_path / "data" / ID / RECIPE_NAME).write_text(json.dumps(recipe))
    proc = run_cli("train", "--algo", "bc", "--env", ID, "--out", str(tmp_path / "run"),
                   env={"BCGAIL_DATA": str(tmp_path / "data"),
                        "BCGAIL_CACHE": str(tmp_path / "cache")})
    assert_clean_error(proc, "episode 0: other frames or actions than recorded")
    assert "pass --demos FILE" in proc.stderr
    assert not (tmp_path / "cache" / ID / "demos.npz").exists()
    assert not (tmp_path / "run").exists()


def test_a_broken_recipe_is_one_clear_error(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / ID).mkdir()
    (tmp_path / ID / RECIPE_NAME).write_text('{"format": "something else"}')
    monkeypatch.setenv("BCGAIL_DATA", str(tmp_path))
    monkeypatch.setenv("BCGAIL_CACHE", str(tmp_path / "cache"))
    with pytest.raises(UserError, match="is not a version-1 demonstrations recipe"):
        shipped_demos(ID)


def test_collect_pursuit_reproduces_the_recipes_episode(tmp_path: Path) -> None:
    # Episode k of the shipped demos is seed k's track: `demos collect` on seed 8 gives
    # the frames and actions the recipe recorded for episode 8.
    out = tmp_path / "d.npz"
    proc = run_cli("demos", "collect", "--planner", "pursuit", "--env", ID, "--episodes", "1",
                   "--seed", str(SEED8), "--random-episodes", "1", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    lap = carracing_recipe()["episodes"][SEED8]
    demos = load_demos(out)
    assert demos.episode_lengths.tolist() == [lap["length"]] == [725]
    assert episode_digests(demos) == [lap["sha256"]]
    assert float(demos.episode_returns[0]) == lap["return"]
    assert np.isfinite(demos.metadata["random_return"]["mean"])


def test_demos_commands_take_an_env_id_for_its_shipped_demos(tmp_path: Path) -> None:
    proc = run_cli("demos", "info", "Hopper-v5")
    assert proc.returncode == 0, proc.stderr
    assert f"file:          {ASSETS / 'Hopper-v5' / 'demos.npz'}" in proc.stdout
    assert_clean_error(run_cli("demos", "info", "Hoper-v5"),
                       "Hoper-v5 is neither a file nor an env with shipped demonstrations")
    assert_clean_error(run_cli("demos", "video", "Hoper-v5", "--out", str(tmp_path / "v.gif")),
                       "check the path")
    assert not (tmp_path / "v.gif").exists()


def test_a_recipe_of_astar_demos_rebuilds_them(tmp_path: Path, monkeypatch) -> None:
    from bcgail.experts.recipes import make_recipe

    shipped = load_demos(ASSETS / "KeyDoorRef-8x8-v0" / "demos.npz").first(5)
    meta = {**shipped.metadata, "expert_return": {"mean": 1.0, "std": 0.0, "episodes": 5}}
    recipe = make_recipe(dataclasses.replace(shipped, metadata=meta))
    (tmp_path / "KeyDoorRef-8x8-v0").mkdir()
    (tmp_path / "KeyDoorRef-8x8-v0" / RECIPE_NAME).write_text(json.dumps(recipe))
    monkeypatch.setenv("BCGAIL_DATA", str(tmp_path))
    monkeypatch.setenv("BCGAIL_CACHE", str(tmp_path / "cache"))
    built = load_demos(shipped_demos("KeyDoorRef-8x8-v0"))
    assert np.array_equal(built.observations, shipped.observations)
    assert np.array_equal(built.actions, shipped.actions)
    assert built.metadata["random_return"] == shipped.metadata["random_return"]
