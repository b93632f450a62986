"""The command line: bad input gets one ``error:`` line, exit status 2, nothing written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import assert_clean_error, bcgail

TINY = ["--n-envs", "2", "--n-steps", "256", "--minibatches", "2", "--epochs", "1",
        "--eval-episodes", "1", "--quiet", "--no-tensorboard"]


@pytest.fixture
def tiny_expert(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("expert") / "e"
    proc = bcgail("expert", "train", "--env", "Pendulum-v1", "--steps", "512", "--seed", "1",
                  "--out", str(out), *TINY)
    assert proc.returncode == 0, proc.stderr
    return out


def test_expert_collect_info_train_eval_end_to_end(tiny_expert: Path, tmp_path: Path) -> None:
    demos = tmp_path / "d.npz"
    proc = bcgail("demos", "collect", "--expert", str(tiny_expert), "--env", "Pendulum-v1",
                  "--episodes", "3", "--random-episodes", "2", "--out", str(demos))
    assert proc.returncode == 0, proc.stderr
    assert "3 episodes, 600 transitions" in proc.stdout
    info = bcgail("demos", "info", str(demos), "--json")
    summary = json.loads(info.stdout)
    assert summary["episodes"] == 3 and summary["transitions"] == 600
    assert summary["random_return"]["episodes"] == 2
    run = tmp_path / "run"
    proc = bcgail("train", "--algo", "bc-gail", "--env", "Pendulum-v1", "--demos", str(demos),
                  "--n-demos", "2", "--steps", "512", "--seed", "0", "--out", str(run),
                  "--disc-warmup-epochs", "2", *TINY)
    assert proc.returncode == 0, proc.stderr
    assert "expert-normalised score" in proc.stdout
    final = json.loads((run / "final.json").read_text())
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "bc-gail" and config["n_demos"] == 2 and config["steps"] == 512
    proc = bcgail("eval", "--run", str(run), "--episodes", "2")
    assert proc.returncode == 0, proc.stderr
    assert "over 2 episodes" in proc.stdout and "normalised score" in proc.stdout
    assert final["episodes"] == 1
    # Recorded with mean actions: the expert's sampled-action return rides along (the same
    # starts), and the run is scored against it too.
    anchor = summary["expert_return_sampled"]
    assert anchor["episodes"] == 3
    assert final["expert_return_sampled"] == pytest.approx(anchor["mean"])
    assert final["normalized_score_sampled_expert"] == pytest.approx(
        (final["return_mean"] - final["random_return"])
        / (anchor["mean"] - final["random_return"]))


@pytest.fixture
def demos(pendulum_demos_file: Path) -> str:
    return str(pendulum_demos_file)


BAD_TRAIN = [
    (["--algo", "nope"], "unknown algo"),
    (["--env", "NoSuchEnv-v0"], "unknown environment"),
    (["--steps", "0"], "--steps must be positive"),
    (["--steps", "-5"], "--steps must be positive"),
    (["--n-demos", "0"], "--n-demos must be positive"),
    (["--n-demos", "50"], "holds only 4"),
    (["--alpha", "1.5"], "--alpha must lie in [0, 1]"),
    (["--alpha", "-0.1"], "--alpha must lie in [0, 1]"),
    (["--algo", "gail", "--alpha", "0.5"], "--alpha applies to bc-gail only"),
    (["--half-life", "0"], "--half-life must be positive"),
    (["--half-life", "5", "--half-life-steps", "1000"], "not both"),
    (["--seed", "x"], "is not an integer"),
    (["--lr", "abc"], "is not a number"),
    (["--env", "CartPole-v1"], "are for Pendulum-v1"),
    (["--unknown-flag"], "unrecognized arguments"),
    (["--env-workers", "8"], "--env-workers must be less than --n-envs (8)"),
    (["--learner", "sgd"], "invalid choice"),
    (["--algo", "red", "--frozen-discriminator"], "applies to gail and bc-gail only"),
    (["--algo", "bc", "--learner", "a2c"], "--learner does not apply to bc"),
    (["--algo", "reinforce", "--learner", "ppo"], "always uses the reinforce learner"),
    (["--algo", "gail", "--pretrain-obs", "raw"], "--pretrain-obs applies to bc-pretrain-gail"),
    (["--algo", "bc", "--disc-actions", "sampled"], "--disc-actions applies to methods"),
    (["--steps", "4096", "--lr-horizon", "2048"], "--lr-horizon (2048) must be at least"),
    (["--algo", "bc-gial"], "did you mean 'bc-gail'?"),
    (["--threads", "0"], "--threads must be at least 1, got 0"),
]


@pytest.mark.parametrize("extra, fragment", BAD_TRAIN)
def test_train_refuses_bad_input_and_writes_nothing(extra: list[str], fragment: str,
                                                    demos: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["train", "--env", "Pendulum-v1", "--demos", demos, "--out", str(out), "--quiet"]
    proc = bcgail(*args, *extra)
    assert_clean_error(proc, fragment)
    assert not out.exists()


@pytest.mark.parametrize("make_bad, fragment", [
    (lambda p: p.write_bytes(b""), "is empty"),
    (lambda p: p.write_bytes(b"garbage"), "not an .npz"),
    (lambda p: p.mkdir(), "not a file"),
    (lambda p: None, "does not exist"),
])
def test_train_refuses_bad_demos_files(make_bad, fragment: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    make_bad(bad)
    out = tmp_path / "run"
    proc = bcgail("train", "--env", "Pendulum-v1", "--demos", str(bad), "--out", str(out))
    assert_clean_error(proc, fragment)
    assert not out.exists()


def test_train_refuses_non_empty_out(demos: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    proc = bcgail("train", "--env", "Pendulum-v1", "--demos", demos, "--out", str(out))
    assert_clean_error(proc, "is not empty")
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_other_commands_refuse_bad_input(tmp_path: Path, demos: str) -> None:
    assert_clean_error(bcgail("demos", "info", str(tmp_path / "missing.npz")), "does not exist")
    assert_clean_error(bcgail("eval", "--run", str(tmp_path)), "cannot read")
    assert_clean_error(bcgail("demos", "collect", "--expert", str(tmp_path / "x"), "--env",
                              "Pendulum-v1", "--episodes", "2", "--out",
                              str(tmp_path / "o.npz")), "is not a directory")
    assert_clean_error(bcgail("demos", "collect", "--expert", str(tmp_path), "--env", "Nope-v9",
                              "--episodes", "2", "--out", str(tmp_path / "o.npz")),
                       "unknown environment")
    assert_clean_error(bcgail("expert", "train", "--env", "Pendulum-v1", "--steps", "0",
                              "--out", str(tmp_path / "e")), "--steps must be positive")
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "e").exists()


def test_out_under_a_file_is_refused(demos: str, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = bcgail("train", "--env", "Pendulum-v1", "--demos", demos, "--out",
                  str(blocker / "run"))
    assert_clean_error(proc, "cannot create")
    proc = bcgail("demos", "collect", "--expert", str(tmp_path), "--env", "Pendulum-v1",
                  "--episodes", "1", "--out", str(blocker / "d.npz"))
    assert_clean_error(proc, "cannot create")
    assert blocker.read_text() == "x"


def test_a_closed_pipe_ends_a_listing_quietly(tmp_path: Path) -> None:
    # `bcgail run SUITE --list | head -1`: the reader leaves before the writer is done.
    proc = subprocess.Popen([sys.executable, "-m", "bcgail", "run", "paper-mujoco", "--out",
                             str(tmp_path / "s"), "--list"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and "Traceback" not in err and err == ""


def test_a_suite_lists_without_an_out_dir_but_runs_only_with_one(tmp_path: Path) -> None:
    listed = bcgail("run", "tiny", "--list", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    lines = listed.stdout.splitlines()
    assert lines[0] == "CartPole-v1/ppo/seed0  algo=ppo steps=2048"
    assert "CartPole-v1/a2c/seed0  algo=ppo learner=a2c steps=2048" in lines
    assert_clean_error(bcgail("run", "tiny", cwd=tmp_path), "needs --out DIR")
    assert list(tmp_path.iterdir()) == []
