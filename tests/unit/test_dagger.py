"""DAgger from the pursuit driver (``bcgail expert distil``): the rounds mix driver and
student as scheduled, every state carries the driver's label, and the result is an expert
directory that `demos collect` and `eval` load."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from bcgail.cli import main
from bcgail.envs.carracing.env import CarRacingVectorEnv
from bcgail.experts.collect import load_expert
from bcgail.experts.dagger import distil_pursuit, drive_round
from bcgail.experts.dagger_settings import DaggerSettings
from bcgail.experts.pursuit import PursuitDriver


def test_driver_round_labels_are_the_actions_driven() -> None:
    envs = CarRacingVectorEnv(2)
    data = drive_round(envs, None, 1.0, 30, seed=5, rng=np.random.default_rng(0))
    envs.close()
    assert data.obs.shape == (60, 4, 96, 96) and data.obs.dtype == np.uint8
    assert data.driver_fraction == 1.0
    # The labels of env 0 (rows 0-29, env-major) are what a fresh driver does on seed 5.
    replay = CarRacingVectorEnv(1)
    replay.reset(seed=5)
    driver = PursuitDriver()
    for t in range(30):
        action = driver.action(replay.sims[0])
        np.testing.assert_array_equal(action, data.labels[t])
        replay.step(action[None].astype(np.float32))
    replay.close()


def test_distil_writes_an_expert_directory(tmp_path) -> None:
    out = tmp_path / "dagger"
    settings = DaggerSettings(rounds=3, n_envs=2, steps=40, epochs=1, eval_episodes=1)
    rounds: list[dict] = []
    distil_pursuit(out, settings, on_round=rounds.append)
    assert [r["round"] for r in rounds] == [0, 1, 2]
    assert rounds[0]["driver_fraction"] == 1.0
    assert 0.0 < rounds[2]["driver_fraction"] < 1.0  # beta 0.25 of 80 steps
    assert [r["labelled_states"] for r in rounds] == [80, 160, 240]
    with open(out / "dagger.csv") as f:
        assert len(list(csv.DictReader(f))) == 3
    agent, config = load_expert(out)
    assert config["env"] == "CarRacingFast-v0" and config["dagger"]["rounds"] == 3
    final = json.loads((out / "final.json").read_text())
    assert len(final["eval_returns"]) == 1 and final["eval_deterministic"]


@pytest.mark.parametrize("argv", [["--rounds", "0"], ["--beta-decay", "1.5"],
                                  ["--threads", "0"]])
def test_distil_refuses_bad_settings(tmp_path, capsys, argv: list[str]) -> None:
    out = tmp_path / "x"
    assert main(["expert", "distil", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not out.exists()
