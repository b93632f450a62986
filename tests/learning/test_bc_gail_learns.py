"""Does the paper's method actually learn? CartPole from 4 expert trajectories."""

from __future__ import annotations

from pathlib import Path

import pytest

from bcgail.pipeline import training
from bcgail.config import TrainConfig
from bcgail.metrics import read_metrics


@pytest.mark.slow
def test_bc_gail_reaches_expert_on_cartpole_and_keeps_it_once_alpha_is_gone(
        tmp_path: Path, cartpole_demos_file: Path) -> None:
    # 20 iterations of 2048 steps with a half-life of 3: alpha falls from 1 to 0.012, so
    # the final policy is held up by the GAIL reward, not by the BC term.
    config = TrainConfig(algo="bc-gail", env="CartPole-v1", demos=str(cartpole_demos_file),
                         n_demos=4, steps=40960, n_envs=4, n_steps=512, half_life=3,
                         disc_warmup_epochs=20, eval_episodes=10, seed=0)
    final = training.run(training.prepare(config, tmp_path / "run"), tensorboard=False)
    rows = read_metrics(tmp_path / "run" / "metrics.csv")
    assert float(rows[-1]["alpha"]) < 0.02
    early = [float(r["episode_return"]) for r in rows if int(r["env_steps"]) <= 16384
             and r["episode_return"]]
    assert max(early) >= 475, early  # the expert's 500 within 16k steps
    assert final["return_mean"] >= 475, final["returns"]
    assert final["normalized_score"] >= 0.95
