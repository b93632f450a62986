"""Every shipped suite (``src/bcgail/suites/``) parses and validates, and the lite
ablations match theirs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import bcgail
from bcgail.errors import UserError
from bcgail.pipeline.suite import load_suite, resolve_suite_path, shipped_suites, suites_dir

SHIPPED = shipped_suites()


def test_the_documented_suites_are_shipped() -> None:
    for name in ("paper-mujoco", "paper-mujoco-controls", "mujoco-lite", "ablation-alpha",
                 "frozen-discriminator",
                 "ablation-alpha-lite", "frozen-discriminator-lite", "keydoor",
                 "keydoor-lite", "tiny", "tiny-imitation"):
        assert name in SHIPPED


def test_suites_are_package_data_and_names_resolve(tmp_path: Path) -> None:
    # Inside the package, not beside it: a wheel carries them (tests/integration/test_wheel.py).
    assert suites_dir() == Path(bcgail.__file__).resolve().parent / "suites"
    assert resolve_suite_path("tiny") == suites_dir() / "tiny.toml"
    own = tmp_path / "tiny.toml"
    own.write_text((suites_dir() / "tiny.toml").read_text())
    assert resolve_suite_path(str(own)) == own  # a path still works
    with pytest.raises(UserError, match="no suite file 'no-such'") as info:
        resolve_suite_path("no-such")
    assert all(name in str(info.value) for name in SHIPPED)
    # Only a bare name is looked up among the shipped suites.
    with pytest.raises(UserError, match="no suite file"):
        resolve_suite_path(str(tmp_path / "tiny"))


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_suite_loads(name: str) -> None:
    suite = load_suite(name)
    assert suite.runs
    assert len({r.key for r in suite.runs}) == len(suite.runs)


def test_carracing_runs_at_the_authors_budgets_and_lite_is_its_prefix() -> None:
    full = {r.key: r.config for r in load_suite("carracing").runs}
    lite = {r.key: r.config for r in load_suite("carracing-lite").runs}
    assert full.keys() == lite.keys() and len(full) == 15
    for key, config in full.items():
        # The authors' script gives GAIL no --num-env-steps: their default, 10M.
        assert config.steps == (10_000_000 if "/gail/" in key else 1_000_000), key
        assert config.eval_episodes == 20 and config.n_demos == 20
        assert dataclasses.replace(config, steps=300_000, lr_horizon=config.steps) == lite[key]


@pytest.mark.parametrize("name", ["ablation-alpha", "frozen-discriminator"])
def test_lite_ablation_differs_from_the_full_one_only_in_steps(name: str) -> None:
    full = {r.key: r.config for r in load_suite(name).runs}
    lite = {r.key: r.config for r in load_suite(f"{name}-lite").runs}
    assert full.keys() == lite.keys()
    for key, config in full.items():
        assert config.steps == 1_000_000 and lite[key].steps == 300_000
        # The lite run keeps the full run's schedule: it is that run's first 300k steps.
        assert dataclasses.replace(config, steps=300_000, lr_horizon=1_000_000) == lite[key]


def test_mujoco_lite_runs_are_prefixes_of_the_paper_runs() -> None:
    paper = {r.key: r.config for r in load_suite("paper-mujoco").runs}
    lite = {r.key: r.config for r in load_suite("mujoco-lite").runs}
    assert paper.keys() == lite.keys() and len(paper) == 90
    for key, config in paper.items():
        assert lite[key].steps == 300_000 and lite[key].lr_horizon == config.steps
        assert dataclasses.replace(lite[key], steps=config.steps, lr_horizon=None) == config


def test_keydoor_lite_runs_are_prefixes_of_the_keydoor_runs() -> None:
    full = {r.key: r.config for r in load_suite("keydoor").runs}
    lite = {r.key: r.config for r in load_suite("keydoor-lite").runs}
    assert full.keys() == lite.keys() and len(full) == 45
    # The reference task, with its shipped demonstrations.
    assert {c.env for c in full.values()} == {f"KeyDoorRef-{n}x{n}-v0" for n in (8, 10, 12)}
    horizons = {"KeyDoorRef-10x10-v0": 10_000_000, "KeyDoorRef-12x12-v0": 30_000_000}
    for key, config in full.items():
        # At 10x10 and 12x12 every full run decays its learning rate over its size's
        # budget, so a run cut short (the imitation methods' 2M) is the prefix of that
        # budget's run. At 8x8 REINFORCE gets 5M, the others 2M, each over its own.
        horizon = config.lr_horizon or config.steps
        assert horizon == horizons.get(config.env, 5_000_000 if config.algo == "reinforce"
                                       else 2_000_000)
        assert config.steps == (horizon if config.algo == "reinforce" else 2_000_000)
        assert lite[key].steps == 400_000 and lite[key].lr_horizon == horizon
        assert dataclasses.replace(lite[key], steps=config.steps,
                                   lr_horizon=config.lr_horizon) == config


def test_controls_suite_holds_the_authors_behaviours() -> None:
    runs = load_suite("paper-mujoco-controls").runs
    assert {(r.task, r.method) for r in runs} == {
        (t, m) for t in ("Hopper-v5", "Walker2d-v5")
        for m in ("untrained-gail", "bc-pretrain-gail-raw")}
    for r in runs:
        if r.method == "untrained-gail":
            assert r.config.algo == "gail" and r.config.frozen_discriminator
        else:
            assert r.config.algo == "bc-pretrain-gail" and r.config.pretrain_obs == "raw"


def test_paper_mujoco_is_the_papers_grid() -> None:
    # method.md sections 5-6: the authors' budgets, 4 expert trajectories, the six
    # methods, 3 seeds, 20 evaluation episodes with sampled actions.
    budgets = {"Hopper-v5": 1_000_000, "Reacher-v5": 2_000_000, "Ant-v5": 3_000_000,
               "HalfCheetah-v5": 3_000_000, "Walker2d-v5": 3_000_000}
    suite = load_suite("paper-mujoco")
    runs = suite.runs
    assert {r.config.env for r in runs} == set(budgets)
    assert {r.config.algo for r in runs} == {"bc", "gail", "bc-pretrain-gail", "red", "sail",
                                            "bc-gail"}
    assert len(runs) == 5 * 6 * 3 and {r.config.seed for r in runs} == {0, 1, 2}
    for r in runs:
        assert r.config.steps == budgets[r.config.env], r.key
        assert r.config.n_demos == 4 and r.config.eval_episodes == 20, r.key
        assert not r.config.eval_deterministic, r.key
        assert r.config.lr_horizon in (None, r.config.steps), r.key
