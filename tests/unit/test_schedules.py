"""The alpha schedules."""

import pytest

from bcgail.schedules import Constant, HalfLife, HalfLifeSteps


def test_half_life_in_iterations() -> None:
    s = HalfLife(10)
    assert s(0, 0) == 1.0
    assert s(10, 0) == pytest.approx(0.5)
    assert s(20, 0) == pytest.approx(0.25)
    # alpha_0 = 0.5 ** (1/10) ~ 0.933, applied once per iteration.
    assert s(1, 0) == pytest.approx(0.9330329915)
    assert s(7, 0) / s(6, 0) == pytest.approx(0.5 ** 0.1)


def test_half_life_in_env_steps_matches_iterations() -> None:
    by_steps = HalfLifeSteps(10 * 16384)
    by_iters = HalfLife(10)
    for j in (0, 3, 10, 25):
        assert by_steps(j, j * 16384) == pytest.approx(by_iters(j, 0))


def test_constant_never_decays() -> None:
    s = Constant(0.75)
    assert [s(j, j * 100) for j in (0, 10, 1000)] == [0.75, 0.75, 0.75]
