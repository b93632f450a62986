"""``--lr-horizon``: a short run is the exact prefix of the longer run whose budget is its
horizon, so a lite suite measures the first steps of the paper's runs."""

from __future__ import annotations

from pathlib import Path

from bcgail.pipeline import training
from bcgail.config import TrainConfig
from bcgail.metrics import read_metrics

# Columns that measure the machine, not the learning.
TIMING = {"steps_per_s", "time_collect", "time_reward", "time_update", "wall_time"}


def _train(demos: Path, out: Path, steps: int, lr_horizon: int | None) -> list[dict]:
    config = TrainConfig.for_env(
        "Pendulum-v1", algo="bc-gail", demos=str(demos), n_demos=2, steps=steps,
        lr_horizon=lr_horizon, n_envs=2, n_steps=128, minibatches=4, epochs=2,
        disc_warmup_iterations=2, disc_warmup_epochs=3, half_life=2.0,
        freeze_obs_norm_at=3, eval_episodes=1)
    training.run(training.prepare(config, out), tensorboard=False)
    return [{k: v for k, v in row.items() if k not in TIMING}
            for row in read_metrics(out / "metrics.csv")]


def test_a_run_with_a_longer_lr_horizon_is_the_prefix_of_the_longer_run(
        pendulum_demos_file: Path, tmp_path: Path) -> None:
    # 6 iterations of 256 steps, its schedule that of the 12-iteration run.
    short = _train(pendulum_demos_file, tmp_path / "short", 1536, lr_horizon=3072)
    long = _train(pendulum_demos_file, tmp_path / "long", 3072, lr_horizon=None)
    assert len(short) == 6 and len(long) == 12
    assert short == long[:6]  # every learning column, row for row
    # The horizon is what makes it so: the default schedule of the short run differs.
    compressed = _train(pendulum_demos_file, tmp_path / "compressed", 1536, lr_horizon=None)
    assert float(compressed[1]["lr"]) < float(long[1]["lr"])
    assert compressed[1:] != long[1:6]
    # lr at iteration j is lr0 * (1 - j / 12) under the long horizon.
    assert [round(float(r["lr"]) / 3e-4, 6) for r in short] == \
        [round(1 - j / 12, 6) for j in range(6)]
