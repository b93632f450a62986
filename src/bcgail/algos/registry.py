"""The methods ``--algo`` names, each a composition of the shared loop's two seams."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    """How a method sets the loop's seams.

    Attributes:
        name: the ``--algo`` value.
        reward: ``"env"`` (environment reward), ``"gail"`` (discriminator), ``"red"``
            (Random Expert Distillation), ``"sail"`` (discriminator x RED) or ``"none"``.
        bc_term: whether the policy loss carries the alpha-weighted BC term.
        supervised: pure supervised BC, no environment interaction while learning.
        pretrain_bc: supervised BC first, then the loop from those weights.
        needs_demos: whether expert demonstrations are required.
        summary: one line for ``--help``.
        learner: the learner the method always uses, or None for ``--learner``'s.
    """

    name: str
    reward: str
    bc_term: bool
    supervised: bool
    needs_demos: bool
    summary: str
    pretrain_bc: bool = False
    learner: str | None = None


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("ppo", "env", False, False, False, "PPO on the environment reward (experts)"),
    Method("reinforce", "env", False, False, False,
           "REINFORCE on the environment reward (the grid world's RL baseline)",
           learner="reinforce"),
    Method("bc", "none", False, True, True, "behaviour cloning, 70/30 split, early stopping"),
    Method("gail", "gail", False, False, True, "GAIL: discriminator reward, PPO learner"),
    Method("bc-gail", "gail", True, False, True,
           "the paper's method: GAIL + BC term with alpha annealed from 1 to 0"),
    Method("bc-pretrain-gail", "gail", False, False, True,
           "BC (70/30 split, early stopping), then plain GAIL from those weights",
           pretrain_bc=True),
    Method("red", "red", False, False, True, "Random Expert Distillation reward, PPO learner"),
    Method("sail", "sail", False, False, True, "reward D(s,a) * r_RED(s,a), PPO learner"),
)}

