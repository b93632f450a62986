"""Running statistics, observation and reward normalisation."""

import numpy as np
import pytest

from bcgail.nets.normalizer import ObservationNormalizer, RunningMeanStd
from bcgail.rewards.normalization import ReturnStdNormalizer


def test_running_stats_merge_equals_whole_batch() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(3, 2, (100, 2)), rng.normal(-1, 5, (37, 2))
    rms = RunningMeanStd((2,), epsilon=1e-12)
    rms.update(a)
    rms.update(b)
    whole = np.concatenate([a, b])
    assert rms.mean == pytest.approx(whole.mean(0))
    assert rms.var == pytest.approx(whole.var(0))


def test_observation_normalizer_clips_and_freezes() -> None:
    norm = ObservationNormalizer((1,), clip=2.0)
    norm.update(np.array([[0.0], [2.0]]))
    out = norm(np.array([[1.0], [100.0]]))
    assert out[0, 0] == pytest.approx(0.0, abs=1e-3)
    assert out[1, 0] == 2.0
    norm.frozen = True
    before = norm.rms.mean.copy()
    norm.update(np.array([[50.0]]))
    assert norm.rms.mean == before


def test_return_std_normalisation_divides_by_return_std() -> None:
    norm = ReturnStdNormalizer(n_envs=1, gamma=0.5)
    rewards = np.ones((4, 1), np.float32)
    out = norm(rewards, np.zeros((4, 1), bool))
    returns = np.array([1.0, 1.5, 1.75, 1.875])
    assert out[:, 0] == pytest.approx(1 / np.sqrt(returns.var()), rel=1e-3)


def test_return_resets_at_episode_end_and_has_no_mean_shift() -> None:
    norm = ReturnStdNormalizer(n_envs=1, gamma=1.0)
    rewards = np.array([[2.0], [2.0], [2.0], [2.0]], np.float32)
    dones = np.array([[0], [1], [0], [1]], bool)
    out = norm(rewards, dones)
    # returns 2, 4, 2, 4 (reset after each done): std 1, and rewards keep their sign
    assert out[:, 0] == pytest.approx([2.0, 2.0, 2.0, 2.0], rel=1e-3)
    assert norm.ret[0] == 0.0
