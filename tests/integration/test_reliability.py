"""Reliability with real processes: one writer per run and per suite directory, a spare
checkpoint behind a damaged latest one, a full disk during a checkpoint write, and a
suite runner killed with SIGKILL."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from bcgail.pipeline import training
from bcgail.utils.atomic import write_json_atomic
from bcgail.checkpoint import CHECKPOINT, PREVIOUS, load_checkpoint
from bcgail.cli import _config_from_args, build_parser
from bcgail.utils.locks import LOCK_FILE, release_dir
from bcgail.metrics import read_metrics
from bcgail.pipeline.runner import config_file
from bcgail.pipeline.suite import load_suite
from tests.conftest import assert_clean_error, bcgail

# PPO on CartPole: 256 env steps per iteration, a few hundredths of a second each.
TRAIN = ["train", "--algo", "ppo", "--env", "CartPole-v1", "--n-envs", "2", "--n-steps",
         "128", "--minibatches", "2", "--epochs", "1", "--eval-episodes", "1", "--quiet",
         "--no-tensorboard"]

SUITE = """
name = "rel"
description = "reliability"
seeds = [0, 1]
[defaults]
steps = {steps}
n_envs = 2
n_steps = 128
epochs = 1
minibatches = 2
eval_episodes = 1
[[tasks]]
env = "CartPole-v1"
[[methods]]
name = "ppo"
algo = "ppo"
"""


def train_command(out: Path, steps: int) -> list[str]:
    return [sys.executable, "-m", "bcgail", *TRAIN, "--steps", str(steps), "--out", str(out)]


def iterations(run: Path) -> list[int]:
    return [int(r["iteration"]) for r in read_metrics(run / "metrics.csv")]


def checkpoint_iteration(run: Path) -> int:
    try:
        return int(load_checkpoint(run / CHECKPOINT)["iteration"])
    except Exception:  # noqa: BLE001 - not written yet
        return 0


def wait_for(condition: Callable[[], bool], what: str, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def messages(proc: subprocess.CompletedProcess) -> list[str]:
    """Its stderr lines but the ``start:`` line that names what `bcgail train` runs."""
    return [ln for ln in proc.stderr.strip().splitlines() if not ln.startswith("start: ")]


def assert_one_error(proc: subprocess.CompletedProcess, fragment: str) -> None:
    """Exit 2 and one ``error:`` line containing ``fragment``, after the start line."""
    assert proc.returncode == 2, proc.stderr
    lines = messages(proc)
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert fragment in lines[0], lines[0]
    assert "Traceback" not in proc.stderr


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` with its size and modification time."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def processes_naming(text: str) -> list[int]:
    """Pids of live processes whose command line contains ``text``."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if text.encode() in cmdline.read_bytes():
                pids.append(int(cmdline.parent.name))
        except OSError:
            pass
    return pids


