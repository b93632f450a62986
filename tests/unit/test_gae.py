"""GAE against a hand-computed episode with a truncation and a termination."""

import numpy as np
import pytest

from bcgail.learners.gae import gae


def episode() -> tuple[np.ndarray, ...]:
    """Rewards, values, next values, terminated, truncated of a 4-step rollout: t=1 is a
    time-limit truncation whose final state has V = 0.9; t=3 terminates."""
    return (np.ones((4, 1), np.float32), np.array([[0.5], [0.4], [0.3], [0.2]], np.float32),
            np.array([[0.4], [0.9], [0.2], [123.0]], np.float32),
            np.array([[0], [0], [0], [1]], bool), np.array([[0], [1], [0], [0]], bool))


def test_gae_cuts_at_episode_ends_and_bootstraps_truncation() -> None:
    rewards, values, next_values, terminated, truncated = episode()
    adv, ret = gae(rewards, values, next_values, terminated, truncated, gamma=0.9, lam=0.8)
    # deltas: 1 + .9*.4 - .5 = .86 ; 1 + .9*.9 - .4 = 1.41 ; 1 + .9*.2 - .3 = .88 ; 1 - .2 = .8
    expected = np.array([0.86 + 0.72 * 1.41, 1.41, 0.88 + 0.72 * 0.8, 0.8])
    assert adv[:, 0] == pytest.approx(expected, abs=1e-6)
    assert ret[:, 0] == pytest.approx(expected + values[:, 0], abs=1e-6)


def test_lambda_one_gives_discounted_returns() -> None:
    rewards = np.array([[1.0], [2.0], [3.0]], np.float32)
    values = np.zeros((3, 1), np.float32)
    terminated = np.array([[0], [0], [1]], bool)
    adv, _ = gae(rewards, values, np.zeros((3, 1), np.float32), terminated,
                 np.zeros((3, 1), bool), gamma=0.5, lam=1.0)
    assert adv[:, 0] == pytest.approx([1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3])


def test_zeroed_truncation_is_the_authors_bad_masks() -> None:
    # The same episode as above; with truncation="zero" the truncated step (t=1) has
    # advantage 0 and target V(s_1), and t=0 sees no advantage from beyond the cut.
    rewards, values, next_values, terminated, truncated = episode()
    adv, ret = gae(rewards, values, next_values, terminated, truncated, gamma=0.9, lam=0.8,
                   truncation="zero")
    expected = np.array([0.86, 0.0, 0.88 + 0.72 * 0.8, 0.8])
    assert adv[:, 0] == pytest.approx(expected, abs=1e-6)
    assert ret[1, 0] == pytest.approx(0.4)
    with pytest.raises(ValueError):
        gae(rewards, values, next_values, terminated, truncated, 0.9, 0.8, truncation="x")
