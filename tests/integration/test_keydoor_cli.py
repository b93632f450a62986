"""The grid world through the command line: A* demos, training with the grid's defaults."""

from __future__ import annotations

import json
from pathlib import Path

from bcgail.data.demonstrations import load_demos
from tests.integration.test_cli import assert_clean_error, bcgail

GRID_TINY = ["--n-envs", "8", "--n-steps", "16", "--eval-episodes", "2", "--quiet",
             "--no-tensorboard"]


def test_astar_demos_then_each_grid_method(tmp_path: Path) -> None:
    demos = tmp_path / "kd.npz"
    proc = bcgail("demos", "collect", "--planner", "astar", "--env", "KeyDoor-8x8-v0",
                  "--episodes", "12", "--out", str(demos))
    assert proc.returncode == 0, proc.stderr
    d = load_demos(demos)
    assert d.n_episodes == 12 and d.episode_returns.tolist() == [1.0] * 12
    assert d.observations.shape[1:] == (8, 8) and d.actions.dtype.kind == "i"
    for algo, extra in (("reinforce", []), ("gail", []), ("bc-gail", []),
                        ("bc-gail", ["--alpha", "1"]), ("bc-pretrain-gail", ["--bc-epochs", "3"])):
        out = tmp_path / f"{algo}{len(extra)}"
        proc = bcgail("train", "--algo", algo, "--env", "KeyDoor-8x8-v0", "--demos", str(demos),
                      "--n-demos", "12", "--steps", "512", "--out", str(out), *GRID_TINY, *extra)
        assert proc.returncode == 0, proc.stderr
        config = json.loads((out / "config.json").read_text())
        # The grid's defaults: REINFORCE, a Wasserstein critic added to the env reward.
        assert config["learner"] == "reinforce" and config["normalize_reward"] is False
        assert config["critic"] == "wasserstein" and config["epochs"] == 1
        assert config["encoder"] == "conv"
        final = json.loads((out / "final.json").read_text())
        assert 0.0 <= final["return_mean"] <= 1.0 and final["env_steps"] == 512
        header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
        assert "critic_gap" in header


def test_grid_refusals(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert_clean_error(bcgail("train", "--algo", "reinforce", "--learner", "ppo", "--env",
                              "KeyDoor-8x8-v0", "--out", str(out)), "always uses the reinforce")
    assert_clean_error(bcgail("demos", "collect", "--planner", "astar", "--env", "CartPole-v1",
                              "--episodes", "2", "--out", str(tmp_path / "x.npz")),
                       "plans in the Key-Door grid world")
    assert_clean_error(bcgail("train", "--env", "KeyDoor-8x8-v0", "--critic", "nope",
                              "--out", str(out)), "invalid choice")
    assert_clean_error(bcgail("train", "--env", "KeyDoor-8x8-v0", "--imitation-coef", "0",
                              "--out", str(out)), "--imitation-coef must be a positive")
    assert_clean_error(bcgail("train", "--env", "CartPole-v1", "--algo", "reinforce", "--encoder",
                              "conv", "--out", str(out)), "--encoder conv needs a 2-D grid")
    assert not out.exists() and not (tmp_path / "x.npz").exists()