@pytest.fixture
def group_reaper() -> Iterator[list[int]]:
    """Process groups started by a test, killed at its end whatever happened."""
    groups: list[int] = []
    yield groups
    for pgid in groups:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_a_second_train_on_the_same_out_is_refused_and_changes_nothing(
        tmp_path: Path, group_reaper: list[int]) -> None:
    out = tmp_path / "run"
    first = subprocess.Popen(train_command(out, 2560), stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    group_reaper.append(first.pid)
    wait_for(lambda: (out / "config.json").is_file(), "the first run to start")
    os.killpg(first.pid, signal.SIGSTOP)  # freeze it so that any change is the second's
    try:
        before = tree(out)
        second = bcgail(*TRAIN, "--steps", "2560", "--out", str(out))
        assert_clean_error(second, f"--out {out} is in use by another bcgail process "
                                   f"(pid {first.pid})")
        assert "wait for it to finish or stop it, or pass another --out" in second.stderr
        assert tree(out) == before
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    assert first.wait(timeout=120) == 0, first.stderr.read()
    assert iterations(out) == list(range(10))  # the first run alone wrote every row
    # Finished: the lock is free, and the finished run (not the lock) refuses a writer.
    assert_clean_error(bcgail(*TRAIN, "--steps", "2560", "--out", str(out)),
                       "already holds a finished run")


def test_a_directory_holding_only_the_lock_file_is_a_fresh_run(tmp_path: Path) -> None:
    # What a run killed between taking its lock and writing its config leaves behind.
    out = tmp_path / "run"
    out.mkdir()
    (out / LOCK_FILE).write_text("12345\n")
    proc = bcgail(*TRAIN, "--steps", "512", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert iterations(out) == [0, 1]


def test_a_second_runner_on_the_same_suite_dir_is_refused_and_changes_nothing(
        tmp_path: Path, group_reaper: list[int]) -> None:
    suite = tmp_path / "rel.toml"
    suite.write_text(SUITE.format(steps=1280))
    out = tmp_path / "suite"
    cmd = [sys.executable, "-m", "bcgail", "run", str(suite), "--out", str(out),
           "--workers", "1"]
    first = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    group_reaper.append(first.pid)
    wait_for(lambda: (out / "CartPole-v1/ppo/seed0/config.json").is_file(),
             "the first runner's first run to start")
    os.killpg(first.pid, signal.SIGSTOP)  # the runner and its run
    try:
        before = tree(out)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert_clean_error(second, f"--out {out} is in use by another bcgail process "
                                   f"(pid {first.pid})")
        assert tree(out) == before
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    _, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    assert "2/2 runs done, 0 failed" in err
    for seed in (0, 1):
        assert iterations(out / f"CartPole-v1/ppo/seed{seed}") == list(range(5))


def interrupted_run(out: Path, at: int) -> None:
    """A run of 10 iterations stopped once iteration ``at`` is checkpointed (in-process)."""
    args = build_parser().parse_args([*TRAIN, "--steps", "2560"])
    prep = training.prepare(_config_from_args(args, "ppo"), out)

    def stop(row: dict) -> None:
        if row["iteration"] == at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        training.run(prep, stop, tensorboard=False)
    release_dir(out)  # as the end of the process would, so the CLI below may take it


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_a_truncated_checkpoint_resumes_from_the_previous_one(tmp_path: Path) -> None:
    out = tmp_path / "run"
    interrupted_run(out, at=3)
    assert load_checkpoint(out / CHECKPOINT)["iteration"] == 4
    assert load_checkpoint(out / PREVIOUS)["iteration"] == 3
    before = read_metrics(out / "metrics.csv")
    assert [int(r["iteration"]) for r in before] == [0, 1, 2, 3]
    truncate(out / CHECKPOINT)

    proc = bcgail(*TRAIN, "--steps", "2560", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    lines = messages(proc)
    assert len(lines) == 1, proc.stderr
    # (torch reports a cut zip file as an OSError or a RuntimeError, by where it is cut)
    assert re.fullmatch(r"warning: checkpoint\.pt is unreadable \(\w+Error: .+\); resuming "
                        r"from checkpoint\.prev\.pt at iteration 3", lines[0]), lines[0]
    # Iteration 3 ran again from the spare checkpoint, its first row dropped, none doubled.
    assert iterations(out) == list(range(10))
    assert read_metrics(out / "metrics.csv")[:3] == before[:3]
    assert json.loads((out / "final.json").read_text())["env_steps"] == 2560
    assert load_checkpoint(out / CHECKPOINT)["iteration"] == 10
    assert load_checkpoint(out / PREVIOUS)["iteration"] == 9


def test_two_unreadable_checkpoints_stop_with_one_error(tmp_path: Path) -> None:
    out = tmp_path / "run"
    interrupted_run(out, at=3)
    truncate(out / CHECKPOINT)
    truncate(out / PREVIOUS)
    before = tree(out)
    del before[LOCK_FILE]  # where the refused process wrote its pid while holding the lock
    proc = bcgail(*TRAIN, "--steps", "2560", "--out", str(out))
    assert_clean_error(proc, f"{out / CHECKPOINT} is unreadable (")
    assert re.search(r"Error: .+\) and checkpoint\.prev\.pt is unreadable \(\w+Error: ",
                     proc.stderr), proc.stderr
    assert proc.stderr.strip().endswith("delete the run directory to start afresh")
    after = tree(out)
    del after[LOCK_FILE]
    assert after == before  # the metrics were not truncated, nothing else was written


# Runs the command line with the checkpoint writes failing as on a full disk from the
# `fail_at`-th one on: half the bytes reach the temporary file, then ENOSPC.
FULL_DISK = """
import errno, sys
from pathlib import Path
import bcgail.checkpoint as ck
from bcgail.cli import main

fail_at, calls, real = int(sys.argv[1]), [0], ck._write_bytes

def full(path: Path, data: bytes) -> None:
    if path.name.startswith(".checkpoint.pt."):
        calls[0] += 1
        if calls[0] >= fail_at:
            real(path, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
    real(path, data)

ck._write_bytes = full
sys.exit(main(sys.argv[2:]))
"""


def test_a_full_disk_during_a_checkpoint_keeps_the_last_good_one(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", FULL_DISK, "5", *TRAIN, "--steps", "2560",
                           "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert_one_error(proc, f"no space left on device writing {out / CHECKPOINT}; the last "
                             "good checkpoint (iteration 4) is kept: free some space and "
                             "rerun the same command to resume")
    assert load_checkpoint(out / CHECKPOINT)["iteration"] == 4
    assert load_checkpoint(out / PREVIOUS)["iteration"] == 4  # linked before the write
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    assert iterations(out) == [0, 1, 2, 3, 4]  # row 4 was logged before its checkpoint
    assert not (out / "final.json").exists()
    # Space freed: the same command resumes and every iteration is there once.
    done = bcgail(*TRAIN, "--steps", "2560", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert iterations(out) == list(range(10))


def test_a_full_disk_before_any_checkpoint_says_so(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", FULL_DISK, "1", *TRAIN, "--steps", "2560",
                           "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert_one_error(proc, "no checkpoint was written yet")
    assert not (out / CHECKPOINT).exists()


def write_suite(tmp_path: Path, steps: int) -> Path:
    path = tmp_path / "rel.toml"
    path.write_text(SUITE.format(steps=steps))
    return path


def test_sigkill_of_the_runner_kills_its_runs_and_a_rerun_finishes_each_once(
        tmp_path: Path, group_reaper: list[int]) -> None:
    suite = write_suite(tmp_path, 12800)  # 50 iterations per run
    out = tmp_path / "suite"
    cmd = [sys.executable, "-m", "bcgail", "run", str(suite), "--out", str(out),
           "--workers", "2"]
    runner = subprocess.Popen(cmd, stderr=subprocess.DEVNULL, start_new_session=True)
    group_reaper.append(runner.pid)
    runs = [out / f"CartPole-v1/ppo/seed{s}" for s in (0, 1)]
    wait_for(lambda: all(checkpoint_iteration(r) >= 3 for r in runs), "both runs to train")
    assert runner.poll() is None
    os.kill(runner.pid, signal.SIGKILL)  # the runner only, as the OOM killer would
    runner.wait()
    # The kernel kills its runs with it: none trains on as an orphan.
    wait_for(lambda: not processes_naming(str(out)), "the runs to die with the runner", 10)
    killed_at = [checkpoint_iteration(r) for r in runs]
    assert all(3 <= k < 50 for k in killed_at), killed_at

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "2/2 runs done, 0 failed" in again.stderr
    for run in runs:
        assert iterations(run) == list(range(50))
        assert json.loads((run / "final.json").read_text())["env_steps"] == 12800
    for s in (0, 1):
        log = (out / f"logs/CartPole-v1/ppo/seed{s}.log").read_text()
        assert log.count("--- start") == 2 and "--- waiting" not in log


def test_a_rerun_waits_for_a_run_still_held_by_an_orphan(
        tmp_path: Path, group_reaper: list[int]) -> None:
    # An orphan as a killed runner leaves where the kernel cannot stop it: the child
    # command, started without a runner to die with.
    suite_path = write_suite(tmp_path, 7680)  # 30 iterations per run
    out = tmp_path / "suite"
    spec = load_suite(str(suite_path)).runs[0]
    write_json_atomic(config_file(out, spec), spec.config.to_dict())
    run0 = out / spec.key
    orphan = subprocess.Popen([sys.executable, "-m", "bcgail.pipeline.runner",
                               str(config_file(out, spec)), str(run0)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              start_new_session=True,
                              env={k: v for k, v in os.environ.items()
                                   if k != "BCGAIL_RUNNER_PID"})
    group_reaper.append(orphan.pid)
    wait_for(lambda: (run0 / "config.json").is_file(), "the orphan to start")
    os.killpg(orphan.pid, signal.SIGSTOP)  # keep it unfinished until the runner has seen it

    runner = subprocess.Popen([sys.executable, "-m", "bcgail", "run",
                               str(suite_path), "--out", str(out), "--workers", "2"],
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
    group_reaper.append(runner.pid)
    log0_path = out / f"logs/{spec.key}.log"
    wait_for(lambda: log0_path.is_file() and "--- waiting" in log0_path.read_text(),
             "the runner to find the orphan's lock")
    wait_for(lambda: (out / "CartPole-v1/ppo/seed1/final.json").is_file(),
             "the runner to finish the other run")
    assert runner.poll() is None  # still waiting for the orphan's run
    os.killpg(orphan.pid, signal.SIGCONT)
    _, err = runner.communicate(timeout=120)
    assert runner.returncode == 0, err
    assert "2/2 runs done, 0 failed" in err
    assert orphan.wait(timeout=60) == 0, orphan.stderr.read()
    log0 = log0_path.read_text()
    assert "--- waiting" in log0 and "not started twice" in log0
    assert "--- start" not in log0  # the runner never started a second copy
    assert (out / "logs/CartPole-v1/ppo/seed1.log").read_text().count("--- start") == 1
    for run in (run0, out / "CartPole-v1/ppo/seed1"):
        assert iterations(run) == list(range(30))
