"""The resolved configuration of one training run, saved as ``config.json`` in the run."""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from bcgail.errors import UserError

# The authors' step budgets per task (method.md section 5); other envs default to 1M.
PAPER_BUDGETS = {"Hopper-v5": 1_000_000, "Reacher-v5": 2_000_000, "Ant-v5": 3_000_000,
                 "HalfCheetah-v5": 3_000_000, "Walker2d-v5": 3_000_000}


LEARNERS = ("ppo", "a2c", "reinforce")
CRITICS = ("bce", "wasserstein", "logd", "potential")
ENCODERS = ("mlp", "conv", "ego", "ego-mlp")
# the encoders that read a 2-D grid of object ids
GRID_ENCODERS = ("conv", "ego", "ego-mlp")
# CNN sizes for image observations (bcgail.nets.cnn.CNN_SIZES)
CNNS = ("small", "authors")

# CarRacingFast-v0 (pixels): the authors' Car Racing script (issue 15): PPO with 8 envs x
# 128 steps, 4 epochs of 4 minibatches, lr 2.5e-4 decayed linearly, clip 0.1, entropy
# 0.01, value coefficient 0.5, env rewards normalised by the return std; discriminator
# batch 32, 5 epochs per iteration, no warm-up; their 20 expert trajectories and 1M
# steps. The CNN is ours ("small", which trains on 2 cores; "authors" for theirs). Their
# constant alpha of 0.125 for bc-gail is set by the suites (``alpha``).
CARRACING_DEFAULTS: dict[str, Any] = {
    "n_envs": 8, "n_steps": 128, "epochs": 4, "minibatches": 4, "lr": 2.5e-4,
    "lr_schedule": "linear", "clip": 0.1, "entropy_coef": 0.01, "value_coef": 0.5,
    "normalize_reward": True, "disc_batch": 32, "disc_epochs": 5,
    "disc_warmup_iterations": 0, "n_demos": 20, "steps": 1_000_000, "cnn": "small",
    # the bottom bar (score digits, speed, ABS, steering, gyro: rows 84 to 95) tells
    # expert from novice by itself; the discriminator sees it black (issue 34)
    "disc_hide_rows": 84,
    # BC's epoch budget (and the linear decay of its learning rate). On the distilled
    # expert's demos the validation loss is still falling at epoch 80 of 1,000 (the
    # policy's std shrinking), at 5-10 s an epoch on a CPU core, so patience would not
    # stop it for hours. 100 epochs are too few: Adam moves log_std by at most about the
    # learning rate a step, so the std ends at 0.23 and sampled-action BC scores 0.47 and
    # 0.10 on seeds 0 and 1 (mean actions: 1.00 and 1.00)
    "bc_epochs": 250}
DISC_ACTIONS = ("executed", "sampled")
# augmentation of the image discriminator's frames, per minibatch: "none", or "shift" (a
# random translation: replicate-pad, then crop back to size, as DrQ and LAIL do)
DISC_AUGMENTS = ("none", "shift")
DISC_ACTION_INPUTS = ("concat", "head", "none")
CRITIC_CENTRES = ("midpoint", "expert")  # bcgail.rewards.wasserstein.CENTRES
DISC_REWARD_TIMINGS = ("after", "before")
# a time-limit step's advantage (bcgail.learners.gae): bootstrapped, or 0 (authors' code)
TRUNCATIONS = ("bootstrap", "zero")
PRETRAIN_OBS = ("frozen", "raw")
OPTIMIZERS = ("adam", "rmsprop")
LR_SCHEDULES = ("linear", "constant")
# the activations of the policy's and value's MLPs (bcgail.nets.mlp.ACTIVATIONS)
ACTIVATIONS = ("tanh", "relu")
# where the nets train: "cpu", "cuda", "cuda:K" or "auto" (cuda when torch sees one)
DEVICE_PATTERN = r"cpu|auto|cuda(:\d+)?"

