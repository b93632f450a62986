"""Pieces of `bcgail report`: the comparison with the paper's Table 1."""

from __future__ import annotations

import numpy as np
import pytest

from bcgail.paper import paper_normalised
from bcgail.report import RunResult, paper_section


def test_paper_scores_use_the_papers_own_anchors() -> None:
    # Hopper, "Ours": (3554 - 15) / (3593 - 15).
    assert paper_normalised("Hopper-v5", "bc-gail") == pytest.approx(3539 / 3578)
    assert paper_normalised("Reacher-v5", "bc") == pytest.approx((-86.7 + 136.7) / (-3.92 + 136.7))
    assert paper_normalised("CartPole-v1", "bc-gail") is None
    assert paper_normalised("Hopper-v5", "reinforce") is None


def test_paper_section_sets_our_scores_beside_theirs() -> None:
    def run(method: str, seed: int, ret: float) -> RunResult:
        return RunResult("Hopper-v5", method, seed, [ret, ret], 3000.0, 0.0,
                         np.array([1, 2]), np.array([0.0, 1.0]), 2)

    results = [run("bc-gail", 0, 1500.0), run("bc-gail", 1, 2100.0), run("mine", 0, 30.0)]
    lines = paper_section(results, ["Hopper-v5"], ["bc-gail", "mine"])
    row = next(line for line in lines if line.startswith("| bc-gail"))
    assert row == "| bc-gail | 0.60 / 0.99 |"  # mean of 0.5 and 0.7, and 3539 / 3578
    assert not any(line.startswith("| mine") for line in lines)  # not in the paper
    cartpole = [RunResult("CartPole-v1", "gail", 0, [1.0], 2.0, 0.0, np.array([1]),
                          np.array([1.0]), 1)]
    assert paper_section(cartpole, ["CartPole-v1"], ["gail"]) == []
