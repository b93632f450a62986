"""What a user meets: the start line, plain logs, --set / --config / --version, runs
that travel (eval of a copied run, --json, --video), BC progress, fast algo typos."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

from tests.conftest import assert_clean_error, bcgail

# A few quick iterations on Pendulum with the test's own demos.
TINY = ["--n-envs", "2", "--n-steps", "256", "--minibatches", "2", "--epochs", "1",
        "--eval-episodes", "2", "--no-tensorboard", "--disc-warmup-epochs", "2"]


@pytest.fixture(scope="module")
def pendulum_run(pendulum_demos_file: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    out = tmp_path_factory.mktemp("run") / "r"
    proc = bcgail("train", "--algo", "bc-gail", "--env", "Pendulum-v1", "--demos",
                  str(pendulum_demos_file), "--steps", "1000", "--log-every", "2",
                  "--out", str(out), *TINY)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_start_line_and_plain_logs(pendulum_run: tuple, pendulum_demos_file: Path) -> None:
    out, proc = pendulum_run
    lines = proc.stderr.splitlines()
    assert lines[0] == (
        f"start: bc-gail on Pendulum-v1 | demos {pendulum_demos_file} (4 of 4 trajectories) | "
        "1,024 steps = 2 iterations x 512 (2 envs x 256 steps) [1,000 rounded up to whole "
        f"iterations] | seed 0 | out {out} | 1 torch thread")
    # stderr is a pipe here: plain lines, no carriage returns, one per 2 iterations.
    assert "\r" not in proc.stderr
    iters = [line for line in lines if line.startswith("iter ")]
    assert len(iters) == 1 and iters[0].startswith("iter 2/2  steps 1,024/1,024 (100.0 %)")
    assert "evaluating: 2 episodes ..." in lines
    assert any(line.startswith("evaluated 2 episodes in ") for line in lines)
    config = json.loads((out / "config.json").read_text())
    assert config["provenance"]["bcgail_version"] == "0.1.0"
    assert len(config["provenance"]["git_commit"]) == 40


def test_threads_are_the_runs_own_and_said_on_the_start_line(pendulum_demos_file: Path,
                                                             tmp_path: Path) -> None:
    out = tmp_path / "r"
    proc = bcgail("train", "--algo", "bc-gail", "--env", "Pendulum-v1", "--demos",
                  str(pendulum_demos_file), "--steps", "512", "--threads", "2", "--out",
                  str(out), *TINY)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines()[0].endswith(f"out {out} | 2 torch threads")
    assert json.loads((out / "config.json").read_text())["threads"] == 2


def test_config_reruns_a_saved_run_exactly(pendulum_run: tuple, tmp_path: Path) -> None:
    out, _ = pendulum_run
    again = tmp_path / "again"
    proc = bcgail("train", "--config", str(out / "config.json"), "--out", str(again),
                  "--no-tensorboard", "--quiet")
    assert proc.returncode == 0, proc.stderr
    a, b = (json.loads((d / "config.json").read_text()) for d in (out, again))
    a.pop("provenance"), b.pop("provenance")
    assert a == b
    strip = [line.split(",")[:12] for line in (out / "metrics.csv").read_text().splitlines()]
    assert strip == [line.split(",")[:12]
                     for line in (again / "metrics.csv").read_text().splitlines()]
    # A flag and a --set given with --config win over the file; the rest stays.
    third = tmp_path / "third"
    proc = bcgail("train", "--config", str(out), "--seed", "0", "--set", "gamma=0.9",
                  "--set", "steps=512", "--out", str(third), "--no-tensorboard", "--quiet")
    assert proc.returncode == 0, proc.stderr
    c = json.loads((third / "config.json").read_text())
    assert (c["gamma"], c["steps"], c["n_envs"], c["seed"]) == (0.9, 512, 2, 0)


def test_resume_is_not_broken_by_provenance(pendulum_demos_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "r"
    args = ["train", "--algo", "gail", "--env", "Pendulum-v1", "--demos",
            str(pendulum_demos_file), "--steps", "1024", "--out", str(out), "--quiet", *TINY]
    assert bcgail(*args).returncode == 0
    (out / "final.json").unlink()  # as if killed before the end: an unfinished run
    config = json.loads((out / "config.json").read_text())
    config["provenance"] = {"bcgail_version": "0.0.1", "git_commit": "0" * 40}
    (out / "config.json").write_text(json.dumps(config))
    proc = bcgail(*args)
    assert proc.returncode == 0, proc.stderr
    assert "(resuming its last checkpoint)" in proc.stderr


@pytest.mark.parametrize("extra, fragment", [
    (["--set", "gama=0.9"], "unknown setting 'gama'; did you mean 'gamma'?"),
    (["--set", "gamma=1.5"], "--set gamma must lie in [0, 1], got 1.5"),
    (["--set", "clip=x"], "--set clip=x: clip is a number, not 'x'"),
    (["--config", "nope.json"], "--config: cannot read nope.json"),
    (["--algo", "bc-gial"], "unknown algo 'bc-gial'; did you mean 'bc-gail'?"),
])
def test_bad_settings_are_one_error_line(extra: list[str], fragment: str,
                                         tmp_path: Path) -> None:
    out = tmp_path / "never"
    assert_clean_error(bcgail("train", *extra, "--out", str(out), cwd=tmp_path), fragment)
    assert not out.exists()


def test_algo_typo_fails_before_torch_loads(tmp_path: Path) -> None:
    start = time.perf_counter()
    proc = bcgail("train", "--algo", "gial", "--out", str(tmp_path / "x"))
    elapsed = time.perf_counter() - start
    assert_clean_error(proc, "did you mean 'gail'?")
    # Without torch the whole process takes a few tenths of a second; importing torch
    # and the envs alone took 1.4 s on the 2-core machine. Generous for a busy CI box.
    assert elapsed < 1.2, elapsed


def test_version_and_help_show_what_runs() -> None:
    proc = bcgail("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("bcgail 0.1.0 (git ")
    # argparse wraps at hyphens: join the lines and undo "Key-\\nDoor".
    text = " ".join(bcgail("train", "--help").stdout.split()).replace("Key- Door", "Key-Door")
    # The grid's imitation weight is MuJoCo's (1.0), so no Key-Door value follows it.
    assert "(critics wasserstein, logd and potential) (1.0)" in text
    assert "(bce; Key-Door: logd)" in text
    assert "parallel envs (8; Key-Door: 64)" in text
    settings = bcgail("train", "--help-settings").stdout
    assert "  disc_lr (float; 0.001)" in settings.splitlines()


def test_copied_run_evaluates_with_its_final_anchors(pendulum_run: tuple,
                                                     tmp_path: Path) -> None:
    out, _ = pendulum_run
    copy = tmp_path / "copied"
    shutil.copytree(out, copy)
    config = json.loads((copy / "config.json").read_text())
    config["demos"] = "/elsewhere/on/another/machine/demos.npz"
    (copy / "config.json").write_text(json.dumps(config))
    proc = bcgail("eval", str(copy), "--episodes", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    record = json.loads(proc.stdout)
    final = json.loads((out / "final.json").read_text())
    assert record["anchors_from"] == str(copy / "final.json")
    assert (record["expert_return"], record["random_return"]) == \
        (final["expert_return"], final["random_return"])
    assert len(record["returns"]) == 3 and len(record["lengths"]) == 3
    assert all(length == 200 for length in record["lengths"])  # Pendulum's time limit
    assert record["return_mean"] == pytest.approx(sum(record["returns"]) / 3)
    legacy = bcgail("eval", "--run", str(copy), "--episodes", "1")
    assert legacy.returncode == 0 and "expert-normalised score" in legacy.stdout


def test_eval_refuses_bad_video_and_missing_run(pendulum_run: tuple, tmp_path: Path) -> None:
    out, _ = pendulum_run
    assert_clean_error(bcgail("eval", str(out), "--video", str(tmp_path / "v.avi")),
                       "name an .mp4 or a .gif file")
    assert_clean_error(bcgail("eval"), "name the run to evaluate")
    assert_clean_error(bcgail("eval", str(out), "--video", str(tmp_path / "v.gif"),
                              "--video-max-frames", "0"), "--video-max-frames must be positive")
    assert not (tmp_path / "v.avi").exists() and not (tmp_path / "v.gif").exists()


def test_keydoor_video_is_drawn_from_the_grid(tmp_path: Path) -> None:
    # Key-Door frames come from the observation, no GL needed: a quick BC policy.
    run = tmp_path / "kd"
    proc = bcgail("train", "--algo", "bc", "--env", "KeyDoor-8x8-v0", "--n-demos", "10",
                  "--bc-epochs", "2", "--eval-episodes", "1", "--out", str(run),
                  "--no-tensorboard", "--quiet")
    assert proc.returncode == 0, proc.stderr
    gif = tmp_path / "kd.gif"
    proc = bcgail("eval", str(run), "--episodes", "1", "--video", str(gif))
    assert proc.returncode == 0, proc.stderr
    import imageio.v3 as iio

    frames = iio.imread(gif)
    assert frames.shape[1:3] == (8 * 24, 8 * 24)  # 8 x 8 cells of 24 pixels
    length = json.loads(bcgail("eval", str(run), "--episodes", "1", "--json").stdout)["lengths"][0]
    # One frame after the reset and one per step; Pillow merges repeated frames (an
    # agent standing still), so the file may hold fewer.
    assert f"wrote {gif}: 1 episode(s), {length + 1} frames at 4 frames/s" in proc.stdout
    assert 1 < len(frames) <= length + 1
    short = tmp_path / "short.gif"
    proc = bcgail("eval", str(run), "--episodes", "1", "--video", str(short),
                  "--video-max-frames", "3")
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {short}: 1 episode(s), 3 frames at 4 frames/s" in proc.stdout


def test_supervised_bc_logs_epochs(pendulum_demos_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "bc"
    proc = bcgail("train", "--algo", "bc", "--env", "Pendulum-v1", "--demos",
                  str(pendulum_demos_file), "--bc-epochs", "6", "--eval-episodes", "1",
                  "--out", str(out), "--log-every", "3")
    assert proc.returncode == 0, proc.stderr
    epochs = [line for line in proc.stderr.splitlines() if line.startswith("epoch ")]
    assert [line.split()[1] for line in epochs] == ["3", "6"][:len(epochs)] and epochs
    assert "best val" in epochs[0] and "max 6 epochs" in epochs[0]
    header = (out / "metrics.csv").read_text().splitlines()[0]
    assert header == "iteration,env_steps,alpha,bc_loss,val_loss,best_val_loss,wall_time"
    history = (out / "bc_history.csv").read_text().splitlines()
    assert history[0] == "epoch,train_loss,val_loss" and len(history) - 1 == \
        len((out / "metrics.csv").read_text().splitlines()) - 1
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    steps = [e.step for e in events.Scalars("val_loss")]
    assert steps == list(range(len(history) - 1))  # one point per epoch, not all at 0


def test_bc_pretraining_logs_epochs_before_the_iterations(pendulum_demos_file: Path,
                                                          tmp_path: Path) -> None:
    out = tmp_path / "pre"
    proc = bcgail("train", "--algo", "bc-pretrain-gail", "--env", "Pendulum-v1", "--demos",
                  str(pendulum_demos_file), "--bc-epochs", "4", "--steps", "512",
                  "--log-every", "2", "--out", str(out), *TINY)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    epochs = [i for i, line in enumerate(lines) if line.startswith("BC pretraining: epoch ")]
    history = (out / "bc_history.csv").read_text().splitlines()[1:]
    # Every 2nd epoch (--log-every applies to both phases), all before the first iteration.
    assert [lines[i].split()[3] for i in epochs] == [str(k) for k in range(2, len(history) + 1, 2)]
    assert epochs and max(epochs) < min(i for i, line in enumerate(lines)
                                        if line.startswith("iter "))
    assert "best val" in lines[epochs[0]] and "max 4 epochs" in lines[epochs[0]]
    # The epochs are shown, not logged: metrics.csv keeps one row per loop iteration.
    assert len((out / "metrics.csv").read_text().splitlines()) == 2