# Named groups of settings that ``preset`` applies on top of the env's defaults (flags and
# --set still override them). "hsp": the REINFORCE trainer of the grid world's reference
# code (Sukhbaatar et al. 2018, tesatory/hsp; method.md section 8): gamma 1, RMSprop
# (alpha 0.97, eps 1e-6, set in the learner) at a constant lr 1e-3, no entropy bonus, one
# gradient step per rollout of 8,192 steps (theirs: 16 threads x 500), no advantage
# normalisation. Their value loss is ``0.05 * mean((V - R)^2)``; ours carries a factor 0.5
# (``0.5 * mean(...)``), so the same gradient is value_coef 0.1.
PRESETS: dict[str, dict[str, Any]] = {
    "hsp": {"learner": "reinforce", "gamma": 1.0, "optimizer": "rmsprop",
            "lr_schedule": "constant", "lr": 1e-3, "entropy_coef": 0.0, "value_coef": 0.1,
            "n_envs": 128, "n_steps": 64, "epochs": 1, "minibatches": 1,
            "normalize_advantages": False},
}

# Expert trajectories per Key-Door grid size, as in the paper (other sizes: 200).
KEYDOOR_DEMOS = {8: 200, 10: 350, 12: 500}


def env_defaults(env_id: str) -> dict[str, Any]:
    """The settings in which ``env_id`` departs from the MuJoCo defaults (none for MuJoCo).

    The Key-Door grid world (method.md section 5) adds an imitation reward to its sparse
    env reward, and here reads the grid re-centred on the agent through a lookup table,
    for the policy, the value and the critic (``encoder="ego-mlp"``, see
    :mod:`bcgail.nets.lookup`: BC from 180 8x8 demonstrations predicts 96.9 % of unseen
    actions with it, 97.6 % with the convolution of ``"ego"``, which it replaced because
    it trains about 17x faster). It checkpoints every 30 s rather than every iteration
    (an iteration takes a fraction of a second). The paper gives no learner
    settings for it. These are the ones under which GAIL learns the reference 8x8 grid
    (``KeyDoorRef-8x8-v0``, random layouts): each method's own learner (PPO, GAE 0.95,
    gamma 0.99; REINFORCE for ``reinforce``), 64 batched envs x 32 steps per iteration,
    4 epochs of 4 minibatches, lr 1e-3, entropy bonus 0.01, no reward normalisation
    (the env reward keeps its meaning next to the critic's), and GAIL's discriminator
    with one output per action (``disc_action_input="head"``) and the reward
    ``r_env + log D(s, a)`` (``critic="logd"``: a charge for each step unlike the
    expert's, which reaching the goal stops), 64-64, one epoch of 256-pair minibatches
    per iteration, no warm-up. Under the REINFORCE learner with the paper's Wasserstein
    critic, or PPO with a critic that reads the action as one more input, GAIL stayed
    at the random policy's success for 0.5-12M steps (docs/envs/keydoor.md, "Results").
    Alpha's half-life is 200k env steps (10 iterations of 2k steps would end the BC
    term within 50k steps); 1M steps; the paper's number of expert trajectories for the
    size.
    """
    from bcgail.envs.keydoor.env import keydoor_size

    size = keydoor_size(env_id)
    if size is None:
        return dict(CARRACING_DEFAULTS) if env_id == "CarRacingFast-v0" else {}
    return {"n_envs": 64, "n_steps": 32, "epochs": 4,
            "minibatches": 4, "lr": 1e-3, "entropy_coef": 0.01, "normalize_reward": False,
            "critic": "logd", "imitation_coef": 1.0, "disc_action_input": "head",
            "disc_hidden": 64,
            "disc_batch": 256, "disc_warmup_iterations": 0, "disc_epochs": 1,
            "half_life": None, "half_life_steps": 200_000,
            "encoder": "ego-mlp", "checkpoint_interval_s": 30.0,
            "n_demos": KEYDOOR_DEMOS.get(size, 200), "steps": 1_000_000}


