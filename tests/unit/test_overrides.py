"""--set, --config and provenance (bcgail.overrides): typed, checked, suggestions."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.overrides import (PROVENANCE_KEY, name_set_flags, parse_sets, provenance,
                              read_config_file, settable_fields)


def test_sets_are_typed_by_the_config_fields() -> None:
    values = parse_sets(["gamma=0.98", "disc-lr=1e-4", "n_envs=4", "steps=1e6",
                         "normalize_reward=false", "half_life=none", "learner=a2c",
                         "freeze_obs_norm_at=none", "gamma=0.97"])
    assert values == {"gamma": 0.97, "disc_lr": 1e-4, "n_envs": 4, "steps": 1_000_000,
                      "normalize_reward": False, "half_life": None, "learner": "a2c",
                      "freeze_obs_norm_at": None}
    assert type(values["steps"]) is int and type(values["gamma"]) is float


def test_every_field_is_settable() -> None:
    lines = settable_fields()
    assert len(lines) == len(dataclasses.fields(TrainConfig))
    assert "gamma (float; 0.99)" in lines and "half_life (float | none; 10.0)" in lines


@pytest.mark.parametrize("item, fragment", [
    ("gama=0.9", "unknown setting 'gama'; did you mean 'gamma'?"),
    ("disc_lrr=1", "did you mean 'disc_lr'?"),
    ("zzzz=1", "unknown setting 'zzzz'; `bcgail train --help-settings`"),
    ("gamma", "write KEY=VALUE"),
    ("gamma=abc", "gamma is a number, not 'abc'"),
    ("n_envs=2.5", "n_envs is an integer, not '2.5'"),
    ("n_envs=none", "n_envs is an integer"),
    ("shared_trunk=maybe", "shared_trunk is true or false"),
    ("lr=inf", "lr must be finite"),
])
def test_bad_sets_are_refused_with_the_fix(item: str, fragment: str) -> None:
    with pytest.raises(UserError) as err:
        parse_sets([item])
    assert fragment in str(err.value)


def test_config_file_drops_provenance_and_refuses_unknown_keys(tmp_path: Path) -> None:
    saved = {**TrainConfig(seed=3).to_dict(), PROVENANCE_KEY: provenance()}
    (tmp_path / "config.json").write_text(json.dumps(saved))
    data = read_config_file(tmp_path)  # a run directory works too
    assert PROVENANCE_KEY not in data
    assert TrainConfig.from_dict(data) == TrainConfig(seed=3)
    (tmp_path / "bad.json").write_text(json.dumps({"sed": 1}))
    with pytest.raises(UserError, match="unknown setting 'sed' \\(did you mean 'seed'\\?\\)"):
        read_config_file(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(UserError, match="is not JSON"):
        read_config_file(tmp_path / "broken.json")


def test_provenance_has_the_version_and_commit_of_this_checkout() -> None:
    from bcgail import __version__

    p = provenance()
    assert p["bcgail_version"] == __version__
    # The tests run from the git checkout: a 40-hex commit.
    assert len(p["git_commit"]) == 40 and int(p["git_commit"], 16) >= 0
    assert isinstance(p["git_dirty"], bool)


def test_messages_name_set_for_fields_without_a_flag() -> None:
    flags = {"--n-envs", "--lr"}
    assert name_set_flags("--gamma must lie in [0, 1]", flags, {}) == \
        "--set gamma must lie in [0, 1]"
    assert name_set_flags("--n-envs must be positive", flags, {}) == "--n-envs must be positive"
    assert name_set_flags("--n-envs must be positive", flags, {"n_envs": 0}) == \
        "--set n_envs must be positive"


@pytest.mark.parametrize("env", ["Hopper-v5", "KeyDoorRef-8x8-v0", "CarRacingFast-v0"])
@pytest.mark.parametrize("algo", ["bc", "gail", "bc-gail"])
def test_flags_not_given_leave_the_env_s_defaults(env: str, algo: str) -> None:
    # A flag's own default must not override an env default (CarRacing's bc_epochs was).
    from bcgail.cli import _config_from_args, build_parser

    argv = ["train", "--algo", algo, "--env", env, "--out", "unused"]
    args = build_parser().parse_args(argv)
    args.argv = argv
    assert _config_from_args(args, algo) == TrainConfig.for_env(env, algo=algo)
