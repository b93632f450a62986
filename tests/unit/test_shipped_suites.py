"""Every suite under ``suites/`` parses and validates, and the lite ablations match theirs."""

from __future__ import annotations

import dataclasses

import pytest

from bcgail.suite import SUITES_DIR, load_suite

SHIPPED = sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


def test_the_documented_suites_are_shipped() -> None:
    for name in ("paper-mujoco", "mujoco-lite", "ablation-alpha", "frozen-discriminator",
                 "ablation-alpha-lite", "frozen-discriminator-lite", "keydoor",
                 "keydoor-lite", "tiny"):
        assert name in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_suite_loads(name: str) -> None:
    suite = load_suite(name)
    assert suite.runs
    assert len({r.key for r in suite.runs}) == len(suite.runs)


@pytest.mark.parametrize("name", ["ablation-alpha", "frozen-discriminator"])
def test_lite_ablation_differs_from_the_full_one_only_in_steps(name: str) -> None:
    full = {r.key: r.config for r in load_suite(name).runs}
    lite = {r.key: r.config for r in load_suite(f"{name}-lite").runs}
    assert full.keys() == lite.keys()
    for key, config in full.items():
        assert config.steps == 1_000_000 and lite[key].steps == 300_000
        assert dataclasses.replace(config, steps=300_000) == lite[key]
