"""The grid world through the command line: A* demos, training with the grid's defaults."""

from __future__ import annotations

import json
from pathlib import Path

from bcgail.data.demonstrations import load_demos
from tests.conftest import assert_clean_error, bcgail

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
        # The grid's defaults: each method's learner (REINFORCE for the RL baseline, PPO
        # for the rest), GAIL's log D with one output per action added to the env reward.
        learner = "reinforce" if algo == "reinforce" else "ppo"
        assert config["learner"] == learner and config["normalize_reward"] is False
        assert config["critic"] == "logd" and config["disc_action_input"] == "head"
        assert config["epochs"] == (1 if algo == "reinforce" else 4)
        assert config["encoder"] == "ego-mlp" and config["checkpoint_interval_s"] == 30.0
        final = json.loads((out / "final.json").read_text())
        # An episode's return is its success, 0 or 1: the mean is the success rate.
        assert len(final["returns"]) == 2 and set(final["returns"]) <= {0.0, 1.0}
        assert final["return_mean"] == sum(final["returns"]) / 2
        assert final["env_steps"] == 512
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


def test_reference_task_demos_preset_and_critic_warmup(tmp_path: Path) -> None:
    demos = tmp_path / "ref.npz"
    proc = bcgail("demos", "collect", "--planner", "astar", "--env", "KeyDoorRef-8x8-v0",
                  "--episodes", "10", "--out", str(demos))
    assert proc.returncode == 0, proc.stderr
    d = load_demos(demos)
    assert d.metadata["env_id"] == "KeyDoorRef-8x8-v0"
    assert d.episode_returns.tolist() == [1.0] * 10
    assert 5 not in d.actions.tolist()  # the key opens the door: the planner never toggles
    out = tmp_path / "gail"
    proc = bcgail("train", "--algo", "bc-pretrain-gail", "--env", "KeyDoorRef-8x8-v0",
                  "--demos", str(demos), "--n-demos", "10", "--steps", "768",
                  "--set", "preset=hsp", "--n-envs", "8", "--n-steps", "32",
                  "--disc-warmup-iterations", "2", "--disc-warmup-epochs", "3",
                  "--disc-epochs", "2", "--bc-epochs", "2", "--set", "gae_lambda=0.9",
                  "--out", str(out), "--eval-episodes", "2", "--quiet", "--no-tensorboard")
    assert proc.returncode == 0, proc.stderr
    config = json.loads((out / "config.json").read_text())
    # The preset's reference learner, the flags over it, GAE kept for REINFORCE.
    assert config["preset"] == "hsp" and config["optimizer"] == "rmsprop"
    assert config["lr_schedule"] == "constant" and config["gamma"] == 1.0
    assert config["normalize_advantages"] is False and config["minibatches"] == 1
    assert config["value_coef"] == 0.1 and config["entropy_coef"] == 0.0
    assert config["learner"] == "reinforce" and config["gae_lambda"] == 0.9
    assert config["n_envs"] == 8 and config["n_steps"] == 32
    lines = (out / "metrics.csv").read_text().splitlines()
    rows = [dict(zip(lines[0].split(","), line.split(","))) for line in lines[1:]]
    assert len(rows) == 3
    # The critic gap is logged every iteration; the lr stays at 1e-3 (constant).
    assert all(r["critic_gap"] not in ("", None) for r in rows)
    assert all(float(r["lr"]) == 1e-3 for r in rows)
    # Reinforce without a lambda is Monte-Carlo again.
    out2 = tmp_path / "rf"
    proc = bcgail("train", "--algo", "reinforce", "--env", "KeyDoorRef-8x8-v0", "--steps",
                  "256", "--set", "preset=hsp", "--out", str(out2), *GRID_TINY)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out2 / "config.json").read_text())["gae_lambda"] == 1.0
    assert_clean_error(bcgail("train", "--env", "KeyDoor-8x8-v0", "--set", "preset=nope",
                              "--out", str(tmp_path / "x")), "unknown preset")
    assert_clean_error(bcgail("train", "--env", "KeyDoor-8x8-v0", "--set",
                              "optimizer=sgd", "--out", str(tmp_path / "x")),
                       "optimizer must be one of")