@dataclass
class TrainConfig:
    """Every setting of a run. Defaults are the paper's MuJoCo settings (method.md)."""

    algo: str = "bc-gail"
    env: str = "Hopper-v5"
    demos: str | None = None
    n_demos: int = 4
    steps: int = 1_000_000
    seed: int = 0
    # learner: ppo, a2c or reinforce; None: the method's own (ppo unless it fixes one;
    # supervised bc has none)
    learner: str | None = None
    n_envs: int = 8
    # worker processes stepping blocks of envs alongside this process (0: none; 1 suits
    # two cores); results are identical
    env_workers: int = 0
    # torch's intra-op threads for this run. 1 suits the MuJoCo MLPs and a machine shared
    # by several runs; a lone run of the grid world's convolutions or the pixel CNNs on
    # big batches gains from one per core. A run is reproducible for a given number.
    threads: int = 1
    n_steps: int = 2048
    epochs: int = 10
    minibatches: int = 32
    lr: float = 3e-4
    # env steps over which the learning rate decays linearly to 0 (None: ``steps``); a
    # horizon beyond ``steps`` makes a short run the exact prefix of a longer one
    lr_horizon: int | None = None
    adam_eps: float = 1e-5
    # "adam" or "rmsprop" (the grid world's reference trainer), and the learning rate
    # "linear" (decays to 0 over lr_horizon) or "constant"
    optimizer: str = "adam"
    lr_schedule: str = "linear"
    # advantages normalised to mean 0, std 1 over each rollout (the reference has none)
    normalize_advantages: bool = True
    # a group of settings applied by for_env before the flags (PRESETS: "hsp"), or None
    preset: str | None = None
    gamma: float = 0.99
    # GAE's lambda; None: the learner's own (0.95 for ppo and a2c, 1 for reinforce, i.e.
    # Monte-Carlo returns minus the baseline); a number is used by every learner
    gae_lambda: float | None = None
    clip: float = 0.2
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.5
    shared_trunk: bool = False
    # "mlp": MLPs on the observation; "conv": a small convolution over a grid of object
    # ids before the policy's, the value's and the critic's MLPs; "ego": the same
    # convolution over the Key-Door grid shifted to centre on the agent (nets/grid.py);
    # "ego-mlp" (the grid world's default): MLPs over that view, their first layer a
    # lookup table (nets/lookup.py)
    encoder: str = "mlp"
    # the critic's (discriminator's) own encoder, one of ENCODERS; None: ``encoder``'s.
    # "mlp" on a grid reads the flat one-hot grid: about 5x cheaper per critic step with
    # the gradient penalty at 12x12 than the convolution (benchmarks/keydoor.py)
    disc_encoder: str | None = None
    # the CNNs' size for image observations (CarRacingFast-v0): "small" (trains on 2 CPU
    # cores) or "authors" (their Nature-style policy CNN and 4-conv discriminator); None
    # for other envs, where setting it is refused
    cnn: str | None = None
    normalize_reward: bool = True
    # what the reward models (discriminator, RED) see of the policy's actions: "executed"
    # (clipped to the bounds, like the expert's recorded actions) or "sampled" (the raw
    # Gaussian sample, as in the authors' code)
    disc_actions: str = "executed"
    # how the discriminator / critic reads a discrete action: "concat" (one-hot, joined to
    # the state's input or features) or "head" (one output per action, d(s, a) = net(s)[a]:
    # on the grid world the concatenated action was nearly ignored; needs discrete actions)
    # or "none" (the critic reads the state alone, d(s): an action counts through the
    # states it leads to; not for image states)
    disc_action_input: str = "concat"
    # Wasserstein critic with disc_action_input=head only: weight of a further critic loss
    # term that treats the expert's states with every action (uniformly) as negatives,
    # ``w * mean(mean_a d(s_E, a) - d(s_E, a_E))``, so the critic ranks the expert's action
    # above the others in the same state (0: off, the plain WGAN critic). Note: a
    # classification-like use of the expert's actions inside the critic
    critic_action_negatives: float = 0.0
    # the Wasserstein reward's centre m in coef * (d - m): "midpoint" of the expert's and the
    # policy's mean critic values, or "expert" (the expert's mean: expert-like pairs earn
    # about 0 and the rest less, so an agent gains nothing by prolonging an episode)
    critic_centre: str = "midpoint"
    # which discriminator / critic scores a rollout: "after" its update on that rollout
    # (the authors' code), or "before" it (the previous iteration's): a critic just pushed
    # down on exactly the pairs it then scores penalises whatever the policy did, which on
    # the grid world drove the policy to uniform actions
    disc_reward_timing: str = "after"
    # with disc_reward_timing="before": the critic's update on a rollout runs in a second
    # process while this one updates the policy and collects the next rollout (two cores
    # busy; bcgail.rewards.background)
    parallel_critic: bool = False
    # the discriminator / critic trains on the policy pairs of this many latest rollouts
    # (1: only the current one, the authors' code); more smooths the adversary that the
    # policy chases
    disc_replay: int = 1
    # bc-pretrain-gail's observations: "frozen" (the filter is fitted to the expert states
    # for BC and kept for GAIL) or "raw" (BC on raw states, then a fresh running filter
    # for GAIL, as in the authors' code)
    pretrain_obs: str = "frozen"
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
    # reward is added to the environment's (the grid world's setting); "logd": GAIL's
    # discriminator with the reward log D <= 0 added to the environment's, so that ending
    # an episode (on the grid: reaching the goal) stops the charge (rewards/log_d.py);
    # "potential": a discriminator of the state alone as a shaping potential,
    # gamma * log D(s') - log D(s) added to the environment's (rewards/potential.py)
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
    # seconds between checkpoints (0: after every iteration; the last iteration always
    # writes one). A killed run resumes from its last checkpoint and re-runs what came
    # after it. Where iterations take a fraction of a second and the nets are lookup
    # tables (the grid world's ego-mlp), writing every iteration was 15 % of the run.
    checkpoint_interval_s: float = 0.0
    # a time-limit (truncated) step's advantage: "bootstrap" from V(final obs), or "zero"
    # with its value target V(s) itself, as the authors' code does (bad_masks)
    truncation: str = "bootstrap"
    # observation columns the reward model (discriminator, RED) sees as 0, e.g. "27:"
    # for Ant-v5's contact forces, which the authors' Ant-v2 gave as zeros ("": none)
    disc_obs_drop: str = ""
    # the reward model (discriminator, RED) learns from every k-th transition of each
    # demo, from a random offset per episode; 1: all of them. The authors' GAIL loads its
    # experts with subsample_frequency=20 (pytorch-a2c-ppo-acktr-gail's loader); the BC
    # term always uses every pair
    disc_demo_subsample: int = 1
    # the image discriminator: frame rows from this one on read black (None: all shown;
    # CarRacingFast-v0: 84, its dashboard); "shift" augments its expert and policy frames
    # by a random translation of up to disc_shift_pad pixels of the full frame; spectral
    # normalisation of its layers' weights
    disc_hide_rows: int | None = None
    disc_augment: str = "none"
    disc_shift_pad: int = 4
    disc_spectral_norm: bool = False
    # keyword arguments for gym.make(env, **env_kwargs) (JSON values)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    # the policy's and the value's MLP: hidden layer sizes and their activation ("tanh"
    # or "relu"); the pixel CNNs and the grid encoders keep their own first layers
    policy_hidden: tuple[int, ...] = (64, 64)
    policy_activation: str = "tanh"
    # evaluation during training: every eval_every iterations (0: never), over
    # eval_episodes_during episodes from fixed seeds; the best policy is kept as
    # policy_best.pt. video_every: a GIF of one episode every N iterations (0: never)
    eval_every: int = 0
    eval_episodes_during: int = 5
    video_every: int = 0
    # where the nets, rollout batches and expert batches live: "cpu", "cuda", "cuda:K" or
    # "auto" (cuda when torch sees a GPU, else cpu); the envs always step on the CPU
    device: str = "cpu"

    def __post_init__(self) -> None:
        # JSON gives a list: one canonical form, so that a saved config compares equal to
        # the one that wrote it
        self.policy_hidden = tuple(int(x) for x in self.policy_hidden)
        self.env_kwargs = dict(self.env_kwargs or {})

    @classmethod
    def for_env(cls, env: str, **overrides: Any) -> TrainConfig:
        """A config for ``env`` with its :func:`env_defaults`, then the ``preset`` named in
        ``overrides`` (:data:`PRESETS`), then ``overrides``."""
        values: dict[str, Any] = {"steps": PAPER_BUDGETS.get(env, 1_000_000)}
        values.update(env_defaults(env))
        preset = overrides.get("preset")
        if preset is not None:
            if preset not in PRESETS:
                raise UserError(f"unknown preset {preset!r}; choose one of "
                                f"{', '.join(PRESETS)}")
            values.update(PRESETS[preset])
        if overrides.get("algo") == "bc":
            # The env's learner is for policy-gradient methods; supervised BC has none.
            values.pop("learner", None)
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

    @property
    def lr_iterations(self) -> int:
        """Iterations over which the learning rate decays to 0 (``lr_horizon``'s)."""
        horizon = self.steps if self.lr_horizon is None else self.lr_horizon
        return max(1, math.ceil(horizon / self.batch_size))

    def to_dict(self) -> dict[str, Any]:
        """Plain values, for JSON (tuples as lists, as JSON reads them back)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def differences(self, saved: dict[str, Any]) -> list[str]:
        """The settings in which ``saved`` (a run's recorded :meth:`to_dict`) differs from
        this config, sorted. A setting added to bcgail after that run started is absent
        from it: at its default it is what the run ran with (a new setting's default is
        the earlier behaviour), so it does not count as a difference."""
        wanted, defaults = self.to_dict(), TrainConfig().to_dict()

        def same(key: str, a: Any, b: Any) -> bool:
            # Runs before the demos path was stored absolute recorded it as typed,
            # relative to where they started: the same file, seen from there.
            if key == "demos" and isinstance(a, str) and isinstance(b, str):
                return Path(a).resolve() == Path(b).resolve()
            return bool(a == b)

        return sorted(k for k in set(saved) | set(wanted)
                      if not same(k, saved.get(k, defaults.get(k)), wanted.get(k)))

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
                    "red_out_dim", "red_epochs", "disc_replay"]
        for name in positive:
            value = getattr(self, name)
            if value <= 0:
                raise UserError(f"--{name.replace('_', '-')} must be positive, got {value}")
        if self.checkpoint_interval_s < 0:
            raise UserError("--set checkpoint_interval_s must be 0 (every iteration) or a "
                            f"positive number of seconds, got {self.checkpoint_interval_s}")
        if self.encoder not in ENCODERS:
            raise UserError(f"unknown encoder {self.encoder!r}; choose one of "
                            f"{', '.join(ENCODERS)}")
        if self.cnn is not None and self.cnn not in CNNS:
            raise UserError(f"--cnn must be one of {', '.join(CNNS)}, got {self.cnn!r}")
        if self.disc_encoder is not None and self.disc_encoder not in ENCODERS:
            raise UserError(f"--set disc_encoder must be one of {', '.join(ENCODERS)}, "
                            f"got {self.disc_encoder!r}")
        if self.critic not in CRITICS:
            raise UserError(f"unknown critic {self.critic!r}; choose one of {', '.join(CRITICS)}")
        if not self.imitation_coef > 0 or not math.isfinite(self.imitation_coef):
            raise UserError(f"--imitation-coef must be a positive number, got "
                            f"{self.imitation_coef}")
        if self.learner is not None and self.learner not in LEARNERS:
            raise UserError(f"unknown learner {self.learner!r}; choose one of "
                            f"{', '.join(LEARNERS)}")
        if self.lr_horizon is not None and self.lr_horizon < self.steps:
            raise UserError(f"--lr-horizon ({self.lr_horizon}) must be at least --steps "
                            f"({self.steps}): the learning rate would reach 0 before the run "
                            "ends; raise it or drop it")
        if self.preset is not None and self.preset not in PRESETS:
            raise UserError(f"unknown preset {self.preset!r}; choose one of "
                            f"{', '.join(PRESETS)}")
        for name, allowed in (("disc_actions", DISC_ACTIONS), ("pretrain_obs", PRETRAIN_OBS),
                              ("disc_action_input", DISC_ACTION_INPUTS),
                              ("critic_centre", CRITIC_CENTRES),
                              ("disc_reward_timing", DISC_REWARD_TIMINGS),
                              ("truncation", TRUNCATIONS), ("disc_augment", DISC_AUGMENTS),
                              ("optimizer", OPTIMIZERS), ("lr_schedule", LR_SCHEDULES)):
            if getattr(self, name) not in allowed:
                raise UserError(f"--{name.replace('_', '-')} must be one of "
                                f"{', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("lr", "disc_lr", "bc_lr", "clip", "max_grad_norm", "red_sigma",
                     "adam_eps"):
            value = getattr(self, name)
            if not value > 0 or not math.isfinite(value):
                raise UserError(f"--{name.replace('_', '-')} must be a positive number, "
                                f"got {value}")
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            if name == "gae_lambda" and value is None:
                continue  # the learner's own, filled in by resolve()
            if not 0 <= value <= 1:
                raise UserError(f"--{name.replace('_', '-')} must lie in [0, 1], got {value}")
        from bcgail.envs.parallel import check_env_workers

        check_env_workers(self.env_workers, self.n_envs)
        if self.threads < 1:
            raise UserError(f"--threads must be at least 1, got {self.threads}")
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
        if not self.critic_action_negatives >= 0 or not math.isfinite(
                self.critic_action_negatives):
            raise UserError(f"--critic-action-negatives must be a non-negative number, got "
                            f"{self.critic_action_negatives}")
        if self.critic_action_negatives and (self.critic != "wasserstein"
                                             or self.disc_action_input != "head"):
            raise UserError("--set critic_action_negatives needs --critic wasserstein and "
                            "--set disc_action_input=head")
        if self.parallel_critic and self.disc_reward_timing != "before":
            raise UserError("--set parallel_critic=true trains the critic while the policy "
                            "learns from the rollout it has scored, so it needs --set "
                            "disc_reward_timing=before")
        if not self.policy_hidden or min(self.policy_hidden) < 1:
            raise UserError(f"--policy-hidden takes positive layer sizes, e.g. 64,64; got "
                            f"{','.join(map(str, self.policy_hidden)) or 'none'}")
        if self.policy_activation not in ACTIVATIONS:
            raise UserError(f"--policy-activation must be one of {', '.join(ACTIVATIONS)}, "
                            f"got {self.policy_activation!r}")
        if self.encoder == "ego-mlp" and (self.policy_activation != "tanh"
                                          or len(self.policy_hidden) != 2):
            raise UserError("--encoder ego-mlp's lookup nets are two tanh layers; drop "
                            "--policy-activation / --policy-hidden or use --encoder ego")
        for name in ("eval_every", "video_every"):
            if getattr(self, name) < 0:
                raise UserError(f"--{name.replace('_', '-')} must be 0 (off) or a number of "
                                f"iterations, got {getattr(self, name)}")
        if self.eval_episodes_during < 1:
            raise UserError(f"--eval-episodes-during must be positive, got "
                            f"{self.eval_episodes_during}")
        if not isinstance(self.env_kwargs, dict) or not all(
                isinstance(k, str) for k in self.env_kwargs):
            raise UserError("--env-kwargs takes KEY=VALUE pairs (a JSON object in "
                            "config.json)")
        parse_columns(self.disc_obs_drop)
        if self.disc_demo_subsample < 1:
            raise UserError(f"--set disc_demo_subsample must be 1 (every pair) or more, got "
                            f"{self.disc_demo_subsample}")
        if self.disc_hide_rows is not None and self.disc_hide_rows < 0:
            raise UserError(f"--set disc_hide_rows must be a row index (0 or more) or none, "
                            f"got {self.disc_hide_rows}")
        if self.disc_shift_pad < 1:
            raise UserError(f"--set disc_shift_pad must be at least 1 pixel, got "
                            f"{self.disc_shift_pad}")
        if not re.fullmatch(DEVICE_PATTERN, str(self.device)):
            raise UserError(f"--device must be auto, cpu, cuda or cuda:K, got "
                            f"{self.device!r}")
        if self.critic == "potential" and self.disc_action_input == "head":
            raise UserError("--critic potential reads the state alone; drop --set "
                            "disc_action_input=head")


def parse_columns(spec: str, width: int | None = None) -> list[slice]:
    """``"27:"`` / ``"0:3,10:12"`` / ``"5"`` as slices of observation columns;
    :class:`UserError` for anything else (or a range past ``width``, when given)."""
    out: list[slice] = []
    for part in (p.strip() for p in spec.split(",")):
        if not part:
            continue
        start, sep, stop = part.partition(":")
        try:
            lo = int(start) if start else 0
            hi = (int(stop) if stop else None) if sep else lo + 1
        except ValueError:
            raise UserError(f"--set disc_obs_drop={spec}: write column ranges such as 27: "
                            "or 0:3,10:12") from None
        if lo < 0 or (hi is not None and hi <= lo):
            raise UserError(f"--set disc_obs_drop={spec}: {part} is an empty or negative "
                            "range")
        if width is not None and (lo >= width or (hi is not None and hi > width)):
            raise UserError(f"--set disc_obs_drop={spec}: {part} lies outside the "
                            f"{width} observation columns")
        out.append(slice(lo, hi))
    return out
