"""What a run shows while it runs: the start line, plain log lines, the warm-up ETA."""

from __future__ import annotations

import io

import pytest

from bcgail.algos.registry import METHODS
from bcgail.config import TrainConfig
from bcgail.progress import (EpochProgress, EvalProgress, IterationEta, PretrainProgress,
                             RunProgress, Warmup, start_line, warmup_for)


def test_start_line_names_defaults_and_rounding() -> None:
    cfg = TrainConfig(demos="/d/demos.npz", steps=1_000_000)
    line = start_line(cfg, METHODS["bc-gail"], "runs/x", resuming=False, env_given=False,
                      steps_given=False, demos_total=25, threads=1)
    assert line == (
        "start: bc-gail on Hopper-v5 (--env not given) | demos /d/demos.npz (4 of 25 "
        "trajectories) | 1,015,808 steps = 62 iterations x 16,384 (8 envs x 2048 steps) "
        "[--steps not given: the default budget for this env; 1,000,000 rounded up to whole "
        "iterations] | seed 0 | out runs/x | 1 torch thread")
    exact = TrainConfig(steps=16_384 * 2, env_workers=1)
    line = start_line(exact, METHODS["ppo"], "o", resuming=True, env_given=True,
                      steps_given=True, demos_total=None, threads=1)
    assert "32,768 steps = 2 iterations x 16,384 (8 envs x 2048 steps) | " in line
    assert "(resuming its last checkpoint)" in line and "1 env worker process" in line
    assert "demos" not in line
    prefix = TrainConfig(steps=300_000, lr_horizon=1_000_000)
    line = start_line(prefix, METHODS["gail"], "o", resuming=False, env_given=True,
                      steps_given=True, demos_total=None, threads=1)
    assert "; lr decays over 1,000,000 steps (--lr-horizon)]" in line


def _row(j: int, reward_s: float, steps: int = 100) -> dict:
    return {"iteration": j, "env_steps": (j + 1) * steps, "alpha": 0.5, "steps_per_s": 10.0,
            "episode_return": 1.0, "time_collect": 1.0, "time_reward": reward_s,
            "time_update": 1.0}


def test_eta_predicts_the_iterations_after_the_warmup_from_the_schedule() -> None:
    # 3 warm-up iterations with 100 discriminator epochs (20 s), then 5 epochs (1 s).
    eta = IterationEta(10, Warmup(3, 100 / 5))
    eta.add(_row(0, 20.0))
    # 2 more warm-up iterations of 22 s, then 7 of 1 + 1 + 20 / 20 = 3 s: 44 + 21.
    assert eta.remaining() == pytest.approx(2 * 22 + 7 * 3)
    for j in (1, 2):
        eta.add(_row(j, 20.0))
    assert eta.remaining() == pytest.approx(7 * 3)
    eta.add(_row(3, 2.0))  # measured: 4 s, replacing the prediction
    assert eta.remaining() == pytest.approx(6 * 4)


def test_warmup_only_for_a_trained_discriminator() -> None:
    cfg = TrainConfig()
    assert warmup_for(cfg, METHODS["bc-gail"]) == Warmup(10, 20.0)
    assert warmup_for(cfg, METHODS["red"]) == Warmup()
    assert warmup_for(TrainConfig(frozen_discriminator=True), METHODS["bc-gail"]) == Warmup()


def test_plain_lines_when_not_a_terminal() -> None:
    out = io.StringIO()
    bar = RunProgress(500, 5, Warmup(), quiet=False, log_every=2, stream=out, tty=False)
    for j in range(5):
        bar(_row(j, 1.0))
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert [line.split()[1] for line in lines] == ["2/5", "4/5", "5/5"]  # and the last
    assert lines[0].startswith("iter 2/5  steps 200/500 (40.0 %)  return 1.0  alpha 0.500")
    assert "eta 0:09" in lines[0]  # 3 iterations of 3 s
    quiet = io.StringIO()
    RunProgress(500, 5, Warmup(), quiet=True, stream=quiet, tty=False)(_row(0, 1.0))
    assert quiet.getvalue() == ""


def test_alpha_only_where_it_applies_and_the_evaluation_when_present() -> None:
    out = io.StringIO()
    bar = RunProgress(500, 5, Warmup(), quiet=False, stream=out, tty=False, show_alpha=False)
    bar({**_row(0, 1.0), "eval_return": 12.25})
    bar(_row(1, 1.0))
    first, second = out.getvalue().splitlines()
    assert "alpha" not in first and "eval 12.2" in first
    assert "eval" not in second


def test_epoch_and_eval_lines() -> None:
    out = io.StringIO()
    bc = EpochProgress(1000, 10, quiet=False, log_every=1, stream=out, tty=False)
    bc({"iteration": 4, "bc_loss": 0.5, "val_loss": 0.7, "best_val_loss": 0.6,
        "best_epoch": 2, "rises": 2})
    assert out.getvalue().startswith("epoch 5  train 0.5000, val 0.7000, best val 0.6000 "
                                     "(epoch 3), rises 2/10, max 1000 epochs")
    out = io.StringIO()
    ev = EvalProgress(2, quiet=False, stream=out, tty=False)
    ev(0, 1.0)
    ev(1, 3.0)
    lines = out.getvalue().splitlines()
    assert lines[0] == "evaluating: 2 episodes ..."
    assert lines[1].startswith("evaluated 2 episodes in ")
    assert ev.returns == [1.0, 3.0]


def test_pretraining_epochs_then_the_iterations_one_bar_at_a_time() -> None:
    out = io.StringIO()
    show = PretrainProgress(
        EpochProgress(50, 10, quiet=False, stream=out, tty=True, label="BC pretraining: "),
        lambda started: RunProgress(500, 5, Warmup(), quiet=False, stream=out, tty=True,
                                    started=started))
    show.epoch({"iteration": 0, "bc_loss": 0.5, "val_loss": 0.7, "best_val_loss": 0.7,
                "best_epoch": 0, "rises": 0})
    assert show.run is None  # no loop bar under the BC one yet
    assert "BC pretraining: 1 epochs" in out.getvalue() and "best val 0.7000" in out.getvalue()
    show(_row(0, 1.0))
    assert show.epochs.bar is None and show.run is not None
    assert show.run.started == show.started  # elapsed counts BC's time too
    show.close()
    assert "100/500" in out.getvalue()
    assert ", ," not in out.getvalue()  # tqdm puts the ", " before a postfix itself


def test_bar_on_a_terminal_shows_the_eta() -> None:
    out = io.StringIO()
    bar = RunProgress(500, 5, Warmup(), quiet=False, stream=out, tty=True)
    bar(_row(0, 1.0))
    bar(_row(1, 1.0))
    bar.close()
    assert "eta 0:09" in out.getvalue() and "200/500" in out.getvalue()




def test_eta_of_a_run_shorter_than_the_warmup_ends_at_zero() -> None:
    eta = IterationEta(4, Warmup(10, 20.0))
    for j in range(4):
        eta.add(_row(j, 20.0))
    assert eta.remaining() == 0.0
