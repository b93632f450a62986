"""The paper's MuJoCo numbers (Jena, Liu, Sycara, CoRL 2020, Table 1) and its Car Racing
table, for comparison.

Returns are mean +- std over the pooled final evaluation episodes of 3 seeds, with the
paper's own (stronger) experts. Our experts differ, so reports compare expert-normalised
scores: each side normalised with its own expert and random rows.
"""

from __future__ import annotations

# Table 1, mean returns: {task: {row: mean}}; "BC+GAIL" is BC-pretrained GAIL and
# "Ours" is bc-gail.
TABLE1: dict[str, dict[str, float]] = {
    "Ant-v5": {"BC": 2967, "GAIL": 2733, "BC+GAIL": 1238, "RED": -4953, "SAIL": 2751,
               "Ours": 3942, "Random": -327, "Expert": 4067},
    "HalfCheetah-v5": {"BC": -389, "GAIL": 4547, "BC+GAIL": 3808, "RED": -626, "SAIL": 4584,
                       "Ours": 4558, "Random": -923, "Expert": 4501},
    "Hopper-v5": {"BC": 1776, "GAIL": 3036, "BC+GAIL": 14, "RED": 685, "SAIL": 2308,
                  "Ours": 3554, "Random": 15, "Expert": 3593},
    "Reacher-v5": {"BC": -86.7, "GAIL": -9.78, "BC+GAIL": -9.77, "RED": -49.7, "SAIL": -14.3,
                   "Ours": -7.98, "Random": -136.7, "Expert": -3.92},
    "Walker2d-v5": {"BC": 789, "GAIL": 6718, "BC+GAIL": 712, "RED": 940, "SAIL": 5993,
                    "Ours": 6800, "Random": -3.0, "Expert": 6513},
    # The Car Racing table (gym CarRacing-v0 from pixels, 20 PPO-expert trajectories,
    # 1M steps); our pixel env is CarRacingFast-v0.
    "CarRacingFast-v0": {"BC": 695.36, "GAIL": 419.82, "BC+GAIL": 594.86, "Ours": 732.55,
                         "Random": -75.01, "Expert": 740.42},
}

# Our method names (as the shipped suites name them) -> the paper's rows.
PAPER_ROW = {"bc": "BC", "gail": "GAIL", "bc-pretrain-gail": "BC+GAIL", "red": "RED",
             "sail": "SAIL", "bc-gail": "Ours"}


def paper_normalised(task: str, method: str) -> float | None:
    """The paper's expert-normalised score for our ``method`` on ``task``, if it has one."""
    row = PAPER_ROW.get(method)
    table = TABLE1.get(task)
    if row is None or table is None or row not in table:
        return None
    return (table[row] - table["Random"]) / (table["Expert"] - table["Random"])


def paper_return(task: str, row: str) -> float | None:
    """The paper's mean return on ``task`` for a row of its table (one of our method names,
    or "Random" / "Expert"), if it has one."""
    table = TABLE1.get(task)
    key = PAPER_ROW.get(row, row)
    if table is None or key not in table:
        return None
    return float(table[key])
