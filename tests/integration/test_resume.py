"""Crash safety: a run killed with SIGKILL resumes from its last checkpoint and finishes
with every iteration exactly once; finished or different runs are never overwritten."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from bcgail.algos.registry import resolve
from bcgail.checkpoint import CHECKPOINT, load_checkpoint
from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.metrics import read_metrics
from bcgail.pipeline.training import check_out_dir

ARGS = ["train", "--algo", "bc-gail", "--env", "Pendulum-v1", "--n-demos", "2",
        "--steps", "12800", "--n-envs", "2", "--n-steps", "256", "--minibatches", "4",
        "--epochs", "2", "--disc-warmup-epochs", "2", "--eval-episodes", "2", "--quiet",
        "--no-tensorboard"]


def command(demos: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "bcgail", *ARGS, "--demos", str(demos), "--out", str(out)]


def checkpoint_iteration(out: Path) -> int:
    try:
        return int(torch.load(out / CHECKPOINT, weights_only=True)["iteration"])
    except (FileNotFoundError, EOFError, RuntimeError):
        return 0


def test_sigkill_then_resume_finishes_with_every_iteration_once(
        pendulum_demos_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(command(pendulum_demos_file, out), stderr=subprocess.PIPE)
    deadline = time.time() + 240
    while checkpoint_iteration(out) < 5 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = checkpoint_iteration(out)
    assert 5 <= killed_at < 25
    assert not (out / "final.json").exists()
    before = read_metrics(out / "metrics.csv")[:killed_at]

    done = subprocess.run(command(pendulum_demos_file, out), capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    iterations = [int(r["iteration"]) for r in read_metrics(out / "metrics.csv")]
    assert iterations == list(range(25))  # 12800 / 512 iterations, none missing or doubled
    # It resumed rather than started over: the checkpointed rows are untouched.
    assert read_metrics(out / "metrics.csv")[:killed_at] == before
    steps = [int(r["env_steps"]) for r in read_metrics(out / "metrics.csv")]
    assert steps == [512 * (i + 1) for i in range(25)]
    final = json.loads((out / "final.json").read_text())
    assert final["env_steps"] == 12800
    assert load_checkpoint(out / CHECKPOINT)["iteration"] == 25
    # No temporary file of an atomic write is left behind.
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]

    again = subprocess.run(command(pendulum_demos_file, out), capture_output=True, text=True)
    assert again.returncode == 2 and "already holds a finished run" in again.stderr


def test_resume_refuses_a_different_config(pendulum_demos_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    # An unfinished run: its config and nothing else.
    from bcgail.algos.registry import resolve
    from bcgail.cli import _config_from_args, build_parser

    args = build_parser().parse_args([*ARGS, "--demos", str(pendulum_demos_file)])
    # A run saves its resolved config (the method's implied settings filled in).
    saved, _ = resolve(_config_from_args(args, "bc-gail"))
    (out / "config.json").write_text(json.dumps(saved.to_dict()))
    changed = command(pendulum_demos_file, out)
    changed[changed.index("--steps") + 1] = "25600"
    proc = subprocess.run(changed, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "different config (steps)" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]


def test_a_run_from_before_a_new_setting_resumes_while_that_setting_is_at_its_default(
        pendulum_demos_file: Path, tmp_path: Path) -> None:
    config, _ = resolve(TrainConfig(algo="bc-gail", env="Pendulum-v1",
                                    demos=str(pendulum_demos_file)))
    out = tmp_path / "run"
    out.mkdir()
    old = config.to_dict()
    del old["disc_actions"], old["lr_horizon"]  # settings this run's bcgail did not have
    (out / "config.json").write_text(json.dumps(old))
    assert check_out_dir(out, config) is True
    # Asking for a non-default value of a missing setting is a different run.
    with pytest.raises(UserError, match=r"different config \(disc_actions\)"):
        check_out_dir(out, dataclasses.replace(config, disc_actions="sampled"))


def test_a_checkpoint_interval_writes_fewer_checkpoints_and_a_cut_run_still_resumes(
        pendulum_demos_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from bcgail.pipeline import training

    saved: list[int] = []
    save = training.save_checkpoint

    def counting_save(path, state):  # type: ignore[no-untyped-def]
        saved.append(int(state["iteration"]))
        save(path, state)

    monkeypatch.setattr(training, "save_checkpoint", counting_save)
    config = TrainConfig(algo="bc-gail", env="Pendulum-v1", demos=str(pendulum_demos_file),
                         n_demos=2, steps=2560, n_envs=2, n_steps=256, minibatches=4,
                         epochs=1, disc_warmup_epochs=1, eval_episodes=1,
                         checkpoint_interval_s=3600.0)
    out = tmp_path / "run"

    def cut_at_3(row: dict) -> None:
        if row["iteration"] == 3:
            raise KeyboardInterrupt  # the session ends: nothing checkpointed yet

    with pytest.raises(KeyboardInterrupt):
        training.run(training.prepare(config, out), cut_at_3, tensorboard=False)
    assert saved == [] and not (out / CHECKPOINT).exists()
    assert len(read_metrics(out / "metrics.csv")) == 4  # rows 0-3, past any checkpoint
    training.run(training.prepare(config, out), tensorboard=False)
    # Only the last iteration wrote one; the rerun dropped the cut run's rows first.
    assert saved == [5]
    assert [int(r["iteration"]) for r in read_metrics(out / "metrics.csv")] == list(range(5))
    with pytest.raises(UserError, match="checkpoint_interval_s"):
        TrainConfig(checkpoint_interval_s=-1.0).validate()
