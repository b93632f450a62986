"""``--continue-from``: a longer run goes on from a finished shorter one (trained with the
longer budget as its lr horizon) instead of step 0; suites build on their lite suites."""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import pytest

from bcgail.pipeline import training
from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.metrics import read_metrics
from bcgail.pipeline.runner import DONE, run_suite
from bcgail.pipeline.suite import load_suite
from tests.conftest import assert_clean_error, bcgail

TIMING = {"steps_per_s", "time_collect", "time_reward", "time_update", "wall_time"}


def _config(demos: Path, steps: int, lr_horizon: int | None, **kw: object) -> TrainConfig:
    return TrainConfig.for_env(
        "Pendulum-v1", algo=kw.pop("algo", "bc-gail"), demos=str(demos), n_demos=2,
        steps=steps, lr_horizon=lr_horizon, n_envs=2, n_steps=128, minibatches=4, epochs=2,
        disc_warmup_iterations=2, disc_warmup_epochs=3, half_life=2.0, freeze_obs_norm_at=3,
        eval_episodes=1, bc_epochs=5, **kw)


def _rows(out: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMING}
            for row in read_metrics(out / "metrics.csv")]


def _digest(run: Path) -> dict[str, str]:
    return {str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run.rglob("*")) if p.is_file() and p.name != ".lock"}


def test_a_continued_run_keeps_the_short_runs_rows_and_goes_on_with_its_schedules(
        pendulum_demos_file: Path, tmp_path: Path) -> None:
    short, cont = tmp_path / "short", tmp_path / "continued"
    training.run(training.prepare(_config(pendulum_demos_file, 768, 1536), short),
                 tensorboard=False)
    before = _digest(short)
    prep = training.prepare(_config(pendulum_demos_file, 1536, None), cont, short)
    assert prep.continue_from == short
    trained: list[int] = []
    final = training.run(prep, tensorboard=False,
                         on_iteration=lambda row: trained.append(int(row["iteration"])))
    assert trained == [3, 4, 5]  # only the new iterations ran
    rows, first = _rows(cont), _rows(short)
    # Each iteration of 256 steps once; the short run's 3 rows are kept as they were.
    assert [int(r["iteration"]) for r in rows] == list(range(6))
    assert rows[:3] == first
    # The schedules go on where the short run left them, not from iteration 0:
    # lr0 (1 - j / 6) and alpha 0.5 ** (j / 2).
    assert [round(float(r["lr"]) / 3e-4, 6) for r in rows[3:]] == \
        [round(1 - j / 6, 6) for j in range(3, 6)]
    assert [round(float(r["alpha"]), 6) for r in rows[3:]] == \
        [round(0.5 ** (j / 2), 6) for j in range(3, 6)]
    assert final["env_steps"] == 1536
    # steps/s counts all 1536 steps against the loop time of both runs, not this one's.
    short_time = float(read_metrics(short / "metrics.csv")[-1]["wall_time"])
    total_time = float(read_metrics(cont / "metrics.csv")[-1]["wall_time"])
    assert final["loop_time_s"] == pytest.approx(total_time) and total_time > short_time
    assert final["steps_per_s"] == pytest.approx(1536 / total_time)
    origin = json.loads((cont / "config.json").read_text())["provenance"]["continued_from"]
    assert origin["run"] == str(short) and origin["env_steps"] == 768
    assert _digest(short) == before  # the source is only read


def test_a_supervised_run_is_copied_whole(pendulum_demos_file: Path, tmp_path: Path) -> None:
    short, cont = tmp_path / "bc", tmp_path / "bc-long"
    first = training.run(training.prepare(
        _config(pendulum_demos_file, 768, None, algo="bc"), short), tensorboard=False)
    final = training.run(training.prepare(
        _config(pendulum_demos_file, 5000, None, algo="bc"), cont, short), tensorboard=False)
    assert final["returns"] == first["returns"]
    assert (cont / "policy.pt").read_bytes() == (short / "policy.pt").read_bytes()
    assert json.loads((cont / "config.json").read_text())["steps"] == 5000


