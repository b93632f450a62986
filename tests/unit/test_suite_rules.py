"""A suite is held to the same method rules as a command line, before anything runs
(:func:`bcgail.algos.registry.resolve` is the one place for them)."""

from __future__ import annotations

from pathlib import Path

import pytest

from bcgail.errors import UserError
from bcgail.pipeline.suite import load_suite, select_runs


def _suite(tmp_path: Path, method: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\n[[tasks]]\nenv = "Pendulum-v1"\n[[methods]]\n{method}\n')
    return path


@pytest.mark.parametrize("method, fragment", [
    ('name = "g"\nalgo = "gail"\nalpha = 0.5', "--alpha applies to bc-gail only"),
    ('name = "r"\nalgo = "red"\nfrozen_discriminator = true', "applies to gail and bc-gail"),
    ('name = "b"\nalgo = "bc"\nlearner = "a2c"', "--learner does not apply to bc"),
    ('name = "p"\nalgo = "reinforce"\nlearner = "ppo"', "always uses the reinforce learner"),
    ('name = "h"\nalgo = "bc-gail"\nsteps = 4096\nlr_horizon = 2048', "--lr-horizon"),
])
def test_a_suite_breaking_a_method_rule_is_refused_at_load(tmp_path: Path, method: str,
                                                           fragment: str) -> None:
    with pytest.raises(UserError, match="s.toml: Pendulum-v1") as info:
        load_suite(str(_suite(tmp_path, method)))
    assert fragment in str(info.value)


def test_a_task_can_set_one_methods_runs(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nseeds = [0, 1]\n'
                    '[[tasks]]\nenv = "Pendulum-v1"\nsteps = 4096\n'
                    'per_method = { r = { steps = 8192, lr = 0.01 } }\n'
                    '[[tasks]]\nenv = "Hopper-v5"\nsteps = 4096\n'
                    '[[methods]]\nname = "g"\nalgo = "gail"\n'
                    '[[methods]]\nname = "r"\nalgo = "reinforce"\nlr = 0.5\n')
    runs = {r.key: r.config for r in load_suite(str(path)).runs}
    assert len(runs) == 8
    # The task's per_method table wins over the method's own fields, for that task only.
    for seed in (0, 1):
        assert (runs[f"Pendulum-v1/r/seed{seed}"].steps,
                runs[f"Pendulum-v1/r/seed{seed}"].lr) == (8192, 0.01)
        assert (runs[f"Hopper-v5/r/seed{seed}"].steps,
                runs[f"Hopper-v5/r/seed{seed}"].lr) == (4096, 0.5)
        assert runs[f"Pendulum-v1/g/seed{seed}"].steps == 4096


@pytest.mark.parametrize("per_method, fragment", [
    ("{ x = { steps = 8192 } }", "per_method names unknown methods ['x']"),
    ("{ g = { stepz = 8192 } }", "per_method g: unknown settings ['stepz']"),
    ("{ g = 8192 }", "per_method must map method names to tables"),
])
def test_a_bad_per_method_table_is_refused(tmp_path: Path, per_method: str,
                                            fragment: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\n[[tasks]]\nenv = "Pendulum-v1"\nper_method = {per_method}\n'
                    '[[methods]]\nname = "g"\nalgo = "gail"\n')
    with pytest.raises(UserError) as info:
        load_suite(str(path))
    assert fragment in str(info.value)


def test_untrained_gail_is_a_valid_suite_method(tmp_path: Path) -> None:
    # gail with a frozen discriminator is the paper's untrained-GAIL control, not an error.
    method = 'name = "g"\nalgo = "gail"\nfrozen_discriminator = true'
    suite = load_suite(str(_suite(tmp_path, method)))
    assert suite.runs[0].config.frozen_discriminator


def test_select_runs_keeps_named_methods_and_refuses_unknown_ones() -> None:
    suite = load_suite("paper-mujoco")
    first = select_runs(suite, None, ["bc-gail", "gail", "bc"])
    assert len(first.runs) == 45 and {r.method for r in first.runs} == {"bc-gail", "gail", "bc"}
    assert len(select_runs(suite, ["Hopper-v5"], None).runs) == 18
    with pytest.raises(UserError, match="has no method gial"):
        select_runs(suite, None, ["gial"])
    seed0 = select_runs(suite, ["Hopper-v5"], ["bc-gail", "gail"], [0])
    assert [r.key for r in seed0.runs] == ["Hopper-v5/gail/seed0", "Hopper-v5/bc-gail/seed0"]
    with pytest.raises(UserError, match="has no seed 7; choose from 0, 1, 2"):
        select_runs(suite, None, None, [7])
