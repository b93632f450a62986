"""The resolved configuration of one training run, saved as ``config.json`` in the run."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from bcgail.errors import UserError

# The authors' step budgets per task (method.md section 5); other envs default to 1M.
PAPER_BUDGETS = {"Hopper-v5": 1_000_000, "Reacher-v5": 2_000_000, "Ant-v5": 3_000_000,
                 "HalfCheetah-v5": 3_000_000, "Walker2d-v5": 3_000_000}


LEARNERS = ("ppo", "a2c", "reinforce")
CRITICS = ("bce", "wasserstein")
ENCODERS = ("mlp", "conv")

# Expert trajectories per Key-Door grid size, as in the paper (other sizes: 200).
KEYDOOR_DEMOS = {8: 200, 10: 350, 12: 500}


def env_defaults(env_id: str) -> dict[str, Any]:
    """The settings in which ``env_id`` departs from the MuJoCo defaults (none for MuJoCo).

    The Key-Door grid world (method.md section 5) uses REINFORCE on a sparse reward with
    a Wasserstein critic added to it, and here a small convolution over the one-hot grid
    (``encoder="conv"``, see :mod:`bcgail.nets.grid`). The paper gives no learner settings
    for it; these
    were chosen in short runs on the 8x8 grid: 64 batched envs x 32 steps per iteration,
    one gradient pass in 16 minibatches (so that the BC term gets enough steps), lr 1e-3,
    entropy bonus 0.01, no reward normalisation (the env reward keeps its meaning next to
    the critic's), critic 64-64 with one epoch of 256-pair minibatches per iteration and
    no warm-up, imitation weight 0.1, alpha's half-life 200k env steps (10 iterations of
    2k steps would end the BC term within 50k steps), 1M steps, and the paper's number of
    expert trajectories for the size.
    """
    from bcgail.envs.keydoor import keydoor_size

    size = keydoor_size(env_id)
    if size is None:
        return {}
    return {"learner": "reinforce", "n_envs": 64, "n_steps": 32, "epochs": 1,
            "minibatches": 16, "lr": 1e-3, "entropy_coef": 0.01, "normalize_reward": False,
            "critic": "wasserstein", "imitation_coef": 0.1, "disc_hidden": 64,
            "disc_batch": 256, "disc_warmup_iterations": 0, "disc_epochs": 1,
            "half_life": None, "half_life_steps": 200_000,
            "encoder": "conv", "n_demos": KEYDOOR_DEMOS.get(size, 200), "steps": 1_000_000}


@dataclass
class TrainConfig:
    """Every setting of a run. Defaults are the paper's MuJoCo settings (method.md)."""

    algo: str = "bc-gail"
    env: str = "Hopper-v5"
    demos: str | None = None
    n_demos: int = 4
    steps: int = 1_000_000
    seed: int = 0
    # learner: ppo, a2c or reinforce (defaults: the paper's PPO settings)
    learner: str = "ppo"
    n_envs: int = 8
    # worker processes stepping blocks of envs alongside this process (0: none; 1 suits
    # two cores); results are identical
    env_workers: int = 0
    n_steps: int = 2048
    epochs: int = 10
    minibatches: int = 32
    lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.5
    shared_trunk: bool = False
    # "mlp": MLPs on the observation; "conv": a small convolution over a grid of object
    # ids, shared by policy and value, and one in the critic (the grid world's setting)
    encoder: str = "mlp"
    normalize_reward: bool = True
    # observation filter: frozen from this iteration on (None: never frozen)
    freeze_obs_norm_at: int | None = 10
    # BC term and its schedule
    half_life: float | None = 10.0
    half_life_steps: int | None = None
    alpha: float | None = None
    bc_batch: int = 128
    # discriminator
    disc_hidden: int = 100
    disc_lr: float = 1e-3
    disc_batch: int = 128
    grad_penalty: float = 10.0
    disc_warmup_iterations: int = 10
    disc_warmup_epochs: int = 100
    disc_epochs: int = 5
    frozen_discriminator: bool = False
    # "bce": GAIL's discriminator and reward; "wasserstein": a WGAN critic whose signed
    # reward is added to the environment's (the grid world's setting)
    critic: str = "bce"
    imitation_coef: float = 1.0
    # RED (red, sail)
    red_hidden: int = 100
    red_out_dim: int = 1
    red_sigma: float = 1000.0
    red_epochs: int = 100
    # supervised BC (algo bc)
    bc_epochs: int = 1000
    bc_lr: float = 3e-4
    bc_patience: int = 10
    bc_val_fraction: float = 0.3
    # evaluation
    eval_episodes: int = 20
    eval_deterministic: bool = False

    @classmethod
    def for_env(cls, env: str, **overrides: Any) -> TrainConfig:
        """A config for ``env`` with its :func:`env_defaults`, then ``overrides``."""
        values: dict[str, Any] = {"steps": PAPER_BUDGETS.get(env, 1_000_000)}
        values.update(env_defaults(env))
        values.update(overrides)
        return cls(env=env, **values)

    @property
    def batch_size(self) -> int:
        """Transitions per iteration."""
        return self.n_envs * self.n_steps

    @property
    def iterations(self) -> int:
        """Iterations needed to take at least ``steps`` environment steps."""
        return max(1, math.ceil(self.steps / self.batch_size))

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for JSON."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from :meth:`to_dict` output, refusing unknown keys."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise UserError(f"unknown config keys {unknown}; remove them")
        return cls(**data)

    def validate(self) -> None:
        """Raise :class:`UserError` for any out-of-range value."""
        positive = ["n_demos", "steps", "n_envs", "n_steps", "epochs", "minibatches",
                    "bc_batch", "disc_hidden", "disc_batch", "disc_epochs", "bc_epochs",
                    "bc_patience", "eval_episodes", "disc_warmup_epochs", "red_hidden",
                    "red_out_dim", "red_epochs"]
        for name in positive:
            value = getattr(self, name)
            if value <= 0:
                raise UserError(f"--{name.replace('_', '-')} must be positive, got {value}")
        if self.encoder not in ENCODERS:
            raise UserError(f"unknown encoder {self.encoder!r}; choose one of "
                            f"{', '.join(ENCODERS)}")
        if self.critic not in CRITICS:
            raise UserError(f"unknown critic {self.critic!r}; choose one of {', '.join(CRITICS)}")
        if not self.imitation_coef > 0 or not math.isfinite(self.imitation_coef):
            raise UserError(f"--imitation-coef must be a positive number, got "
                            f"{self.imitation_coef}")
        if self.learner not in LEARNERS:
            raise UserError(f"unknown learner {self.learner!r}; choose one of "
                            f"{', '.join(LEARNERS)}")
        for name in ("lr", "disc_lr", "bc_lr", "clip", "max_grad_norm", "red_sigma"):
            value = getattr(self, name)
            if not value > 0 or not math.isfinite(value):
                raise UserError(f"--{name.replace('_', '-')} must be a positive number, got {value}")
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise UserError(f"--{name.replace('_', '-')} must lie in [0, 1], got {value}")
        if self.env_workers < 0:
            raise UserError(f"--env-workers must be 0 or more, got {self.env_workers}")
        if self.env_workers >= self.n_envs:
            raise UserError(f"--env-workers must be less than --n-envs ({self.n_envs}): this "
                            f"process steps a block of envs too; got {self.env_workers}")
        if self.seed < 0:
            raise UserError(f"--seed must be non-negative, got {self.seed}")
        if self.alpha is not None and not 0 <= self.alpha <= 1:
            raise UserError(f"--alpha must lie in [0, 1], got {self.alpha}")
        if self.half_life is not None and not self.half_life > 0:
            raise UserError(f"--half-life must be positive, got {self.half_life}")
        if self.half_life_steps is not None and self.half_life_steps <= 0:
            raise UserError(f"--half-life-steps must be positive, got {self.half_life_steps}")
        if not 0 < self.bc_val_fraction < 1:
            raise UserError(f"--bc-val-fraction must lie in (0, 1), got {self.bc_val_fraction}")
        if self.batch_size < self.minibatches:
            raise UserError(f"--n-envs x --n-steps ({self.batch_size}) must be at least "
                            f"--minibatches ({self.minibatches})")
        for name in ("entropy_coef", "value_coef", "grad_penalty"):
            if getattr(self, name) < 0:
                raise UserError(f"--{name.replace('_', '-')} must be non-negative")
