"""A suite started by an older bcgail resumes under a newer one; a changed setting is
refused by name (runner.check_saved_configs, TrainConfig.differences)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bcgail.config import TrainConfig
from bcgail.errors import UserError
from bcgail.pipeline.runner import check_saved_configs, config_file, prepare_states
from bcgail.pipeline.suite import load_suite


def test_differences_ignore_new_settings_at_their_default() -> None:
    config = TrainConfig(algo="gail", env="Hopper-v5", steps=4096)
    saved = config.to_dict()
    assert config.differences(saved) == []
    older = {k: v for k, v in saved.items() if k not in ("threads", "disc_replay")}
    assert config.differences(older) == []  # written before those settings existed
    off_default = TrainConfig(algo="gail", env="Hopper-v5", steps=4096, threads=2)
    assert off_default.differences(older) == ["threads"]
    assert config.differences({**saved, "lr": 1e-4, "seed": 5}) == ["lr", "seed"]


def test_the_runner_resumes_an_older_suite_and_refuses_a_changed_one(tmp_path: Path) -> None:
    suite = load_suite("tiny")
    out = tmp_path / "out"
    states = prepare_states(suite, out)
    first = states[0].spec
    path = config_file(out, first)
    path.parent.mkdir(parents=True)
    # Saved by a bcgail without the `threads` setting: the same run, so no refusal.
    path.write_text(json.dumps({k: v for k, v in first.config.to_dict().items()
                                if k != "threads"}))
    check_saved_configs(states, out)
    # The suite changed the run's steps since it started: refused, naming the setting.
    path.write_text(json.dumps({**first.config.to_dict(), "steps": 999}))
    with pytest.raises(UserError, match=rf"config for {first.key} differs .*\(steps\)"):
        check_saved_configs(states, out)
    # A finished run is not checked (nothing of it would be rerun).
    (out / first.key).mkdir(parents=True)
    (out / first.key / "final.json").write_text("{}")
    check_saved_configs(prepare_states(suite, out), out)


def test_a_relative_demos_path_matches_its_absolute_form(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # Runs before the demos path was stored absolute recorded it as typed; resumed from the
    # directory they started in, they are the same run.
    from bcgail.config import TrainConfig

    monkeypatch.chdir(tmp_path)
    config = TrainConfig(demos=str(tmp_path / "d.npz"))
    assert config.differences({**config.to_dict(), "demos": "d.npz"}) == []
    assert config.differences({**config.to_dict(), "demos": "other.npz"}) == ["demos"]