def test_runs_that_cannot_be_continued_are_refused_with_nothing_written(
        pendulum_demos_file: Path, tmp_path: Path) -> None:
    # Trained without the longer horizon: its learning rate decayed over 768 steps.
    compressed = tmp_path / "compressed"
    training.run(training.prepare(_config(pendulum_demos_file, 768, None), compressed),
                 tensorboard=False)
    args = ["train", "--algo", "bc-gail", "--env", "Pendulum-v1", "--demos",
            str(pendulum_demos_file), "--n-demos", "2", "--set", "n_envs=2", "--set",
            "n_steps=128", "--set", "minibatches=4", "--epochs", "2",
            "--disc-warmup-iterations", "2", "--disc-warmup-epochs", "3", "--half-life", "2",
            "--set", "freeze_obs_norm_at=3", "--eval-episodes", "1", "--bc-epochs", "5",
            "--continue-from", str(compressed)]
    cases = [(["--steps", "1536"], "learning-rate horizon (3 iterations there, 6 here"),
             (["--steps", "768"],
              "the budget (--steps 768 makes 3 iterations of 256 steps, no more than the 3"),
             (["--steps", "1536", "--seed", "1"], "seed (0 there, 1 here)")]
    for extra, fragment in cases:
        out = tmp_path / f"out{len(extra)}"
        assert_clean_error(bcgail(*args, *extra, "--out", str(out)), fragment)
        assert not out.exists()
    unfinished = tmp_path / "unfinished"
    unfinished.mkdir()
    (unfinished / "config.json").write_text((compressed / "config.json").read_text())
    out = tmp_path / "out-unfinished"
    assert_clean_error(bcgail(*args[:-1], str(unfinished), "--steps", "1536", "--out",
                              str(out)), "holds no finished run (no final.json)")
    assert not out.exists()


LITE = """
name = "{name}"
description = "tiny"
seeds = [0]
[defaults]
steps = {steps}
{horizon}
n_envs = 2
n_steps = 128
epochs = 1
minibatches = 2
eval_episodes = 1
bc_epochs = 3
demos = "{demos}"
n_demos = 2
[[tasks]]
env = "CartPole-v1"
[[methods]]
name = "bc-gail"
algo = "bc-gail"
disc_warmup_iterations = 1
disc_warmup_epochs = 2
[[methods]]
name = "bc"
algo = "bc"
{extra}
"""


def _suite(tmp_path: Path, demos: Path, name: str, steps: int, horizon: int | None,
           extra: str = "") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(LITE.format(name=name, steps=steps, demos=demos, extra=extra,
                                horizon=f"lr_horizon = {horizon}" if horizon else ""))
    return path


def test_a_suite_goes_on_from_its_lite_suite(cartpole_demos_file: Path,
                                             tmp_path: Path) -> None:
    lite_out, full_out = tmp_path / "lite-out", tmp_path / "full-out"
    lite = load_suite(str(_suite(tmp_path, cartpole_demos_file, "lite", 512, 1024)))
    assert [s.status for s in run_suite(lite, lite_out, 2, stream=io.StringIO())] == [DONE] * 2
    # The full suite has a third method that the lite one lacks: it starts from step 0.
    full = load_suite(str(_suite(tmp_path, cartpole_demos_file, "full", 1024, None,
                                 '[[methods]]\nname = "gail"\nalgo = "gail"\n')))
    view = io.StringIO()
    assert [s.status for s in run_suite(full, full_out, 2, stream=view,
                                        continue_from=lite_out)] == [DONE] * 3
    assert ("continuing 2 runs from " + str(lite_out) + "; 1 start from step 0 (not there): "
            "CartPole-v1/gail/seed0") in view.getvalue()
    key = "CartPole-v1/bc-gail/seed0"
    rows, first = _rows(full_out / key), _rows(lite_out / key)
    assert len(first) == 2 and len(rows) == 4 and rows[:2] == first
    origin = json.loads((full_out / key / "config.json").read_text())["provenance"]
    assert origin["continued_from"]["run"] == str(lite_out / key)
    assert json.loads((full_out / "CartPole-v1/bc/seed0/final.json").read_text()) == \
        json.loads((lite_out / "CartPole-v1/bc/seed0/final.json").read_text())
    assert len(_rows(full_out / "CartPole-v1/gail/seed0")) == 4
    # A counterpart that cannot be continued is refused before any run starts.
    other = load_suite(str(_suite(tmp_path, cartpole_demos_file, "other", 2048, None)))
    with pytest.raises(UserError, match="learning-rate horizon"):
        run_suite(other, tmp_path / "other-out", 1, stream=io.StringIO(),
                  continue_from=lite_out)
    assert not (tmp_path / "other-out" / "CartPole-v1").exists()
