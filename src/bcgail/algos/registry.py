"""The methods ``--algo`` names, each a composition of the shared loop's two seams."""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, get_args

from bcgail.errors import UserError

if TYPE_CHECKING:
    from bcgail.config import TrainConfig


# Where a method's rewards come from: the environment, a discriminator, RED, both
# (SAIL), or nowhere (supervised BC, which never runs the loop).
Reward = Literal["env", "gail", "red", "sail", "none"]
REWARDS: tuple[str, ...] = get_args(Reward)


@dataclass(frozen=True)
class Method:
    """How a method sets the loop's seams.

    Attributes:
        name: the ``--algo`` value.
        reward: ``"env"`` (environment reward), ``"gail"`` (discriminator), ``"red"``
            (Random Expert Distillation), ``"sail"`` (discriminator x RED) or ``"none"``
            (supervised only; checked against :data:`REWARDS` when the method is made).
        bc_term: whether the policy loss carries the alpha-weighted BC term.
        supervised: pure supervised BC, no environment interaction while learning.
        pretrain_bc: supervised BC first, then the loop from those weights.
        needs_demos: whether expert demonstrations are required.
        summary: one line for ``--help``.
        learner: the learner the method always uses, or None for ``--learner``'s.
    """

    name: str
    reward: Reward
    bc_term: bool
    supervised: bool
    needs_demos: bool
    summary: str
    pretrain_bc: bool = False
    learner: str | None = None

    def __post_init__(self) -> None:
        # A typo here would otherwise fall through to some default reward model unnoticed.
        if self.reward not in REWARDS:
            raise ValueError(f"method {self.name!r}: unknown reward {self.reward!r}; "
                             f"choose one of {', '.join(REWARDS)}")
        if (self.reward == "none") != self.supervised:
            raise ValueError(f"method {self.name!r}: reward 'none' is for supervised methods "
                             "only, and a supervised method has no reward")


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



# Methods whose reward model has a discriminator that ``frozen_discriminator`` can freeze:
# bc-gail's ablation (random rewards beside the BC term) and the paper's "untrained GAIL"
# control (the authors' ``--learn 0`` without BC).
FREEZABLE = ("gail", "bc-gail")


def method_for(algo: str) -> Method:
    """The method named ``algo``, or :class:`UserError` naming the closest known one."""
    if algo not in METHODS:
        close = difflib.get_close_matches(algo, list(METHODS), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise UserError(f"unknown algo {algo!r}; {hint}choose one of {', '.join(METHODS)}")
    return METHODS[algo]


def resolve(config: TrainConfig) -> tuple[TrainConfig, Method]:
    """Check a config against its method's rules and fill in what the method implies.

    The one place for these rules: the CLI, suite validation and ``training.prepare`` all
    call it, so a suite is refused before launch for exactly what a command line would be.
    The result is a new config; resolving it again changes nothing.

    Raises :class:`UserError` for a setting that contradicts the method.
    """
    config.validate()
    method = method_for(config.algo)
    c = dataclasses.replace(config)
    if method.supervised:
        if c.learner is not None:
            raise UserError(f"--learner does not apply to {c.algo} (supervised, no policy "
                            "gradient); drop --learner")
    elif method.learner is not None and c.learner not in (None, method.learner):
        raise UserError(f"--algo {c.algo} always uses the {method.learner} learner; drop "
                        f"--learner {c.learner}")
    if c.alpha is not None and not method.bc_term:
        raise UserError(f"--alpha applies to bc-gail only, not {c.algo}; drop --alpha")
    if c.frozen_discriminator:
        if c.algo not in FREEZABLE:
            raise UserError(f"--frozen-discriminator applies to {' and '.join(FREEZABLE)} "
                            f"only, not {c.algo}")
        if method.bc_term and c.alpha is None:
            # bc-gail's ablation: random rewards with alpha held at 0.5 unless given.
            c.alpha = 0.5
    if c.pretrain_obs != "frozen" and not method.pretrain_bc:
        raise UserError(f"--pretrain-obs applies to bc-pretrain-gail only, not {c.algo}; "
                        "drop it")
    if c.disc_actions != "executed" and method.reward not in ("gail", "red", "sail"):
        raise UserError(f"--disc-actions applies to methods with a learned reward (gail, "
                        f"bc-gail, bc-pretrain-gail, red, sail), not {c.algo}; drop it")
    if not method.supervised:
        c.learner = c.learner or method.learner or "ppo"
        if c.learner != "ppo":
            c.epochs = 1  # A2C and REINFORCE are on-policy: one pass over each rollout
        if c.gae_lambda is None:
            # REINFORCE: Monte-Carlo returns minus the baseline, unless a lambda is given
            # (GAE as an option); PPO and A2C: the paper's 0.95.
            c.gae_lambda = 1.0 if c.learner == "reinforce" else 0.95
    elif c.gae_lambda is None:
        c.gae_lambda = 0.95  # unused by supervised BC; a number keeps config.json uniform
    if method.reward == "env":
        # An RL expert keeps adapting its filter; only imitation freezes it.
        c.freeze_obs_norm_at = None
    if method.pretrain_bc and c.pretrain_obs == "frozen":
        # The filter is fitted to the expert states for BC and kept for GAIL.
        c.freeze_obs_norm_at = 0
    return c, method
